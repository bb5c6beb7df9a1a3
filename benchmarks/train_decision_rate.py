"""NEP trained with a coarser decision rate (``action_repeat``) and evaluated both ways.

Usage: ``python benchmarks/train_decision_rate.py ACTION_REPEAT TIMESTEPS [GAMMA]``, e.g.
``10 1e6`` (one decision per second, 1e6 decisions = 1e7 simulator steps). Prints SR / CR /
TR of sampled and deterministic actions on 3000 episodes (β ~ N(1.5, 0.5²)); the numbers
are quoted in docs/training.md.
"""

from __future__ import annotations

import sys
import time

import numpy as np


def main() -> None:
    from isgmt_data.density import load_density
    from isgmt_train.ego.config import EgoTrainConfig
    from isgmt_train.ego.schemes import make_training_distribution
    from isgmt_train.ego.train import train_model
    from isgmt_train.evaluation.rollout import run_episodes

    repeat, steps = int(sys.argv[1]), int(float(sys.argv[2]))
    gamma = float(sys.argv[3]) if len(sys.argv) > 3 else 0.99
    cfg = EgoTrainConfig(scheme="nep", natural="normal:1.5,0.5", timesteps=steps, seed=0,
                         sim_options={"action_repeat": repeat}, gamma=gamma)
    t0 = time.perf_counter()
    res = train_model(cfg, make_training_distribution("nep", load_density("normal:1.5,0.5")))
    print("trained", res.steps, round(time.perf_counter() - t0, 1), "s", flush=True)
    betas = np.random.default_rng(9_000_001).normal(1.5, 0.5, 3000)
    for det in (False, True):
        r, o = run_episodes(res.model, "t-intersection", betas, seed=77,
                            sim_options={"action_repeat": repeat, "time_limit": 50.0}, deterministic=det)
        print(f"action_repeat={repeat} gamma={gamma} deterministic={det}: SR {np.mean(o == 1):.4f} "
              f"CR {np.mean(o == 2):.4f} TR {np.mean(o == 3):.4f} return {r.mean():.3f}", flush=True)


if __name__ == "__main__":
    main()
