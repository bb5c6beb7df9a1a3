"""Where do the ego's contacts on the roundabout happen? The diverge check of ``social_contact_diverge.py`` for ego–social pairs.

Roundabout, β = 1, 200 worlds × 400 steps (worlds reset when the ego's episode ends),
seed 2033; the scripted model and EgoGapRule law 5 (``EGO_RULE_DEFAULTS``), the careful
and the always-fast scripted ego, ``SimConfig.diverge_leaders`` off and on. An ego
contact (not the deadlock rule) is *at a split* when, the step before, the ego or a
social vehicle it touches is ahead of the other with its centre past the end of a
diverging shared segment by at most the pair's clearance
(``social_contact_diverge.ahead_past_split``); *ego the follower* when the ego is the one
behind. Usage::

    python benchmarks/ego_contact_diverge.py [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def count(policy, ego: str, diverge_leaders: bool, beta: float = 1.0, n_worlds: int = 200, n_steps: int = 400,
          seed: int = 2033) -> dict:
    """Ego contacts, those at a split, and those with the ego behind (module docstring)."""
    from social_contact_diverge import ahead_past_split

    from isgmt_train.sim import core
    from isgmt_train.sim.config import SimConfig
    from isgmt_train.sim.outcomes import COLLISION
    from isgmt_train.sim.scenarios import layout_for
    from isgmt_train.sim.scripted_ego import scripted_ego

    cfg = SimConfig.from_kwargs(scenario="roundabout", beta=beta, beta_mode="scenario",
                                diverge_leaders=diverge_leaders)
    lay = layout_for(cfg)
    drive = scripted_ego(ego, cfg)
    ext = lay.diverge_clearance(cfg.vehicle_length, cfg.vehicle_width)
    st = core.reset(cfg, seed, n_worlds, layout=lay)
    n = {"ego_contacts": 0, "at_split": 0, "ego_follower": 0}
    for _ in range(n_steps):
        s, r = st.s.copy(), st.route.copy()
        new, _, term, trunc, info = core.step(st, drive(core.ego_observation(st)), policy)
        for w in np.nonzero((info["outcome"] == COLLISION) & ~info["deadlock"])[0]:  # the rare contact worlds
            n["ego_contacts"] += 1
            behind = ahead = False
            for j in np.nonzero(info["social_collided"][w])[0] + 1:
                behind |= ahead_past_split(lay, ext, r[w, 0], s[w, 0], r[w, j], s[w, j])
                ahead |= ahead_past_split(lay, ext, r[w, j], s[w, j], r[w, 0], s[w, 0])
            n["at_split"] += int(behind or ahead)
            n["ego_follower"] += int(behind)
        st = core.reset_worlds(new, term | trunc, consume=True)
    return n


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    from isgmt_train.social.imitation import EGO_RULE_DEFAULTS, EgoGapRule

    out = {"beta": 1.0, "rows": []}
    for name, pol in (("scripted", None), ("ego-rule law 5", EgoGapRule(15.0, **EGO_RULE_DEFAULTS))):
        for ego in ("scripted-careful", "always-fast"):
            for opt in (False, True):
                c = count(pol, ego, opt)
                out["rows"].append({"policy": name, "ego": ego, "diverge_leaders": opt, **c})
                print(name, ego, "diverge_leaders" if opt else "default", c, flush=True)
    if args.json:
        from isgmt_data._atomic import write_text_atomic

        write_text_atomic(args.json, json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
