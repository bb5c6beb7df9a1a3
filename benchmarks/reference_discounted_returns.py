"""Discounted ego returns of the scripted reference egos: what PPO's objective prefers.

PPO maximises the γ-discounted return per policy step (0.1 s here). This runs
``scripted-careful`` and ``always-fast`` on the same episodes (β ~ N(1.5, 0.5²), one
world per episode) and prints their mean return at several γ, so one can see which of the
two behaviours the training objective ranks higher. Usage::

    python benchmarks/reference_discounted_returns.py --episodes 3000 --json benchmarks/reference_discounted_returns.json
"""

from __future__ import annotations

import argparse
import json

import numpy as np

EVAL_SEED = 9_000_001
WORLD_SEED = 77
GAMMAS = (0.99, 0.995, 0.999, 1.0)


def discounted_returns(name: str, betas: np.ndarray, scenario: str = "t-intersection") -> dict[float, float]:
    """Mean discounted return of a scripted ego per γ of :data:`GAMMAS` (one episode per β)."""
    from isgmt_train.sim import core
    from isgmt_train.sim.config import SimConfig
    from isgmt_train.sim.scenarios import layout_for
    from isgmt_train.sim.scripted_ego import scripted_ego
    from isgmt_train.sim.state import EGO

    cfg = SimConfig.from_kwargs(scenario=scenario, beta=0.0, beta_mode="scenario")
    act = scripted_ego(name, cfg)
    n = betas.size
    st = core.reset(cfg, WORLD_SEED, n, layout=layout_for(cfg))
    beta = np.where(st.valid, betas[:, None], np.nan)
    beta[:, EGO] = np.nan
    st = st.replace(world_beta=betas.copy(), beta=beta)
    alive = np.arange(n)
    total = {g: np.zeros(n) for g in GAMMAS}
    k = 0
    while alive.size:
        s, r, term, trunc, _ = core.step(st, act(core.ego_observation(st)), None)
        for g, acc in total.items():
            acc[alive] += g ** k * r
        k += 1
        keep = ~(term | trunc)
        alive = alive[keep]
        st = s.take(np.flatnonzero(keep)) if alive.size else s
    return {g: float(v.mean()) for g, v in total.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=3000)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    betas = np.random.default_rng(EVAL_SEED).normal(1.5, 0.5, args.episodes)
    rows = {name: discounted_returns(name, betas) for name in ("scripted-careful", "always-fast")}
    for name, by_g in rows.items():
        print(f"{name:18s} " + "  ".join(f"γ={g:g}: {v:.3f}" for g, v in by_g.items()))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"episodes": args.episodes, "eval_seed": EVAL_SEED, "world_seed": WORLD_SEED,
                       "returns": {n: {str(g): v for g, v in r.items()} for n, r in rows.items()}}, f, indent=1)


if __name__ == "__main__":
    main()
