"""The multilevel rule climbing its levels in the simulator: a rare, β-dependent collision.

The trained ego of ``benchmarks/ce_simulator.py`` fails at a rate that hardly depends on
β, so no proposal reaches the failure level there. The reference ego
``scripted-careful`` (``isgmt_train.sim.scripted_ego``: waits at the stop line while a
vehicle is within 30 m) collides rarely under ``p_nat = N(1.5, 0.5²)`` and far more
often with aggressive traffic (about 1 % at β ≥ 1, 11 % at β ≈ −1; 6000 episodes,
β ~ U(−1, 3)). With ``event="collision"`` (its timeouts are not the event) the CE search
starts at p_nat's mean, where collisions are rarer than ρ, so its first levels are
quantiles of the collision closeness and the proposal must walk towards low β.

Runs the default search (single Gaussian σ = 0.5, α = 0.1, 1000 per iteration, 5000
final, cap 10) at ρ = 0.1 (SPEC) and ρ = 0.05, then ``--naive`` (100 000) naive episodes;
T-intersection, scripted traffic, 50 s limit. Writes ``benchmarks/ce_rare_collision.json``.

Usage: ``python benchmarks/ce_rare_collision.py [--naive 100000] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from isgmt_data.density import load_density
from isgmt_train.evaluation import cross_entropy_search, episode_runner, run_episodes
from isgmt_train.evaluation.rollout import FAILURE_LEVEL
from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.outcomes import COLLISION
from isgmt_train.sim.scripted_ego import scripted_ego

Z90 = 1.6448536269514722
NATURAL = "normal:1.5,0.5"
OPTS = {"time_limit": 50.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--naive", type=int, default=100_000)
    ap.add_argument("--out", default="benchmarks/ce_rare_collision.json")
    args = ap.parse_args()
    p_nat = load_density(NATURAL)
    ego = scripted_ego("scripted-careful", SimConfig.from_kwargs(scenario="t-intersection", **OPTS))
    doc: dict = {"ego": "scripted-careful", "natural": NATURAL, "event": "collision",
                 "sim_options": OPTS, "searches": {}}
    for rho in (0.1, 0.05):
        t0 = time.perf_counter()
        run = episode_runner(ego, "t-intersection", seed=11, event="collision", sim_options=OPTS)
        ce = cross_entropy_search(run, p_nat, mu0=1.5, rho=rho, event="collision",
                                  failure_level=FAILURE_LEVEL, seed=12)
        c = ce.estimate.collision
        doc["searches"][f"rho={rho}"] = {
            "mu_path": [round(float(m), 4) for m in ce.mu_path],
            "levels": [round(float(v), 4) for v in ce.elite_thresholds],
            "at_failure_level": list(ce.at_failure_level),
            "event_fractions": [round(float(v), 4) for v in ce.event_fractions],
            "stop": ce.stop_reason, "n_iter": ce.n_iter,
            "collision": {"p": c.p, "se": c.se, "ci90": list(c.ci90), "sd": c.sd},
            "pareto_k": c.pareto_k, "ess": ce.estimate.ess, "warnings": ce.estimate.warnings(),
            "episodes": int(ce.estimate.n_episodes_total), "wall_s": round(time.perf_counter() - t0, 1),
        }
        print(rho, json.dumps(doc["searches"][f"rho={rho}"]), flush=True)
    betas = np.asarray(p_nat.sample(args.naive, random_state=21), np.float64)
    inside = (betas >= -1.0) & (betas <= 3.0)
    t0 = time.perf_counter()
    _, out = run_episodes(ego, "t-intersection", betas[inside], seed=22, sim_options=OPTS)
    col = np.zeros(args.naive)
    col[inside] = out == COLLISION
    p = float(col.mean())
    se = float(col.std(ddof=1) / math.sqrt(args.naive))
    doc["naive"] = {"draws": args.naive, "episodes": int(inside.sum()), "wall_s": round(time.perf_counter() - t0, 1),
                    "collision": {"p": p, "se": se, "ci90": [p - Z90 * se, p + Z90 * se], "sd": float(col.std(ddof=1))}}
    for r in doc["searches"].values():
        d = r["collision"]["p"] - p
        s = math.hypot(r["collision"]["se"], se)
        r["vs_naive"] = {"z": d / s, "within_combined_90": bool(abs(d) <= Z90 * s),
                         "naive_episodes_for_the_same_se": float((col.std(ddof=1) / r["collision"]["se"]) ** 2)}
    print("naive", json.dumps(doc["naive"]), flush=True)
    with open(args.out, "w") as f:
        json.dump(doc, f, indent=1, default=float)
        f.write("\n")


if __name__ == "__main__":
    main()
