"""Benchmark of the IRL stage (``make bench``).

1. The β solve for 5,000 vehicles (≈ 30 decisions × 5–9 candidates each, features drawn
   from the model) by :class:`MaxEntBetaEstimator` against a per-vehicle
   ``scipy.optimize.minimize_scalar`` loop on the same features and the same objective.
   The loop is timed on a subset and extrapolated linearly (its cost is per vehicle).
   Prints both times, the ratio (target ≥ 50×) and max |Δβ̂| between the two.
2. The whole ``extract`` of one hour of synthetic recording (generation excluded;
   target < 60 s on 2 cores).

Usage: ``python benchmarks/bench_irl.py [--vehicles N] [--loop-subset M] [--skip-extract]``
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import logsumexp

from isgmt_data.irl.estimator import MaxEntBetaEstimator
from isgmt_data.synth.decisions import sample_decision_features


def scipy_loop(feats, lam: float, prior, bounds, vehicles) -> np.ndarray:
    """β̂ of the given vehicles, one ``minimize_scalar`` (bounded Brent) per vehicle."""
    starts = np.searchsorted(feats.vehicle, vehicles)
    ends = np.searchsorted(feats.vehicle, vehicles, side="right")
    out = np.empty(len(vehicles))
    for i, (a, b) in enumerate(zip(starts, ends, strict=True)):
        r1, r2, valid = feats.r1[a:b], feats.r2[a:b], feats.valid[a:b]

        def neg(beta, r1=r1, r2=r2, valid=valid):
            z = np.where(valid, lam * (r1 + beta * r2), -np.inf)
            ll = np.sum(z[:, 0] - logsumexp(z, axis=1))
            return -(ll - 0.5 * (beta - prior[0]) ** 2 / prior[1] ** 2)

        out[i] = minimize_scalar(neg, bounds=bounds, method="bounded", options={"xatol": 1e-10}).x
    return out


def best_of(fn, reps: int) -> float:
    """Least wall time [s] of ``reps`` calls of ``fn``."""
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bench_solve(n_vehicles: int, loop_subset: int, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    beta = np.clip(rng.normal(1.0, 0.8, n_vehicles), -1, 3)
    lam = 8.0
    feats = sample_decision_features(beta, lam=lam, n_decisions=rng.integers(20, 41, n_vehicles), seed=seed + 1)
    prior, bounds = (1.0, 2.0), (-1.0, 3.0)
    print(
        f"β solve: {n_vehicles} vehicles, {feats.n_decisions} decisions, "
        f"{int(feats.valid.sum())} candidates (≤ {feats.r1.shape[1]} per decision), λ = {lam} given"
    )
    est = MaxEntBetaEstimator(lam=lam, prior=prior, beta_bounds=bounds)
    est.fit(feats)  # warm-up (imports, page faults)
    # Best of several runs for both sides: the box is shared, and the minimum is the
    # measurement least disturbed by other processes.
    reps = 7
    t_batch = best_of(lambda: est.fit(feats), reps)
    # the β solve the scipy loop does too: the fit with the identifiability flag taken at β̂
    # (the default adds the support rule's pass over the informative decisions)
    est_e = MaxEntBetaEstimator(lam=lam, prior=prior, beta_bounds=bounds, information_at="estimate")
    t_est = best_of(lambda: est_e.fit(feats), reps)

    sub = np.sort(rng.choice(n_vehicles, size=min(loop_subset, n_vehicles), replace=False))
    loop_times = []
    for _ in range(3):
        t0 = time.perf_counter()
        ref = scipy_loop(feats, lam, prior, bounds, sub)
        loop_times.append(time.perf_counter() - t0)
    t_sub = min(loop_times)
    t_loop = t_sub * n_vehicles / len(sub)
    dmax = float(np.max(np.abs(ref - est.beta_[sub])))
    print(f"  batched Newton          : {t_est * 1e3:9.1f} ms  ({est.n_iter_} iterations, flags at β̂, best of {reps})")
    print(
        f"  per-vehicle scipy loop  : {t_loop * 1e3:9.1f} ms  "
        f"(best of 3 on {len(sub)} vehicles: {t_sub * 1e3:.0f} ms, extrapolated linearly)"
    )
    print(f"  ratio                   : {t_loop / t_est:9.1f}x  (target >= 50x; the same β solve on both sides)")
    print(
        f"  default fit             : {t_batch * 1e3:9.1f} ms  (+ the support rule's identifiability pass, "
        f"17 grid points over every informative decision; {t_loop / t_batch:.1f}x the loop, which has no such flag)"
    )
    print(f"  max |Δβ̂| batched vs scipy on the subset: {dmax:.2e}")
    t0 = time.perf_counter()
    est_l = MaxEntBetaEstimator(prior=prior, beta_bounds=bounds).fit(feats)
    t_lam = time.perf_counter() - t0
    print(
        f"  with λ estimated        : {t_lam * 1e3:9.1f} ms  ({est_l.n_lambda_evals_} profile evaluations; "
        f"λ̂ = {est_l.lambda_:.3f} ± {est_l.lambda_se_:.3f}, true {lam})"
    )


def bench_extract(seed: int = 0) -> None:
    try:
        from isgmt_data.irl.pipeline import extract_betas
        from isgmt_data.synth import generate_dataset
    except ImportError as exc:
        print(f"extract: skipped ({exc})")
        return
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        root = generate_dataset(
            Path(tmp) / "inD-dataset-v1.1", dataset="inD", location="heckstrasse",
            n_recordings=1, duration_s=3600.0, seed=seed,
        )
        t_gen = time.perf_counter() - t0
        t0, c0 = time.perf_counter(), time.process_time()
        table, prov = extract_betas(root, "inD", "heckstrasse")
        t_ext, c_ext = time.perf_counter() - t0, time.process_time() - c0
    n_id = int(table["identifiable"].sum())
    sec = prov["seconds"]
    print(f"extract: one hour of synthetic inD/heckstrasse (generation {t_gen:.1f} s, excluded)")
    print(
        f"  extract_betas           : {t_ext:9.2f} s wall, {c_ext:.2f} s CPU  (target < 60 s on 2 cores); "
        f"read {sec['read']:.2f} s, features {sec['features']:.2f} s, estimate {sec['estimate']:.2f} s"
    )
    print(
        f"  vehicles {len(table)}, decisions {prov['n_decisions']}, identifiable {n_id}, "
        f"λ̂ = {prov['lambda']:.3f} ± {prov['lambda_se'] or float('nan'):.3f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=5000)
    ap.add_argument("--loop-subset", type=int, default=300)
    ap.add_argument("--skip-extract", action="store_true")
    args = ap.parse_args()
    bench_solve(args.vehicles, args.loop_subset)
    if not args.skip_extract:
        bench_extract()


if __name__ == "__main__":
    main()
