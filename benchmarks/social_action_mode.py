"""Deterministic (argmax) against sampled actions of the shipped social policies (issue 11, item 2).

For each scenario's shipped meta-policy, the behaviour table's always-fast rows at the
nine β̄ with argmax actions, beside the sampled rows its sidecar holds (same weights,
seed and episodes), and whether β still changes what the policy does. Writes
``benchmarks/social_action_mode.json``. Usage::

    python benchmarks/social_action_mode.py [--scenario roundabout] [--episodes 500]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

OUT = Path(__file__).with_name("social_action_mode.json")


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", action="append", default=None, help="default: both scenarios")
    p.add_argument("--episodes", type=int, default=500)
    args = p.parse_args(argv)
    from isgmt_data._atomic import write_text_atomic
    from isgmt_train.sim.learned_social import default_social_path, load_social_policy
    from isgmt_train.social.behaviour import behaviour_table
    from isgmt_train.social.guides import BETA_BARS

    out = json.loads(OUT.read_text(encoding="utf-8")) if OUT.exists() else {}
    for scen in args.scenario or ["t-intersection", "roundabout"]:
        pol = load_social_policy(default_social_path(scen), deterministic=True)
        side = pol.meta
        table = behaviour_table(pol, scen, BETA_BARS, egos=("always-fast",), n_episodes=args.episodes,
                                seed=side["seed"] + 7)  # the sidecar's seed (run.evaluate_social)
        sampled = [r for r in side["behaviour_table"]["rows"] if r["ego"] == "always-fast"]
        keys = ("social_mean_speed", "yield_rate", "ego_collision_rate", "social_collision_rate")
        spread = {k: max(r[k] for r in table["rows"]) - min(r[k] for r in table["rows"]) for k in keys}
        out[scen] = {"content_sha256": pol.content_sha256, "episodes": args.episodes,
                     "deterministic": table, "sampled_rows": sampled,
                     "deterministic_spread_over_beta": spread,
                     "sampled_spread_over_beta": {k: max(r[k] for r in sampled) - min(r[k] for r in sampled)
                                                  for k in keys}}
        print(f"{scen}: argmax checks {table['checks']['always-fast']}; spread over β "
              f"argmax {spread} vs sampled {out[scen]['sampled_spread_over_beta']}", flush=True)
        write_text_atomic(OUT, json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    sys.exit(main() and None)
