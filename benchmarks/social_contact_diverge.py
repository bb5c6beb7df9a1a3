"""Where do the rule-based social vehicles' social–social contacts happen? (roundabout diagnosis, no training)

For GapRule, ``EgoGapRule`` laws 2 (margin 0.5 + 0.75·(β + 1) s) and 5
(``EGO_RULE_DEFAULTS``) and the scripted model: every social vehicle at β, the
always-fast ego, 200 worlds × 400 steps (worlds reset when the ego's episode ends), seed
2033. Each pair of social vehicles that collide in the same step is classified by the
state one step before: *after a diverge* (both less than 15 m past the end of a lane
segment their routes share, i.e. just after their paths split, where the leader model no
longer links them), and *one standing* (one of the two below 0.5 m/s). For the EgoGapRule
laws it also counts the colliding vehicles that were stopping for the ego only (GapRule
would have gone). Usage::

    python benchmarks/social_contact_diverge.py [--beta 1] [--json OUT]
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def classify(policy, beta: float, n_worlds: int = 200, n_steps: int = 400, seed: int = 2033) -> dict:
    """Counts of the module docstring for one policy (None: the scripted model)."""
    from isgmt_train.sim import core
    from isgmt_train.sim.config import SimConfig
    from isgmt_train.sim.outcomes import COLLISION
    from isgmt_train.sim.scenarios import layout_for
    from isgmt_train.sim.scripted_ego import scripted_ego
    from isgmt_train.social.imitation import EgoGapRule, GapRule

    cfg = SimConfig.from_kwargs(scenario="roundabout", beta=beta, beta_mode="scenario")
    lay = layout_for(cfg)
    drive = scripted_ego("always-fast", cfg)
    base = GapRule()
    st = core.reset(cfg, seed, n_worlds, layout=lay)
    n = {"pairs": 0, "after_diverge": 0, "one_standing": 0, "vehicles": 0, "stopped_for_ego": 0}
    for _ in range(n_steps):
        s, v, r = st.s.copy(), st.v.copy(), st.route.copy()
        for_ego = None
        if isinstance(policy, EgoGapRule):
            for_ego = (policy.decide(st) == 0) & (base.decide(st) != 0)
        new, _, term, trunc, info = core.step(st, drive(core.ego_observation(st)), policy)
        ego_hit = (info["outcome"] == COLLISION) & ~info["deadlock"]
        hit = info["social_collided"] & ~ego_hit[:, None]
        n["vehicles"] += int(hit.sum())
        if for_ego is not None:
            n["stopped_for_ego"] += int((hit & for_ego).sum())
        for w in np.nonzero(hit.sum(1) >= 2)[0]:  # only the (rare) colliding worlds
            ids = np.nonzero(hit[w])[0] + 1
            i, j = ids[0], ids[1]
            ri, rj = r[w, i], r[w, j]
            ok = lay.share_ok[ri, rj]
            past_i, past_j = s[w, i] - lay.share_a1[ri, rj], s[w, j] - lay.share_b1[ri, rj]
            n["pairs"] += 1
            n["after_diverge"] += int(np.any(ok & (past_i > -1) & (past_i < 15) & (past_j > -1) & (past_j < 15)))
            n["one_standing"] += int(min(v[w, i], v[w, j]) < 0.5)
        st = core.reset_worlds(new, term | trunc, consume=True)
    return n


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--beta", type=float, default=1.0)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    from isgmt_train.social.imitation import EGO_RULE_DEFAULTS, EgoGapRule, GapRule

    pols = {"gap-rule": GapRule(), "ego-rule law 2": EgoGapRule(15.0, 0.5, 0.75),
            "ego-rule law 5": EgoGapRule(15.0, **EGO_RULE_DEFAULTS), "scripted": None}
    out = {"beta": args.beta, "rows": {}}
    for name, pol in pols.items():
        out["rows"][name] = c = classify(pol, args.beta)
        print(name, c, flush=True)
    if args.json:
        from isgmt_data._atomic import write_text_atomic

        write_text_atomic(args.json, json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
