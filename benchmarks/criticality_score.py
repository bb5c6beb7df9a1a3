"""How well the CE criticality score ranks simulator episodes by closeness to failure.

Two scripted egos on the T-intersection, β ~ U(−1, 3), scripted social traffic:
``fast`` (always the top speed: collisions) and ``yielding`` (stops while a vehicle is
within 12 m and the ego is before the conflict zone: it waits, so also timeouts). The
score of :func:`isgmt_train.evaluation.rollout.criticality` puts the outcome on top, so
failures rank above successes by construction (AUC 1). What the multilevel rule needs
beyond that is that, among the episodes that did *not* fail, the higher scores sit at
the β's where failures are likelier: the elite then moves the proposal towards the
failure region before failures are common. So, among the successes, this script
measures Spearman's correlation between each candidate score and the failure rate at
the episode's β (8 bins of 0.5):

- ``clearance``: ``exp(−min clearance / 5 m)`` (centre distance − vehicle width);
- ``ttc``: ``exp(−min time-to-collision / 1.5 s)`` (the score's collision part);
- ``conflict_ttc``: the same over the vehicles whose path conflicts with the ego's only
  (``min_conflict_ttc``, :mod:`isgmt_train.evaluation.conflicts`), and
  ``criticality_conflict_ttc``, the score with it (``collision_measure="conflict-ttc"``);
- ``time``: ``duration / time limit`` (the score's timeout part);
- ``criticality``: the score itself (``event="failure"``: the larger of ttc and time);
- ``minus_return``: minus the episode return (the paper's rule ranks by it);
- ``oracle_minus_beta``: ``−β`` itself, the best any score could do here.

It also reports the return quantiles per outcome and the share of failures in the
lowest 10 % of returns and in the top 10 % of the score.

Usage: ``python benchmarks/criticality_score.py [--episodes N] [--time-limit S] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from scipy import stats

from isgmt_train.evaluation.rollout import TTC_SCALE, criticality, run_episode_records
from isgmt_train.sim.outcomes import COLLISION, SUCCESS, TIMEOUT


def fast(obs: np.ndarray) -> np.ndarray:
    """Always the top target speed."""
    return np.full(len(obs), 2)


def yielding(obs: np.ndarray) -> np.ndarray:
    """Stop while a vehicle is within 12 m and the ego is before the conflict zone."""
    dist = np.hypot(obs[:, 9], obs[:, 10]) * 50.0  # dx, dy of the nearest / obs_range (50 m)
    near = (obs[:, 8] > 0) & (dist < 12.0)
    return np.where(near & (obs[:, 2] > 0), 0, 2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4000)
    ap.add_argument("--time-limit", type=float, default=20.0)
    ap.add_argument("--out", default="benchmarks/criticality_score.json")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    results: dict = {"episodes": args.episodes, "time_limit_s": args.time_limit,
                     "ttc_scale_s": TTC_SCALE, "egos": {}}
    for name, policy in (("fast", fast), ("yielding", yielding)):
        betas = rng.uniform(-1, 3, args.episodes)
        t0 = time.perf_counter()
        rec = run_episode_records(policy, "t-intersection", betas, seed=7,
                                  sim_options={"time_limit": args.time_limit}, conflicts=True)
        wall = time.perf_counter() - t0
        out = rec.outcome
        fail, col, tim = out != SUCCESS, out == COLLISION, out == TIMEOUT
        suc = ~fail
        bins = np.clip(((betas + 1) / 0.5).astype(int), 0, 7)
        counts = np.maximum(np.bincount(bins, minlength=8), 1)
        rate = {k: np.bincount(bins, m, 8) / counts for k, m in
                (("failure", fail), ("collision", col), ("timeout", tim))}
        scores = {
            "clearance": np.exp(-rec.min_gap / 5.0),
            "ttc": np.exp(-rec.min_ttc / TTC_SCALE),
            "conflict_ttc": np.exp(-rec.min_conflict_ttc / TTC_SCALE),
            "time": rec.duration / rec.time_limit,
            "criticality": criticality(rec, "failure"),
            "criticality_conflict_ttc": criticality(rec, "failure", collision_measure="conflict-ttc"),
            "minus_return": -rec.reward,
            "oracle_minus_beta": -betas,
        }

        def rho(score: np.ndarray, target: str, suc=suc, at=bins, rate=rate) -> float:
            return float(stats.spearmanr(score[suc], rate[target][at][suc])[0])

        ret = rec.reward
        results["egos"][name] = {
            "wall_s": round(wall, 1),
            "rates": {"collision": float(col.mean()), "timeout": float(tim.mean())},
            "failure_rate_by_beta_bin": [float(v) for v in rate["failure"]],
            "spearman_successes_vs_failure_rate_at_beta": {k: rho(v, "failure") for k, v in scores.items()},
            "spearman_successes_vs_collision_rate_at_beta": {k: rho(v, "collision") for k, v in scores.items()},
            "spearman_successes_vs_timeout_rate_at_beta": {k: rho(v, "timeout") for k, v in scores.items()},
            "spearman_successes_vs_minus_beta": {
                k: float(stats.spearmanr(v[suc], -betas[suc])[0]) for k, v in scores.items()},
            "auc_failures_over_successes": {  # the measures alone, without the outcome on top
                k: float(stats.mannwhitneyu(v[fail], v[suc]).statistic / (fail.sum() * suc.sum()))
                for k, v in scores.items() if not k.startswith("criticality")},
            "return_quantiles_5_50_95": {
                k: [float(q) for q in np.quantile(ret[m], [0.05, 0.5, 0.95])] if m.any() else None
                for k, m in (("success", suc), ("collision", col), ("timeout", tim))
            },
            "failures_in_lowest_10pct_return": float(fail[ret <= np.quantile(ret, 0.1)].mean()),
            "failures_in_top_10pct_criticality": float(
                fail[scores["criticality"] >= np.quantile(scores["criticality"], 0.9)].mean()),
        }
        print(name, json.dumps(results["egos"][name], indent=1), flush=True)
    with open(args.out, "w") as f:
        json.dump(results, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
