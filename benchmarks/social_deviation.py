"""Is yielding a best response? One group of vehicles defects from GapRule in a GapRule population.

PPO with parameters shared over the social vehicles credits each vehicle's own actions
with its own return ``r1 + β·r2`` only (``r2`` is the *ego's* reward: nothing in a
social vehicle's objective values another social vehicle). Its gradient is therefore
the sum of each vehicle's unilateral improvement with the others held fixed. If a
vehicle that never brakes, among vehicles that follow :class:`GapRule` (which also
yields to whoever reaches the zone first), earns *more* than a rule-following vehicle
in its place, the yielding population is not a best response to itself and PPO moves
away from it however well it is initialised.

Measured: the discounted return (γ = 0.99) and outcomes of the vehicles in the social
slots ``slot % 4 == 0`` (a slot keeps its vehicle for the vehicle's trajectory) (a) when
every vehicle follows GapRule, (b) when those slots' vehicles deviate (:data:`DEVIATIONS`:
always the top speed; brake later; brake only where their route gives way) and the
others follow GapRule, (c) when every vehicle drives at the top speed; same worlds,
seed, ego and β (``social_returns`` of ``benchmarks/social_returns.py``).

Usage::

    python benchmarks/social_deviation.py --betas=0,3 --json benchmarks/social_deviation.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from social_returns import GapRule, social_returns  # noqa: E402

#: The deviations tried: always the top speed; GapRule braking only 7.5 m before the zone
#: (later); GapRule without braking for earlier arrivals it has priority over.
DEVIATIONS = {"fast": None, "late": lambda: GapRule(horizon=7.5), "priority-only": lambda: GapRule(yield_to_earlier=False)}


class Deviants:
    """GapRule for every vehicle but those in ``mask``'s slots, which follow ``deviation``."""

    def __init__(self, mask: np.ndarray, deviation: str = "fast") -> None:
        self.mask = np.asarray(mask, bool)
        self.rule = GapRule()
        make = DEVIATIONS[deviation]
        self.other = None if make is None else make()

    def decide(self, state) -> np.ndarray:
        a = self.rule.decide(state)
        if self.other is None:
            a[:, self.mask] = len(state.config.social_speeds) - 1
        else:
            a[:, self.mask] = self.other.decide(state)[:, self.mask]
        return a


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="roundabout")
    p.add_argument("--ego", default="scripted-careful")
    p.add_argument("--betas", default="0,3")
    p.add_argument("--worlds", type=int, default=256)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--deviations", default="fast,late,priority-only")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    from isgmt_train.sim.config import SimConfig

    S = SimConfig.from_kwargs(scenario=args.scenario).n_social
    group = np.arange(S) % 4 == 0
    rows = []
    for beta in (float(b) for b in args.betas.split(",")):
        pops = [("all GapRule", GapRule())]
        pops += [(f"group {d}, others GapRule", Deviants(group, d)) for d in args.deviations.split(",")]
        pops += [("all fast", "fast")]
        for name, pol in pops:
            for who, slots in (("group", group), ("others", ~group)):
                r = social_returns(pol, args.scenario, beta, args.ego, args.worlds, args.steps, slots=slots)
                rows.append({"beta": beta, "population": name, "vehicles_of": who, **r})
                print(f"β={beta:+.1f} {name:36s} {who:6s} n={r['vehicles']:5d} exit {r['exit']:.3f} "
                      f"col-ego {r['collide_ego']:.3f} col-soc {r['collide_social']:.3f} cut {r['cut']:.3f} "
                      f"G.99 {r['return_g0.99']:+.3f}", flush=True)
    out = {"scenario": args.scenario, "ego": args.ego, "worlds": args.worlds, "steps": args.steps,
           "group_slots": np.flatnonzero(group).tolist(), "rows": rows}
    if args.json:
        from isgmt_data._atomic import write_text_atomic

        write_text_atomic(args.json, json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
