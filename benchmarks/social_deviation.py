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


class PriorityOnly(GapRule):
    """GapRule that brakes only where its route gives way, not for an earlier arrival with priority."""

    def decide(self, state) -> np.ndarray:
        from isgmt_train.sim.multiagent import (
            BASE_OBS_DIM,
            CONFLICT_FEATURES,
            N_CONFLICTING,
            agent_observations,
        )

        R, vref = state.config.obs_range, state.layout.v_ref
        o = agent_observations(state)
        a = np.full(o.shape[:2], len(state.config.social_speeds) - 1, np.int64)
        t_own_v = np.maximum(o[..., 2] * vref, 1.0)
        for b in range(N_CONFLICTING):
            c = BASE_OBS_DIM + CONFLICT_FEATURES * b
            has, d_own, d_other, v_other, gives_way = (o[..., c + k] for k in range(CONFLICT_FEATURES))
            t_own = np.maximum(d_own * R, 0) / t_own_v
            t_other = np.maximum(d_other * R, 0) / np.maximum(v_other * vref, 1.0)
            wait = ((has > 0) & (d_own > 0) & (d_own * R < self.horizon) & (gives_way > 0)
                    & (t_other < t_own + 3.0))
            a = np.where(wait, 0, a)
        return a


#: The deviations tried: always the top speed; GapRule braking only 7.5 m before the zone
#: (later); GapRule without braking for earlier arrivals it has priority over.
DEVIATIONS = {"fast": None, "late": lambda: GapRule(horizon=7.5), "priority-only": PriorityOnly}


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
