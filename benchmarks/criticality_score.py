"""How well the CE criticality score ranks simulator episodes by closeness to failure.

Two scripted egos on the T-intersection, β ~ U(−1, 3), scripted social traffic:
``fast`` (always the top speed: collisions) and ``yielding`` (stops when a vehicle is
within 12 m while before the conflict zone: waits, so timeouts). Measured, for
the criticality of :func:`isgmt_train.evaluation.rollout.criticality` and for the
paper's score (minus the episode return):

- AUC for failure (collision or timeout) against success, outcome included: both
  scores carry the outcome, so this only checks that failures rank on top;
- among the successes alone, Spearman's correlation between the score and the failure
  rate at the episode's β (8 β bins): whether near misses point the CE update towards
  the β's where failures happen — the property the multilevel rule relies on;
- the share of failures in the top 10 % of each score (the first elite of a search
  started under U(−1, 3)).

Usage: ``python benchmarks/criticality_score.py [--episodes N] [--out FILE.json]``
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from scipy import stats

from isgmt_data.behaviour import DT
from isgmt_train.evaluation.rollout import EpisodeRecords, _sim_config, criticality, ego_clearance
from isgmt_train.sim import core
from isgmt_train.sim.outcomes import COLLISION, SUCCESS, TIMEOUT
from isgmt_train.sim.scenarios import layout_for
from isgmt_train.sim.state import EGO


def fast(obs: np.ndarray) -> np.ndarray:
    return np.full(len(obs), 2)


def yielding(obs: np.ndarray) -> np.ndarray:
    """Stop (speed 0) while a vehicle is within 12 m and the ego is before the conflict zone."""
    dist = np.hypot(obs[:, 9], obs[:, 10]) * 50.0  # obs_range 50 m (default)
    near = (obs[:, 8] > 0) & (dist < 12.0)
    before = obs[:, 2] > 0
    return np.where(near & before, 0, 2)


def run(policy, betas: np.ndarray, seed: int, time_limit: float):
    cfg = _sim_config("t-intersection", {"time_limit": time_limit})
    n = betas.size
    st = core.reset(cfg, seed, n, layout=layout_for(cfg))
    beta = np.where(st.valid, betas[:, None], np.nan)
    beta[:, EGO] = np.nan
    st = st.replace(world_beta=betas.copy(), beta=beta)
    T = cfg.max_steps + 1
    gaps = np.full((n, T), np.inf)
    ret, out, steps = np.zeros(n), np.zeros(n, np.int8), np.zeros(n, np.int64)
    alive = np.arange(n)
    k = 0
    while alive.size:
        gaps[alive, k] = ego_clearance(st, cfg.vehicle_width)
        s, r, term, trunc, info = core.step(st, policy(core.ego_observation(st)))
        ret[alive] += r
        k += 1
        ended = term | trunc
        if ended.any():
            out[alive[ended]] = info["outcome"][ended]
            steps[alive[ended]] = s.t[ended]
            alive = alive[~ended]
            s = s.take(np.flatnonzero(~ended)) if alive.size else s
        st = s
    return ret, out, steps, gaps, cfg.max_steps * DT


def auc(score: np.ndarray, positive: np.ndarray) -> float:
    """Probability that a random positive scores above a random negative (ties: 1/2)."""
    r = stats.rankdata(score)
    n1, n0 = int(positive.sum()), int((~positive).sum())
    if n1 == 0 or n0 == 0:
        return float("nan")
    return float((r[positive].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4000)
    ap.add_argument("--time-limit", type=float, default=20.0)
    ap.add_argument("--out", default="benchmarks/criticality_score.json")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    results = {}
    for name, policy in (("fast", fast), ("yielding", yielding)):
        betas = rng.uniform(-1, 3, args.episodes)
        t0 = time.perf_counter()
        ret, out, steps, gaps, limit = run(policy, betas, 7, args.time_limit)
        wall = time.perf_counter() - t0
        rec = EpisodeRecords(ret, out, gaps.min(axis=1), steps * DT, limit)
        score = criticality(rec, "failure")
        fail = out != SUCCESS
        col, tim = out == COLLISION, out == TIMEOUT
        suc = ~fail
        bins = np.clip(((betas + 1) / 0.5).astype(int), 0, 7)
        bin_rate = np.bincount(bins, fail, 8) / np.maximum(np.bincount(bins, minlength=8), 1)
        at_beta = bin_rate[bins]
        results[name] = {
            "episodes": int(args.episodes), "wall_s": round(wall, 1), "time_limit_s": limit,
            "collision_rate": float(col.mean()), "timeout_rate": float(tim.mean()),
            "failure_rate_by_beta_bin": [float(v) for v in bin_rate],
            "auc_failure_criticality": auc(score, fail),
            "auc_failure_minus_return": auc(-ret, fail),
            "successes_spearman_criticality_vs_failure_rate_at_beta":
                float(stats.spearmanr(score[suc], at_beta[suc])[0]),
            "successes_spearman_minus_return_vs_failure_rate_at_beta":
                float(stats.spearmanr(-ret[suc], at_beta[suc])[0]),
            "return_quantiles": {
                k: [float(q) for q in np.quantile(ret[m], [0.05, 0.5, 0.95])] if m.any() else None
                for k, m in (("success", suc), ("collision", col), ("timeout", tim))
            },
            # the paper's elite: the lowest 10 % returns; what share of failures it holds
            "failures_in_lowest_10pct_return": float(fail[ret <= np.quantile(ret, 0.1)].mean()),
            "failures_in_top_10pct_criticality": float(fail[score >= np.quantile(score, 0.9)].mean()),
        }
        print(name, json.dumps(results[name], indent=1))
    with open(args.out, "w") as f:
        json.dump(results, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
