"""Recovery of β and λ by ``extract`` on synthetic recordings with known ground truth.

Generates synthetic Heckstraße (inD) and Neuweiler (rounD) datasets with
:func:`isgmt_data.synth.generate_dataset`, runs :func:`isgmt_data.irl.extract_betas`
on each (λ estimated), joins the result with the ground truth in ``ROOT/groundtruth/``
(which ``extract`` never reads) and reports, over the identifiable and converged
vehicles: Spearman(β̂, β), RMSE, the share of 90% intervals β̂ ± 1.645·SE that cover the
truth, and λ̂ against the generator's λ. Writes a scatter plot per location
(``docs/img/irl_recovery_<location>.png``) and all metrics as JSON
(``docs/img/irl_recovery.json``).

Usage: ``python benchmarks/irl_recovery.py [--recordings N] [--duration SEC] [--seed S] [--out DIR]``
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

SITES = (("inD", "heckstrasse"), ("rounD", "neuweiler"))
#: Targets of issue 3, over identifiable vehicles.
TARGETS = {"spearman_min": 0.85, "rmse_max": 0.3, "coverage90": (0.85, 0.95), "n_identifiable_min": 300}


def load_truth(root: Path) -> tuple[pd.DataFrame, dict]:
    """Ground truth of a synthetic dataset: per-vehicle β and the generator's facts.

    Reads ``root/groundtruth/XX_groundtruth.csv`` (trackId, beta, …; the recording id
    from the file name) and ``root/groundtruth/density.json`` (λ under ``lambda``).
    """
    import re

    gt = Path(root) / "groundtruth"
    if not gt.is_dir():
        raise SystemExit(f"{root}: no groundtruth/ folder; is this a synthetic dataset?")
    frames = []
    for p in sorted(gt.glob("*_groundtruth.csv")):
        m = re.match(r"^(\d+)_groundtruth\.csv$", p.name)
        if not m:
            continue
        df = pd.read_csv(p)
        df["recordingId"] = int(m.group(1))
        frames.append(df[["recordingId", "trackId", "beta"]])
    if not frames:
        raise SystemExit(f"{gt}: no XX_groundtruth.csv with trackId, beta")
    facts = {}
    dens = gt / "density.json"
    if dens.is_file():
        doc = json.loads(dens.read_text(encoding="utf-8"))
        facts = {k: v for k, v in doc.items() if not isinstance(v, list | dict)}
    truth = pd.concat(frames, ignore_index=True)
    truth = truth.astype({"recordingId": "int64", "trackId": "int64"})
    return truth.rename(columns={"beta": "beta_true"}), facts


def recovery_metrics(joined: pd.DataFrame) -> dict:
    """Spearman, RMSE, bias and 90% coverage of β̂ against the truth (rows as given)."""
    from scipy.stats import spearmanr

    b, t, se = (joined[c].to_numpy(float) for c in ("beta", "beta_true", "beta_se"))
    err = b - t
    return {
        "n": int(len(b)),
        "spearman": float(spearmanr(b, t)[0]) if len(b) > 2 else None,
        "rmse": float(np.sqrt(np.mean(err**2))) if len(b) else None,
        "bias": float(np.mean(err)) if len(b) else None,
        "coverage90": float(np.mean(np.abs(err) <= 1.645 * se)) if len(b) else None,
        "median_se": float(np.median(se)) if len(b) else None,
    }


def scatter(joined: pd.DataFrame, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.6, 5.4), dpi=110)
    ok = joined["identifiable"] & joined["converged"]
    rest = joined[~ok]
    ax.scatter(rest["beta_true"], rest["beta"], s=6, c="0.75", label=f"not identifiable ({len(rest)})")
    sel = joined[ok]
    ax.errorbar(
        sel["beta_true"], sel["beta"], yerr=1.645 * sel["beta_se"], fmt="o", ms=2.5, lw=0.4,
        alpha=0.6, color="tab:blue", ecolor="tab:blue", label=f"identifiable ({len(sel)}), 90% interval",
    )
    ax.plot([-1, 3], [-1, 3], "k--", lw=1, label="β̂ = β")
    ax.set_xlim(-1.1, 3.1)
    ax.set_ylim(-1.1, 3.1)
    ax.set_xlabel("true β (generator)")
    ax.set_ylabel("β̂ (extract)")
    ax.set_title(title, fontsize=8)
    ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def oracle_site(dataset: str, location: str, n_recordings: int, duration_s: float, seed: int, lam: float) -> dict:
    """The estimator alone, on the generator's own candidate sets and choices.

    Simulates the same kind of traffic as :func:`generate_dataset` (same scene, stand-in
    density, speed limit, λ; not the same seeds, so other drivers) and fits
    :class:`MaxEntBetaEstimator` to the R1/R2 the drivers actually chose from. This
    separates the estimator from the feature reconstruction: if recovery is good here
    and poor on the recordings, the features rebuilt from trajectories differ from the
    generator's.
    """
    from isgmt_data.ingest import get_location
    from isgmt_data.irl.estimator import MaxEntBetaEstimator
    from isgmt_data.irl.types import DecisionFeatures, chosen_first
    from isgmt_data.scenes import get_scene
    from isgmt_data.synth.standins import standin_density
    from isgmt_data.synth.traffic import simulate_traffic

    loc = get_location(dataset, location)
    scene = get_scene(loc.slug)
    dens = standin_density(loc.slug)
    speed = float(loc.speed_limit or scene.speed_limit)
    r1s, r2s, oks, vehs, betas = [], [], [], [], []
    n_veh = 0
    for i in range(n_recordings):
        tr = simulate_traffic(scene, duration_s=duration_s, seed=10_000 + seed * 100 + i, lam=lam, standin=dens, speed_limit=speed)
        d = tr.decisions
        r1, r2, ok = chosen_first(d["choice"], d["r1"], d["r2"], d["valid"])
        uv, idx = np.unique(d["vehicle"], return_inverse=True)
        r1s.append(r1)
        r2s.append(r2)
        oks.append(ok)
        vehs.append(idx + n_veh)
        betas.append(tr.beta[uv])
        n_veh += len(uv)
    veh = np.concatenate(vehs)
    order = np.argsort(veh, kind="stable")
    r1, r2, ok = np.concatenate(r1s)[order], np.concatenate(r2s)[order], np.concatenate(oks)[order]
    feats = DecisionFeatures(
        r1=r1, r2=r2, valid=ok, vehicle=veh[order].astype(np.int64),
        recording_id=np.zeros(n_veh, np.int64), track_id=np.arange(n_veh, dtype=np.int64),
        vehicle_class=np.array(["car"] * n_veh, dtype=object),
    )
    est = MaxEntBetaEstimator().fit(feats)
    joined = est.to_frame()
    joined["beta_true"] = np.concatenate(betas)
    ok = joined["identifiable"] & joined["converged"]
    return {
        "n_vehicles": int(n_veh),
        "lambda_true": lam,
        "lambda_hat": float(est.lambda_),
        "lambda_se": float(est.lambda_se_),
        "identifiable": recovery_metrics(joined[ok]),
    }


def run_site(dataset: str, location: str, n_recordings: int, duration_s: float, seed: int, workdir: Path, out: Path) -> dict:
    from isgmt_data.irl.pipeline import extract_betas
    from isgmt_data.synth import generate_dataset

    t0 = time.perf_counter()
    root = Path(
        generate_dataset(
            workdir / f"{dataset}-dataset-v1.1-{location}", dataset=dataset, location=location,
            n_recordings=n_recordings, duration_s=duration_s, seed=seed,
        )
    )
    t_gen = time.perf_counter() - t0
    t0 = time.perf_counter()
    table, prov = extract_betas(root, dataset, location)
    t_ext = time.perf_counter() - t0
    truth, facts = load_truth(root)
    joined = table.merge(truth, on=["recordingId", "trackId"], how="left", validate="one_to_one")
    missing = int(joined["beta_true"].isna().sum())
    joined = joined[joined["beta_true"].notna()]
    ok = joined["identifiable"] & joined["converged"]
    lam_true = facts.get("lambda")
    res = {
        "dataset": dataset,
        "location": location,
        "recordings": prov["recordings"],
        "duration_s": duration_s,
        "seed": seed,
        "n_vehicles": int(len(table)),
        "n_without_truth": missing,
        "n_identifiable": int(joined["identifiable"].sum()),
        "n_converged": int(joined["converged"].sum()),
        "lambda_true": lam_true,
        "lambda_hat": prov["lambda"],
        "lambda_se": prov["lambda_se"],
        "identifiable": recovery_metrics(joined[ok]),
        "all": recovery_metrics(joined),
        "seconds": {"generate": round(t_gen, 2), "extract": round(t_ext, 2), **prov["seconds"]},
    }
    # How recovery depends on the per-vehicle information: data Fisher information
    # I = 1/se² − 1/σ0² (se includes the prior's precision), thresholds ⇔ data-alone SE.
    prior = prov["irl"]["estimator"]["prior"]
    prec0 = 0.0 if prior is None else 1.0 / prior[1] ** 2
    info = 1.0 / joined["beta_se"].to_numpy(float) ** 2 - prec0
    res["by_information"] = {
        f"I>={thr:g} (SE<={thr ** -0.5:.2g})": recovery_metrics(joined[joined["converged"] & (info >= thr)])
        for thr in (1.0, 4.0, 16.0)
    }
    if lam_true is not None:
        res["oracle"] = oracle_site(dataset, location, n_recordings, duration_s, seed, float(lam_true))
    m = res["identifiable"]
    title = (
        f"synthetic {dataset} {location}: {m['n']} identifiable of {len(joined)} vehicles\n"
        f"Spearman {m['spearman']:.3f}, RMSE {m['rmse']:.3f}, 90% coverage {m['coverage90']:.3f}; "
        f"λ̂ = {prov['lambda']:.3g} ± {prov['lambda_se'] or float('nan'):.2g} (true {lam_true})"
    )
    scatter(joined, title, out / f"irl_recovery_{location}.png")
    return res


def markdown_table(results: list[dict]) -> str:
    """The recovery table of ``docs/irl.md`` (one column per location)."""

    def f(x, fmt):
        return "–" if x is None else format(x, fmt)

    rows = [
        ("vehicles / identifiable", lambda r: f"{r['n_vehicles']:,} / {r['identifiable']['n']:,}", "≥ 300 identifiable"),
        ("Spearman(β̂, β)", lambda r: f(r["identifiable"]["spearman"], ".3f"), "≥ 0.85"),
        ("RMSE", lambda r: f(r["identifiable"]["rmse"], ".3f"), "≤ 0.3"),
        ("90 % interval coverage", lambda r: f(r["identifiable"]["coverage90"], ".3f"), "0.85–0.95"),
        ("median SE of β̂", lambda r: f(r["identifiable"]["median_se"], ".2f"), ""),
        (
            "λ̂ (true)",
            lambda r: f"{r['lambda_hat']:.4g} ± {f(r['lambda_se'], '.2g')} ({r['lambda_true']:g})",
            "",
        ),
        (
            "oracle: identifiable, Spearman, RMSE, coverage",
            lambda r: ", ".join(
                [str(r["oracle"]["identifiable"]["n"])]
                + [f(r["oracle"]["identifiable"][k], ".3f") for k in ("spearman", "rmse", "coverage90")]
            )
            if "oracle" in r
            else "–",
            "",
        ),
        (
            "previous rule (information at β̂ ≥ 1): n, Spearman, RMSE, coverage",
            lambda r: ", ".join(
                [str(r["by_information"]["I>=1 (SE<=1)"]["n"])]
                + [f(r["by_information"]["I>=1 (SE<=1)"][k], ".3f") for k in ("spearman", "rmse", "coverage90")]
            ),
            "",
        ),
        ("extract time (generation)", lambda r: f"{r['seconds']['extract']:.1f} s ({r['seconds']['generate']:.1f} s)", ""),
    ]
    head = "| | " + " | ".join(r["location"] for r in results) + " | target |"
    sep = "|---" * (len(results) + 2) + "|"
    body = [f"| {name} | " + " | ".join(fn(r) for r in results) + f" | {tgt} |" for name, fn, tgt in rows]
    return "\n".join([head, sep, *body])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--recordings", default="heckstrasse=3,neuweiler=8",
        help="synthetic recordings per location: N for all, or LOC=N,LOC=N (Heckstraße has 3 ids)",
    )
    ap.add_argument("--duration", type=float, default=1800.0, help="seconds per recording")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs" / "img")
    ap.add_argument("--sites", default=",".join(loc for _, loc in SITES), help="comma-separated locations")
    args = ap.parse_args()
    wanted = set(args.sites.split(","))
    if "=" in args.recordings:
        per_site = {k: int(v) for k, v in (kv.split("=") for kv in args.recordings.split(","))}
    else:
        per_site = {loc: int(args.recordings) for _, loc in SITES}
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for ds, loc in SITES:
            if loc not in wanted:
                continue
            r = run_site(ds, loc, per_site.get(loc, 3), args.duration, args.seed, Path(tmp), args.out)
            results.append(r)
            m = r["identifiable"]
            for k, v in r["by_information"].items():
                if v["n"] > 2:
                    print(
                        f"    {k:18s}: n {v['n']:5d}  Spearman {v['spearman']:.3f}  RMSE {v['rmse']:.3f}  "
                        f"90% coverage {v['coverage90']:.3f}"
                    )
            if "oracle" in r:
                o, om = r["oracle"], r["oracle"]["identifiable"]
                print(
                    f"    oracle (generator's own candidate sets): {o['n_vehicles']} vehicles, "
                    f"{om['n']} identifiable, Spearman {om['spearman']:.3f}, RMSE {om['rmse']:.3f}, "
                    f"90% coverage {om['coverage90']:.3f}, λ̂ {o['lambda_hat']:.4g} ± {o['lambda_se']:.2g}"
                )
            print(
                f"{ds}/{loc}: {r['n_vehicles']} vehicles, {m['n']} identifiable+converged | "
                f"Spearman {m['spearman']:.3f} (≥ {TARGETS['spearman_min']}) | RMSE {m['rmse']:.3f} "
                f"(≤ {TARGETS['rmse_max']}) | 90% coverage {m['coverage90']:.3f} (0.85–0.95) | "
                f"λ̂ {r['lambda_hat']:.4g} ± {r['lambda_se'] or float('nan'):.2g} vs true {r['lambda_true']} | "
                f"extract {r['seconds']['extract']:.1f} s (generation {r['seconds']['generate']:.1f} s)"
            )
    print(markdown_table(results))
    args.out.mkdir(parents=True, exist_ok=True)
    doc = {"targets": TARGETS, "results": results}
    (args.out / "irl_recovery.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out / 'irl_recovery.json'} and the scatter plots")


if __name__ == "__main__":
    main()
