"""How often the IRL's matched candidate is the driver's true one, with the measurement on (issue 14).

One synthetic recording per site and seed is generated under several measurement
settings from the same seed (the traffic is the same; only the noise draws differ).
The reference is the setting without noise and smoothing but with the same cuts
(warm-up, image border): on exact tracks the match is the generator's choice (its
error is the CSV rounding, ~1e-4 m/s). Decisions are joined on (driver, frame), the
driver identified by its ground-truth β (unique to 6 decimals).

Reports per noisy setting: the share of decisions whose matched (nearest) candidate is
the reference's, how far off the others are (in candidate levels), the spread of the
true candidate's miss (end speed, mean speed; m/s) and three fits of the noisy features
of the joined decisions (λ estimated; identifiable, converged vehicles): the nearest
candidate as the choice, the **true** candidate as the choice (what a perfect reading of
the choice would give: the remaining error is that of the rewards computed from the
noisy states) and the Gaussian observation model (the default); and how far the
measured state moves the candidates' R1 and R2 (:func:`reward_drift`).

Usage::

    python benchmarks/irl_noise_match.py [--site heckstrasse] [--duration 300] [--seed 0] [--noise 0,0.02,0.05]
        [--no-smooth]

Writes ``benchmarks/irl_noise_match_<site>.json`` (``…_no_smooth.json``).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent


def decisions(root: Path, rid: int) -> tuple[pd.DataFrame, dict, np.ndarray]:
    """Decisions of a recording (``recording_decisions``, residuals back in the generated
    order) and each selected vehicle's true β."""
    from isgmt_data.ingest import read_recording
    from isgmt_data.irl.features import FeatureConfig, recording_decisions
    from isgmt_data.irl.types import chosen_first

    rec = read_recording(root / "data", rid, cache=False)
    res = recording_decisions(rec, FeatureConfig())
    # back to the generated order (chosen_first is its own inverse)
    r1, r2, ok, rv, rm = chosen_first(res["choice"], res["r1"], res["r2"], res["valid"],
                                      res["residual"][..., 0], res["residual"][..., 1])
    res |= {"r1": r1, "r2": r2, "valid": ok, "residual": np.stack([rv, rm], axis=-1)}
    gt = pd.read_csv(root / "groundtruth" / f"{rid:02d}_groundtruth.csv")
    tid = rec.meta_column("trackId").astype(np.int64)[res["selected"]]
    beta_v = gt.set_index("trackId")["beta"].reindex(tid).to_numpy()
    df = pd.DataFrame({"beta": np.round(beta_v[res["track"]], 6), "frame": res["frame"],
                       "choice": res["choice"], "idx": np.arange(len(res["choice"]))})
    return df, res, beta_v


def fits(res: dict, rows: np.ndarray, chosen: np.ndarray, beta_v: np.ndarray) -> dict:
    """λ̂ and the β metrics of three readings of the choice on the decisions ``rows``."""
    from scipy.stats import spearmanr

    from isgmt_data.irl.estimator import MaxEntBetaEstimator
    from isgmt_data.irl.types import DecisionFeatures, chosen_first

    veh = res["track"][rows]
    order = np.argsort(veh, kind="stable")
    rows, veh = rows[order], veh[order]
    n_sel = len(res["selected"])
    out = {}
    for name, pick, model in (("nearest", res["choice"][rows], "nearest"), ("true choice", chosen[order], "nearest"),
                              ("gaussian", res["choice"][rows], "gaussian")):
        r1, r2, ok, rv, rm = chosen_first(pick, res["r1"][rows], res["r2"][rows], res["valid"][rows],
                                          res["residual"][rows, :, 0], res["residual"][rows, :, 1])
        f = DecisionFeatures(r1=r1, r2=r2, valid=ok, vehicle=veh, recording_id=np.zeros(n_sel, np.int64),
                             track_id=np.arange(n_sel), vehicle_class=np.array(["car"] * n_sel, object),
                             residual=np.stack([rv, rm], axis=-1))
        est = MaxEntBetaEstimator(observation=model).fit(f)
        sel = est.identifiable_ & est.converged_ & np.isfinite(beta_v)
        b, bh, se = beta_v[sel], est.beta_[sel], est.beta_se_[sel]
        out[name] = {"lambda_hat": round(float(est.lambda_), 2), "n": int(sel.sum()),
                     "spearman": round(float(spearmanr(bh, b)[0]), 3) if sel.sum() > 2 else None,
                     "rmse": round(float(np.sqrt(np.mean((bh - b) ** 2))), 3) if sel.any() else None,
                     "coverage90": round(float(np.mean(np.abs(bh - b) <= 1.645 * se)), 3) if sel.any() else None}
    return out


