"""How often the IRL's matched candidate is the driver's true one, with the measurement on (issue 14).

One synthetic recording per site and seed is generated under several measurement
settings from the same seed (the traffic is the same; only the noise draws differ).
The reference is the setting without noise and smoothing but with the same cuts
(warm-up, image border): on exact tracks the match is the generator's choice (its
error is the CSV rounding, ~1e-4 m/s). Decisions are joined on (driver, frame), the
driver identified by its ground-truth β (unique to 6 decimals).

Reports per setting: the share of decisions on the generator's 0.2-s schedule
(frame ≡ 0 mod 5; a track cut at the image border starts at any frame), the share
whose matched candidate equals the reference's, and the spread of the true
candidate's miss (speed at the end, mean speed; m/s).

Usage::

    python benchmarks/irl_noise_match.py [--site heckstrasse] [--duration 300] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent


def decisions(root: Path, rid: int) -> pd.DataFrame:
    from isgmt_data.ingest import read_recording
    from isgmt_data.irl.features import FeatureConfig, recording_decisions
    from isgmt_data.irl.types import chosen_first

    rec = read_recording(root / "data", rid, cache=False)
    res = recording_decisions(rec, FeatureConfig())
    # back to the generated order (chosen_first is its own inverse)
    rv, rm = chosen_first(res["choice"], res["residual"][..., 0], res["residual"][..., 1])
    res["residual"] = np.stack([rv, rm], axis=-1)
    gt = pd.read_csv(root / "groundtruth" / f"{rid:02d}_groundtruth.csv")
    tid = rec.meta_column("trackId").astype(np.int64)[res["selected"]][res["track"]]
    beta = gt.set_index("trackId")["beta"].reindex(tid).to_numpy()
    n = len(res["choice"])
    return pd.DataFrame({
        "beta": np.round(beta, 6), "frame": res["frame"], "choice": res["choice"],
        "n_valid": res["valid"].sum(axis=1), "idx": np.arange(n),
    }), res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--site", default="heckstrasse")
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise", default="0,0.02,0.05")
    a = ap.parse_args()
    from isgmt_data.synth import generate_dataset
    from isgmt_data.synth.measurement import MeasurementConfig

    ds = "rounD" if a.site in ("neuweiler", "kackertstrasse", "thiergarten") else "inD"
    out = {"site": a.site, "duration_s": a.duration, "seed": a.seed, "settings": []}
    ref = None
    for sd in [float(x) for x in a.noise.split(",")]:
        meas = MeasurementConfig(noise_m=sd, jitter_m=0.6 * sd, smooth=sd > 0)
        with tempfile.TemporaryDirectory() as tmp:
            root = Path(generate_dataset(Path(tmp) / f"{ds}-dataset-v1.1", dataset=ds, location=a.site,
                                         n_recordings=1, duration_s=a.duration, seed=a.seed, measurement=meas))
            rid = int(sorted(p.name[:2] for p in (root / "data").glob("*_tracks.csv"))[0])
            df, res = decisions(root, rid)
        row = {"noise_m": sd, "decisions": len(df), "on_schedule": float(np.mean(df["frame"] % 5 == 0))}
        if ref is None:
            ref = (df, res)
        else:
            rdf, rres = ref
            j = df.merge(rdf, on=["beta", "frame"], suffixes=("", "_ref"))
            on = j["frame"] % 5 == 0
            same = j["choice"] == j["choice_ref"]
            # the reference choice's miss in this setting: the observation error of the true candidate
            miss = res["residual"][j["idx"].to_numpy(), j["choice_ref"].to_numpy()]
            off = np.abs(j["choice"] - j["choice_ref"])
            row |= {
                "joined": len(j), "joined_on_schedule": int(on.sum()),
                "match_equals_truth": float(same.mean()),
                "match_equals_truth_on_schedule": float(same[on].mean()),
                "match_off_by_1": float((off == 1)[on].mean()), "match_off_by_2plus": float((off >= 2)[on].mean()),
                "true_miss_sd_v_end": float(np.std(miss[on.to_numpy(), 0])),
                "true_miss_sd_v_mean": float(np.std(miss[on.to_numpy(), 1])),
                "true_miss_corr": float(np.corrcoef(miss[on.to_numpy()].T)[0, 1]),
            }
        if ref is not None and ref[0] is df:  # the reference: its own miss (CSV rounding) and schedule
            miss0 = res["residual"][np.arange(len(df)), df["choice"].to_numpy()]
            row |= {"ref_miss_max": float(np.abs(miss0).max()) if len(df) else None}
        out["settings"].append(row)
        print(json.dumps(row), flush=True)
    (HERE / f"irl_noise_match_{a.site}.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
