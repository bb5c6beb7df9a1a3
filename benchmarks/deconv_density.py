"""The population density of β: deconvolution against the KDEs, on synthetic ground truth.

Three parts (issue 13), each written into one JSON (default
``benchmarks/deconv_density.json``):

``chain``
    Synthetic recordings → ``extract`` → density, for every cached dataset under
    ``--cache`` (folders ``NAME/<dataset>-dataset-v1.1`` with a ``betas.parquet`` beside
    them, as ``--generate`` writes them). Per dataset: TV to the true density of the old
    KDE (identifiable, converged β̂; ``fit-kde --method kde``), the paper's KDE of every
    finite β̂ (``--method paper``), the deconvolution (``--method deconvolve``) and, for
    reference, the KDE of the true β of all vehicles; the share of aggressive drivers
    (β < 0) of the truth against the deconvolution's 90 % interval.
``coverage``
    ``--datasets`` small datasets drawn from the IRL's own choice model
    (:func:`isgmt_data.synth.sample_decision_features`: ``--vehicles`` drivers, 3
    "recordings", β from the Heckstraße stand-in; a quarter as many from the bimodal
    and the skewed test densities), in two regimes (:data:`REGIMES`: λ = 8 with 5–30
    decisions per vehicle, λ = 4 with 1–15): the share of grid points where the 90 %
    bootstrap band covers the true density, how often the intervals of the mean and of
    the share β < 0 cover the true values, and the TVs.
``speed``
    The whole fit (smoothing by held-out recordings + 200 bootstrap replicates) on 5000
    vehicles of the choice model, and the per-vehicle curves on the same decisions.

Generating traffic is slow (tens of minutes per 3 × 1800 s on a busy 2-core machine):
``--generate NAME:DATASET:LOCATION:N:SECONDS:SEED:DENSITY`` (repeatable) generates and
extracts into the cache once; later runs reuse it.

Usage: ``python benchmarks/deconv_density.py [--cache DIR] [--parts chain,coverage,speed]``
"""

from __future__ import annotations

import argparse
import json
import os
import re
import time
from pathlib import Path

import numpy as np
import pandas as pd

from isgmt_data.density import GaussianKDE, tv_distance
from isgmt_data.density.fit import fit_betas, fit_deconvolved, select_betas
from isgmt_data.irl.types import read_betas_file

SUPPORT = (-1.0, 3.0)


def _truth(root: Path) -> tuple[pd.DataFrame, dict]:
    gt = root / "groundtruth"
    frames = []
    for f in sorted(gt.glob("*_groundtruth.csv")):
        df = pd.read_csv(f)
        df["recordingId"] = int(re.match(r"(\d+)_", f.name).group(1))
        frames.append(df)
    doc = json.loads((gt / "density.json").read_text())
    return pd.concat(frames, ignore_index=True), doc


def _share_below_zero(x: np.ndarray, p: np.ndarray) -> float:
    cdf = np.r_[0.0, np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(x))]
    return float(np.interp(0.0, x, cdf / cdf[-1]))


def generate(cache: Path, spec: str) -> None:
    from isgmt_data.irl import extract_betas, write_betas
    from isgmt_data.synth import generate_dataset
    from isgmt_data.synth.traffic import TrafficConfig

    # NAME:DATASET:LOCATION:N:SECONDS:SEED:DENSITY[:ARRIVAL_RATE per entry, 1/s]
    name, ds, loc, n, dur, seed, dens, *rate = spec.split(":")
    traffic = TrafficConfig(arrival_rate=float(rate[0])) if rate else None
    root = cache / name / f"{ds}-dataset-v1.1"
    if not (root / "groundtruth" / "density.json").is_file():
        generate_dataset(root, dataset=ds, location=loc, n_recordings=int(n), duration_s=float(dur),
                         seed=int(seed), density=dens, traffic=traffic)
    if not (cache / name / "betas.parquet").is_file():
        t0 = time.perf_counter()
        table, prov = extract_betas(root, ds, loc)
        write_betas(table, cache / name / "betas.parquet", prov)
        # timings stay out of betas.parquet (identical runs write identical bytes): beside it
        (cache / name / "extract.json").write_text(json.dumps(
            {"wall_s": round(time.perf_counter() - t0, 2), "seconds": prov["seconds"], "load": os.getloadavg()}))


