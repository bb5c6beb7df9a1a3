"""Sampled against deterministic (argmax) actions of one trained ego, on the same episodes.

Runs naive Monte Carlo (β ~ p_nat = N(1.5, 0.5²), one simulator world per episode, the
same β and worlds for every row) for the policy's sampled actions (the default of
``isgmt-train evaluate``), its argmax (``--deterministic``) and the scripted reference
egos. Usage::

    isgmt-train nep --natural normal:1.5,0.5 --timesteps 10000000 --seed 0 --out /tmp/nep1e7
    python benchmarks/eval_action_modes.py /tmp/nep1e7 --episodes 5000 --json benchmarks/eval_action_modes.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

EVAL_SEED = 9_000_001  # β of the episodes (never a training seed)
WORLD_SEED = 77


def main() -> None:
    import torch

    from isgmt_train.evaluation.policy_files import load_policy
    from isgmt_train.evaluation.rollout import run_episodes
    from isgmt_train.sim.config import SimConfig
    from isgmt_train.sim.scripted_ego import scripted_ego

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy", help="ego.pt or its folder")
    ap.add_argument("--episodes", type=int, default=5000)
    ap.add_argument("--json", default=None, help="write the rows here")
    args = ap.parse_args()
    torch.set_num_threads(1)
    pol, side = load_policy(args.policy)
    scenario = side["scenario"]
    opts = side.get("sim_options") or {}
    betas = np.random.default_rng(EVAL_SEED).normal(1.5, 0.5, args.episodes)
    cfg = SimConfig.from_kwargs(scenario=scenario)
    rows = []
    for name, policy, det in [("trained, sampled", pol, False), ("trained, deterministic", pol, True),
                              ("scripted-careful", scripted_ego("scripted-careful", cfg), False),
                              ("always-fast", scripted_ego("always-fast", cfg), False)]:
        t0 = time.perf_counter()
        ret, out = run_episodes(policy, scenario, betas, seed=WORLD_SEED, sim_options=opts, deterministic=det)
        row = {"ego": name, "SR": float(np.mean(out == 1)), "CR": float(np.mean(out == 2)),
               "TR": float(np.mean(out == 3)), "return": float(ret.mean()),
               "se_rate_max": float(np.sqrt(0.25 / betas.size)), "wall_s": round(time.perf_counter() - t0, 1)}
        rows.append(row)
        print(f"{name:24s} SR {row['SR']:.4f} CR {row['CR']:.4f} TR {row['TR']:.4f} "
              f"return {row['return']:.3f} ({row['wall_s']} s)", flush=True)
    if args.json:
        doc = {"policy": {k: side.get(k) for k in ("scheme", "natural", "seed", "steps", "content_sha256")},
               "episodes": args.episodes, "eval_seed": EVAL_SEED, "world_seed": WORLD_SEED, "rows": rows}
        with open(args.json, "w") as f:
            json.dump(doc, f, indent=1)


if __name__ == "__main__":
    main()
