"""Where do the rule-based social vehicles' social–social contacts happen? (roundabout diagnosis, no training)

For GapRule, ``EgoGapRule`` laws 2 (margin 0.5 + 0.75·(β + 1) s) and 5
(``EGO_RULE_DEFAULTS``) and the scripted model: every social vehicle at β, the
always-fast ego, 200 worlds × 400 steps (worlds reset when the ego's episode ends), seed
2033. Each pair of social vehicles that collide in the same step is classified by the
state one step before: *after a diverge* (both less than 15 m past the end of a lane
segment their routes share, i.e. just after their paths split, where the leader model no
longer links them), *one standing* (one of the two below 0.5 m/s) and *unlinked* (neither
was the other's leader under the leader rule of the run, ``dynamics.leaders``' relation:
both on a shared segment, the follower behind), also *unlinked after a diverge*, and
*ahead just past a split* (the one ahead has its centre past the end of a segment the two
share that ends at a diverge, by at most the pair's clearance
``Layout.diverge_clearance``, ≈ 8 m, and the other is behind it on the mapped arc length:
the configuration the default leader rule does not link, whatever the follower's own
position — unlike *after a diverge*, which also needs the follower past −1 m). For the
EgoGapRule laws it also counts the colliding vehicles that were stopping for the ego only
(GapRule would have gone). ``--diverge-leaders`` runs the simulator with
``SimConfig.diverge_leaders`` (segments ending at a diverge extended by their clearance);
the classification "after a diverge" uses the layout's segment ends in both runs.
Usage::

    python benchmarks/social_contact_diverge.py [--beta 1] [--diverge-leaders] [--json OUT]
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def linked(share, n_routes: int, ri: int, si: float, rj: int, sj: float) -> bool:
    """Whether ``j`` leads ``i`` under the leader rule with the ``lanes`` table ``share`` (MAX_SHARED, R·R, 4).

    The kernel's test (``_kernels.world_leaders``) for one pair, in float32 like it: ``j``
    on segment ``k`` (``b0 <= sj <= b1``), ``i`` not past its end (``si <= a1``), and
    ``j`` mapped onto ``i``'s route ahead of ``i``.
    """
    f = np.float32
    si, sj = f(si), f(sj)
    for k in range(share.shape[0]):
        a0, a1, b0, b1 = share[k, ri * n_routes + rj]
        if (sj >= b0) & (sj <= b1) & (si <= a1) & (sj - b0 + a0 > si):  # NaN rows fail
            return True
    return False


def ahead_past_split(lay, ext, ri: int, si: float, rj: int, sj: float) -> bool:
    """Whether ``j`` is ahead of ``i`` with its centre past the split of a diverging segment by at most ``ext``."""
    for k in range(lay.share_ok.shape[2]):
        if not (lay.share_ok[ri, rj, k] and ext[ri, rj, k] > 0):
            continue
        past = sj - lay.share_b1[ri, rj, k]
        if 0 < past <= ext[ri, rj, k] and sj - lay.share_b0[ri, rj, k] + lay.share_a0[ri, rj, k] > si:
            return True
    return False


def classify(policy, beta: float, n_worlds: int = 200, n_steps: int = 400, seed: int = 2033,
             diverge_leaders: bool = False) -> dict:
    """Counts of the module docstring for one policy (None: the scripted model)."""
    from isgmt_train.sim import core
    from isgmt_train.sim.config import SimConfig
    from isgmt_train.sim.dynamics import lane_table
    from isgmt_train.sim.outcomes import COLLISION
    from isgmt_train.sim.scenarios import layout_for
    from isgmt_train.sim.scripted_ego import scripted_ego
    from isgmt_train.social.imitation import EgoGapRule, GapRule

    cfg = SimConfig.from_kwargs(scenario="roundabout", beta=beta, beta_mode="scenario",
                                diverge_leaders=diverge_leaders)
    lay = layout_for(cfg)
    share = lane_table(cfg, lay)[1]
    ext = lay.diverge_clearance(cfg.vehicle_length, cfg.vehicle_width)
    R = lay.n_routes
    drive = scripted_ego("always-fast", cfg)
    base = GapRule()
    st = core.reset(cfg, seed, n_worlds, layout=lay)
    n = {"pairs": 0, "after_diverge": 0, "one_standing": 0, "unlinked": 0, "unlinked_after_diverge": 0,
         "ahead_past_split": 0,
         "vehicles": 0, "stopped_for_ego": 0, "social_steps": 0}
    for _ in range(n_steps):
        s, v, r = st.s.copy(), st.v.copy(), st.route.copy()
        for_ego = None
        if isinstance(policy, EgoGapRule):
            for_ego = (policy.decide(st) == 0) & (base.decide(st) != 0)
        new, _, term, trunc, info = core.step(st, drive(core.ego_observation(st)), policy)
        ego_hit = (info["outcome"] == COLLISION) & ~info["deadlock"]
        hit = info["social_collided"] & ~ego_hit[:, None]
        n["vehicles"] += int(hit.sum())
        n["social_steps"] += int(st.valid[:, 1:].sum())
        if for_ego is not None:
            n["stopped_for_ego"] += int((hit & for_ego).sum())
        for w in np.nonzero(hit.sum(1) >= 2)[0]:  # only the (rare) colliding worlds
            ids = np.nonzero(hit[w])[0] + 1
            i, j = ids[0], ids[1]
            ri, rj = r[w, i], r[w, j]
            ok = lay.share_ok[ri, rj]
            past_i, past_j = s[w, i] - lay.share_a1[ri, rj], s[w, j] - lay.share_b1[ri, rj]
            n["pairs"] += 1
            div = bool(np.any(ok & (past_i > -1) & (past_i < 15) & (past_j > -1) & (past_j < 15)))
            free = not (linked(share, R, ri, s[w, i], rj, s[w, j]) or linked(share, R, rj, s[w, j], ri, s[w, i]))
            n["after_diverge"] += int(div)
            n["unlinked"] += int(free)
            n["unlinked_after_diverge"] += int(free and div)
            n["ahead_past_split"] += int(ahead_past_split(lay, ext, ri, s[w, i], rj, s[w, j])
                                         or ahead_past_split(lay, ext, rj, s[w, j], ri, s[w, i]))
            n["one_standing"] += int(min(v[w, i], v[w, j]) < 0.5)
        st = core.reset_worlds(new, term | trunc, consume=True)
    return n


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--beta", type=float, default=1.0)
    p.add_argument("--diverge-leaders", action="store_true", help="SimConfig.diverge_leaders=True")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    from isgmt_train.social.imitation import EGO_RULE_DEFAULTS, EgoGapRule, GapRule

    pols = {"gap-rule": GapRule(), "ego-rule law 2": EgoGapRule(15.0, 0.5, 0.75),
            "ego-rule law 5": EgoGapRule(15.0, **EGO_RULE_DEFAULTS), "scripted": None}
    out = {"beta": args.beta, "diverge_leaders": args.diverge_leaders, "rows": {}}
    for name, pol in pols.items():
        out["rows"][name] = c = classify(pol, args.beta, diverge_leaders=args.diverge_leaders)
        print(name, c, flush=True)
    if args.json:
        from isgmt_data._atomic import write_text_atomic

        write_text_atomic(args.json, json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