def chain(cache: Path, n_bootstrap: int, names: list[str] | None = None) -> list[dict]:
    rows = []
    for betas in sorted(cache.glob("*/betas.parquet")):
        if names and betas.parent.name not in names:
            continue
        root = next(betas.parent.glob("*-dataset-v1.1"))
        table, meta = read_betas_file(betas)
        truth, doc = _truth(root)
        x, p = np.asarray(doc["x"]), np.asarray(doc["density"])
        old = fit_betas(select_betas(table, support=SUPPORT).table, support=SUPPORT)
        paper = fit_betas(select_betas(table, keep_all=True, support=SUPPORT).table, support=SUPPORT)
        t0 = time.perf_counter()
        dd = fit_deconvolved(table, SUPPORT, n_bootstrap, seed=0)
        t_fit = time.perf_counter() - t0
        joined = table.merge(truth[["recordingId", "trackId", "beta"]], on=["recordingId", "trackId"],
                             suffixes=("", "_true"))
        all_true = GaussianKDE(support=SUPPORT).fit(np.clip(joined["beta_true"], *SUPPORT))
        ident = joined[joined["identifiable"] & joined["converged"]]
        share_true = _share_below_zero(x, p)
        unc = dd.uncertainty_
        mean, lo, hi = dd.posterior(np.stack(list(joined["loglik_curve"])), _grid())
        bt = joined["beta_true"].to_numpy()
        rows.append({
            "dataset": betas.parent.name,
            "location": meta.get("isgmt.location"),
            "recordings": meta.get("isgmt.recordings"),
            "truth": doc.get("description"),
            "n_vehicles": int(len(table)),
            "n_identifiable": int(table["identifiable"].sum()),
            "n_informative": dd.n_informative_,
            "lambda_hat": meta.get("isgmt.lambda"),
            "lambda_se": meta.get("isgmt.lambda_se"),
            "lambda_se_robust": meta.get("isgmt.lambda_se_robust"),
            "extract": (json.loads((betas.parent / "extract.json").read_text())
                        if (betas.parent / "extract.json").is_file() else None),
            "tv_kde_identifiable": tv_distance(old, x, p),
            "tv_kde_paper_all_beta_hat": tv_distance(paper, x, p),
            "tv_deconvolution": tv_distance(dd.kde_, x, p),
            "tv_kde_true_beta_all": tv_distance(all_true, x, p),
            "true_mean_all": float(bt.mean()),
            "true_mean_identifiable": float(ident["beta_true"].mean()),
            "smoothing": dd.smoothing_,
            "share_negative_truth": share_true,
            "share_negative_deconvolution": unc["share_negative"],
            "share_negative_within_interval": bool(unc["share_negative"][1] <= share_true <= unc["share_negative"][2]),
            # the recorded drivers' own share (the truth above is the stand-in's population share)
            "share_negative_sample": float((truth["beta"] < 0).mean()),
            "mean_truth": float(np.trapezoid(x * p, x)),
            "mean_deconvolution": unc["mean"],
            "posterior_interval_coverage": float(np.mean((lo <= bt) & (bt <= hi))),
            "posterior_mean_rmse": float(np.sqrt(np.mean((mean - bt) ** 2))),
            "fit_seconds": round(t_fit, 2),
        })
        print(json.dumps(rows[-1]), flush=True)
    return rows


def _grid() -> np.ndarray:
    from isgmt_data.irl.types import CURVE_GRID

    return CURVE_GRID


def _choice_model_curves(density, n: int, seed: int, lam: float = 4.0, decisions=(1, 15)):
    from isgmt_data.irl import MaxEntBetaEstimator
    from isgmt_data.synth import sample_decision_features

    rng = np.random.default_rng(seed)
    beta = density.sample(rng, n)
    feats = sample_decision_features(
        beta, lam, n_decisions=rng.integers(decisions[0], decisions[1] + 1, n), seed=seed + 1
    )
    est = MaxEntBetaEstimator(lam=lam).fit(feats)
    return beta, est, est.loglik_curves(_grid())


#: Regimes of the choice-model datasets: (λ, fewest and most decisions per vehicle).
REGIMES = {"informative": (8.0, (5, 30)), "weak": (4.0, (1, 15))}


