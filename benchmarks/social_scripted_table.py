"""The behaviour table of the scripted social model (the baseline of issue 11's checks).

Same rows, seed and episodes as the learned policies' tables (``isgmt_train.social.run``:
seed ``SEED + 7`` with the defaults' seed 2026). Usage::

    python benchmarks/social_scripted_table.py [--episodes 500] [--json benchmarks/social_scripted_table.json]
    python benchmarks/social_scripted_table.py --diverge-leaders --json benchmarks/social_scripted_table_diverge_leaders.json
"""

from __future__ import annotations

import argparse
import json

SEED = 2026 + 7


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--json", default=None)
    p.add_argument("--diverge-leaders", action="store_true", help="SimConfig.diverge_leaders=True in every row")
    args = p.parse_args(argv)
    opts = {"diverge_leaders": True} if args.diverge_leaders else None
    from isgmt_train.social.behaviour import behaviour_table
    from isgmt_train.social.guides import BETA_BARS

    out = {}
    for scen in ("t-intersection", "roundabout"):
        out[scen] = behaviour_table("scripted", scen, BETA_BARS, n_episodes=args.episodes, seed=SEED,
                                    sim_options=opts)
        for e, c in out[scen]["checks"].items():
            print(f"{scen} scripted vs {e}: {c}", flush=True)
    if args.json:
        from isgmt_data._atomic import write_text_atomic
        from isgmt_train.social.run import json_safe

        write_text_atomic(args.json, json.dumps(json_safe(out), indent=2))
    return out


if __name__ == "__main__":
    main()