def reward_drift(res: dict, res0: dict, idx: np.ndarray, idx0: np.ndarray, lam: float = 100.0) -> dict:
    """How far the measured state moves the candidates' rewards, against the exact ones.

    Per joined decision, R1 and R2 of the candidates valid in both sets, each centred on
    its decision's mean (a shift common to all candidates does not change the choice);
    ``lam`` × the largest change is the change of a logit at the generator's λ.
    """
    both = res["valid"][idx] & res0["valid"][idx0]

    def centred(x: np.ndarray) -> np.ndarray:
        m = np.where(both, x, np.nan)
        return m - np.nanmean(m, axis=1, keepdims=True)

    r2_0 = np.where(res0["valid"][idx0], res0["r2"][idx0], np.nan)
    informative = np.nanmax(r2_0, axis=1) - np.nanmin(r2_0, axis=1) > 1e-9
    d1 = np.nanmax(np.abs(centred(res["r1"][idx]) - centred(res0["r1"][idx0])), axis=1)
    d2 = np.nanmax(np.abs(centred(res["r2"][idx]) - centred(res0["r2"][idx0])), axis=1)
    spread2 = (np.nanmax(r2_0, axis=1) - np.nanmin(r2_0, axis=1))[informative]
    return {
        "valid_set_differs": round(float(np.mean((res["valid"][idx] != res0["valid"][idx0]).any(axis=1))), 4),
        "informative_share": round(float(informative.mean()), 4),
        "r2_change_p50_p90_informative": [round(float(np.nanpercentile(d2[informative], q)), 4) for q in (50, 90)],
        "r2_spread_p50_informative": round(float(np.median(spread2)), 4),
        "logit_change_over_1_r2_informative": round(float(np.mean(lam * d2[informative] > 1.0)), 4),
        "logit_change_over_1_r1": round(float(np.mean(lam * d1 > 1.0)), 4),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--site", default="heckstrasse")
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise", default="0,0.02,0.05", help="noise levels [m]; the first is the reference (0)")
    ap.add_argument("--no-smooth", action="store_true",
                    help="noisy positions without the RTS smoothing (speeds stay exact): what the smoother adds")
    a = ap.parse_args()
    from isgmt_data.synth import generate_dataset
    from isgmt_data.synth.measurement import MeasurementConfig

    ds = "rounD" if a.site in ("neuweiler", "kackertstrasse", "thiergarten") else "inD"
    out = {"site": a.site, "duration_s": a.duration, "seed": a.seed, "smooth": not a.no_smooth, "settings": []}
    ref = None
    for sd in [float(x) for x in a.noise.split(",")]:
        meas = MeasurementConfig(noise_m=sd, jitter_m=0.6 * sd, smooth=sd > 0 and not a.no_smooth)
        with tempfile.TemporaryDirectory() as tmp:
            root = Path(generate_dataset(Path(tmp) / f"{ds}-dataset-v1.1", dataset=ds, location=a.site,
                                         n_recordings=1, duration_s=a.duration, seed=a.seed, measurement=meas))
            rid = int(sorted(p.name[:2] for p in (root / "data").glob("*_tracks.csv"))[0])
            df, res, beta_v = decisions(root, rid)
        row = {"noise_m": sd, "decisions": len(df), "on_schedule": round(float(np.mean(df["frame"] % 5 == 0)), 4)}
        if ref is None:
            ref, ref_res = df, res
            miss = res["residual"][np.arange(len(df)), df["choice"].to_numpy()]
            row["reference_median_miss"] = float(np.median(np.abs(miss).max(axis=-1))) if len(df) else None
            # the exact tracks' own fit (the nearest candidate is the choice there): the baseline
            row["fits"] = {"exact": fits(res, np.arange(len(df)), df["choice"].to_numpy(), beta_v)["true choice"]}
        else:
            j = df.merge(ref, on=["beta", "frame"], suffixes=("", "_ref"))
            idx, true_k = j["idx"].to_numpy(), j["choice_ref"].to_numpy()
            # the true candidate may be a twin (invalid) in the noisy candidate set
            usable = res["valid"][idx, true_k]
            same = (j["choice"] == j["choice_ref"]).to_numpy()
            off = np.abs(j["choice"] - j["choice_ref"]).to_numpy()
            miss = res["residual"][idx[usable], true_k[usable]]
            row |= {
                "joined": len(j), "true_candidate_valid": round(float(usable.mean()), 4),
                "match_equals_truth": round(float(same.mean()), 4),
                "match_off_by_1": round(float((off == 1).mean()), 4),
                "match_off_by_2plus": round(float((off >= 2).mean()), 4),
                "true_miss_sd": [round(float(x), 4) for x in miss.std(axis=0)],
                "true_miss_corr": round(float(np.corrcoef(miss.T)[0, 1]), 3),
                "rewards": reward_drift(res, ref_res, idx, j["idx_ref"].to_numpy()),
                "fits": fits(res, idx[usable], true_k[usable], beta_v),
            }
        out["settings"].append(row)
        print(json.dumps(row), flush=True)
    name = f"irl_noise_match_{a.site}" + ("_no_smooth" if a.no_smooth else "")
    (HERE / f"{name}.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