def coverage(n_datasets: int, n_vehicles: int, n_bootstrap: int, regime: str) -> dict:
    from isgmt_data.density.deconvolve import DeconvolvedDensity
    from isgmt_data.synth.standins import density_for

    lam, decisions = REGIMES[regime]
    out = {"n_datasets": n_datasets, "n_vehicles": n_vehicles, "n_bootstrap": n_bootstrap,
           "lambda": lam, "decisions_per_vehicle": list(decisions), "runs": []}
    for name in ("standin", "bimodal", "skewed"):
        dens = density_for(name, "heckstrasse")
        share_true = _share_below_zero(dens.x, dens.density)
        runs = []
        for k in range(n_datasets if name == "standin" else max(3, n_datasets // 4)):
            beta, est, curves = _choice_model_curves(dens, n_vehicles, seed=1000 * k + 13, lam=lam,
                                                     decisions=decisions)
            groups = np.arange(n_vehicles) % 3
            dd = DeconvolvedDensity(n_bootstrap=n_bootstrap, random_state=k).fit(curves, _grid(), groups=groups)
            u = dd.uncertainty_
            xb = np.asarray(u["x"])
            tb = np.interp(xb, dens.x, dens.density)
            ok = est.identifiable_ & est.converged_
            runs.append({
                "density": name,
                "band_coverage": float(np.mean((np.asarray(u["lower"]) <= tb) & (tb <= np.asarray(u["upper"])))),
                "mean_covered": bool(u["mean"][1] <= dens.mean <= u["mean"][2]),
                "share_negative_covered": bool(u["share_negative"][1] <= share_true <= u["share_negative"][2]),
                "tv_deconvolution": tv_distance(dd.kde_, dens.x, dens.density),
                "tv_kde_identifiable": tv_distance(GaussianKDE(support=SUPPORT).fit(est.beta_[ok]), dens.x, dens.density),
                "n_identifiable": int(ok.sum()),
            })
        out["runs"] += runs
        summary = {k: float(np.mean([r[k] for r in runs])) for k in
                   ("band_coverage", "mean_covered", "share_negative_covered", "tv_deconvolution", "tv_kde_identifiable")}
        out[name] = {"n": len(runs), **summary}
        print(regime, name, json.dumps(out[name]), flush=True)
    return out


def speed(n: int = 5000, n_bootstrap: int = 200) -> dict:
    from isgmt_data.density.deconvolve import DeconvolvedDensity
    from isgmt_data.synth.standins import density_for

    beta, est, _ = _choice_model_curves(density_for("standin", "heckstrasse"), n, seed=3)
    t0 = time.perf_counter()
    curves = est.loglik_curves(_grid())
    t_curves = time.perf_counter() - t0
    t1 = time.perf_counter()
    est.fit(est._features)
    t_estimate = time.perf_counter() - t1
    groups = np.arange(n) % 3
    t2 = time.perf_counter()
    dd = DeconvolvedDensity(n_bootstrap=0).fit(curves, _grid(), groups=groups)
    t_fit = time.perf_counter() - t2
    t3 = time.perf_counter()
    dd = DeconvolvedDensity(n_bootstrap=n_bootstrap).fit(curves, _grid(), groups=groups)
    t_all = time.perf_counter() - t3
    out = {
        "n_vehicles": n, "n_decisions": int(est._features.n_decisions), "n_bootstrap": n_bootstrap,
        "curves_seconds": round(t_curves, 2), "estimator_fit_seconds_lambda_given": round(t_estimate, 2),
        "deconvolution_without_bootstrap_seconds": round(t_fit, 2),
        "deconvolution_with_bootstrap_seconds": round(t_all, 2),
        "bootstrap_iterations": dd.bootstrap_iterations_, "bootstrap_exact_refits": dd.bootstrap_refits_,
    }
    try:
        out["load_average_1min"] = float(open("/proc/loadavg").read().split()[0])
    except OSError:
        pass
    print(json.dumps(out), flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, default=Path("/tmp/deconv_cache"))
    ap.add_argument("--generate", action="append", default=[])
    ap.add_argument("--parts", default="chain,coverage,speed")
    ap.add_argument("--only", default="", help="chain: these cached datasets (comma list); their rows "
                    "replace those of the same name in the JSON, the others are kept")
    ap.add_argument("--datasets", type=int, default=20)
    ap.add_argument("--vehicles", type=int, default=600)
    ap.add_argument("--bootstrap", type=int, default=200)
    ap.add_argument("--regimes", default=",".join(REGIMES), help="coverage regimes to run")
    ap.add_argument("--json", type=Path, default=Path(__file__).with_name("deconv_density.json"))
    args = ap.parse_args()
    for spec in args.generate:
        generate(args.cache, spec)
    parts = args.parts.split(",")
    doc = json.loads(args.json.read_text()) if args.json.is_file() else {}
    doc["note"] = ("measured on the traffic generator of the commit that wrote this file "
                   "(helper 'synth' is rewriting it); timings on a shared 2-core machine")

    def save() -> None:  # after every part: a long run that is stopped keeps what it has
        args.json.write_text(json.dumps(doc, indent=1) + "\n")

    if "chain" in parts:
        names = [x for x in args.only.split(",") if x]
        rows = chain(args.cache, args.bootstrap, names or None)
        kept = [r for r in doc.get("chain", []) if names and r["dataset"] not in names]
        doc["chain"] = sorted(kept + rows, key=lambda r: r["dataset"])
        save()
    if "coverage" in parts:
        doc.setdefault("coverage", {})
        for r in args.regimes.split(","):
            doc["coverage"][r] = coverage(args.datasets, args.vehicles, args.bootstrap, r)
            save()
    if "speed" in parts:
        doc["speed"] = speed(n_bootstrap=args.bootstrap)
        save()


if __name__ == "__main__":
    main()
