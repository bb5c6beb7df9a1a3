"""β draws in the batched simulator: a CEIS training mixture, bisection against the tabulated ppf.

CEIS trains on a mixture of the naturalistic KDE and the CE Gaussians. Every new episode
draws its social vehicles' β by inverse-CDF sampling of that mixture
(``TrainingDistribution.ppf``). ``Mixture.ppf`` bisected the whole range (~40 CDF
evaluations of the KDE per call) until it got a tabulated bracket and safeguarded Newton
steps. This script steps the same vector env, same seed and random actions, with each
of the two quantile functions, in one process, and reports env steps/s and the ratio.

Usage::

    python benchmarks/bench_beta_draws.py [--kde PATH] [--envs 64] [--steps 3000] [--repeats 2]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _bisection_ppf(self, q):
    """``Mixture.ppf`` as it was: bisection of the whole mass range."""
    from isgmt_data.density.distributions import _as_1d, _bisect_ppf

    lo = min(float(c.ppf([1e-15])[0]) if hasattr(c, "ppf") else c.mean() - 40 * c.std() for c in self.components)
    hi = max(float(c.ppf([1 - 1e-15])[0]) if hasattr(c, "ppf") else c.mean() + 40 * c.std() for c in self.components)
    return _bisect_ppf(self, _as_1d(q, "q"), lo, hi)


def run(kde: str, envs: int, steps: int, repeats: int) -> dict:
    from isgmt_data.density import load_density
    from isgmt_data.density.distributions import Mixture
    from isgmt_train.ego.schemes import TrainingDistribution
    from isgmt_train.sim import make_vector_env

    p_nat = load_density(kde)
    training = TrainingDistribution.ceis(p_nat, [load_density("normal:0.2,0.4")], defensive=0.1, sigma=0.4)
    tabulated = Mixture.ppf
    out = {"kde": kde, "envs": envs, "steps": steps, "repeats": repeats, "runs": []}
    for rep in range(repeats):
        for name, ppf in (("bisection", _bisection_ppf), ("tabulated", tabulated)):
            Mixture.ppf = ppf
            try:
                env = make_vector_env("t-intersection", envs, seed=0, beta=training)
                env.reset(seed=0)
                rng = np.random.default_rng(0)
                t0 = time.perf_counter()
                for _ in range(steps):
                    env.step(rng.integers(0, env.single_action_space.n, size=envs))
                sec = time.perf_counter() - t0
                env.close()
            finally:
                Mixture.ppf = tabulated
            out["runs"].append({"repeat": rep, "ppf": name, "seconds": round(sec, 2),
                                "env_steps_per_s": round(envs * steps / sec)})
            print(out["runs"][-1], flush=True)
    rate = {n: np.median([r["env_steps_per_s"] for r in out["runs"] if r["ppf"] == n]) for n in ("bisection", "tabulated")}
    out["median_env_steps_per_s"] = {k: float(v) for k, v in rate.items()}
    out["ratio_tabulated_over_bisection"] = round(rate["tabulated"] / rate["bisection"], 2)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kde", default=str(HERE.parent / "results/table3/data/heckstrasse/kde/kde-train.pkl"))
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()
    res = run(a.kde, a.envs, a.steps, a.repeats)
    (HERE / "bench_beta_draws.json").write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps({k: res[k] for k in ("median_env_steps_per_s", "ratio_tabulated_over_bisection")}))


if __name__ == "__main__":
    main()
