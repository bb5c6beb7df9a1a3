"""Realism of the synthetic recordings (issue 14): overlaps, standing, throughput, timing, recovery.

Parts, each written to ``benchmarks/synth_realism_<part>.json``, all of them to the
Markdown tables of ``benchmarks/synth_realism.md``:

- ``realism``: per location, ``generate_dataset`` (exact tracks) for ``--duration`` s,
  then the realism report (:func:`isgmt_data.realism.recording_realism`) and the
  simulator's own counts (overlap holds, deadlock-breaker decisions): overlapping pairs,
  vehicles standing > 60 s, throughput per entry against the configured arrival rate.
- ``timing``: one script, one process: ``simulate_traffic`` at Heckstraße with the right
  of way off (the model before issue 14) and on, same seed, duration, arrival rate
  (0.1 /s per arm) and truck sizes; seconds per simulated hour and their ratio (the
  machine is shared: the ratio is the number).
- ``recovery``: ``extract`` on measured recordings (noise, smoothing, cuts) at
  Heckstraße and Neuweiler, two seeds, per noise level; Spearman, RMSE, 90 % coverage
  over the identifiable vehicles (the metrics of ``benchmarks/irl_recovery.py``).

Usage::

    python benchmarks/synth_realism.py realism [--duration 7200] [--locations a,b]
    python benchmarks/synth_realism.py timing [--duration 600]
    python benchmarks/synth_realism.py recovery [--duration 1800] [--noise 0,0.05] [--append]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
OUT_MD = HERE / "synth_realism.md"
#: each part writes its own file (parts can run at the same time); the table reads all
PARTS = ("realism", "realism_right_of_way", "timing", "recovery", "irl")
LOCATIONS = (("inD", "heckstrasse"), ("inD", "neukoellner"), ("inD", "bendplatz"), ("inD", "frankenburg"),
             ("rounD", "neuweiler"), ("rounD", "kackertstrasse"), ("rounD", "thiergarten"))


def _path(part: str) -> Path:
    return HERE / f"synth_realism_{part}.json"


def _save(part: str, result) -> None:
    _path(part).write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    doc = {k: json.loads(_path(k).read_text()) for k in PARTS if _path(k).is_file()}
    OUT_MD.write_text(markdown(doc))


def realism(duration: float, locations: list[str], seed: int, right_of_way: bool, on_row=None) -> list[dict]:
    """Realism report of one recording of ``duration`` s per location."""
    from isgmt_data.ingest import read_recording
    from isgmt_data.realism import recording_realism
    from isgmt_data.scenes import get_scene
    from isgmt_data.synth import generate_dataset
    from isgmt_data.synth.right_of_way import RightOfWayConfig
    from isgmt_data.synth.traffic import DEFAULT_ARRIVAL_RATE, FREE_ARRIVAL_RATE, TrafficConfig

    rows = []
    dataset_of = {loc: ds for ds, loc in LOCATIONS}
    for loc in locations:  # in the order asked
        ds = dataset_of[loc]
        scene = get_scene(loc)
        rate = (DEFAULT_ARRIVAL_RATE if right_of_way else FREE_ARRIVAL_RATE)[scene.kind]
        traffic = TrafficConfig(right_of_way=RightOfWayConfig(enabled=right_of_way))
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            root = generate_dataset(Path(tmp) / f"{ds}-dataset-v1.1", dataset=ds, location=loc,
                                    n_recordings=1, duration_s=duration, seed=seed, traffic=traffic)
            t_gen = time.perf_counter() - t0
            rid = int(sorted(p.name[:2] for p in (root / "data").glob("*_tracks.csv"))[0])
            rep = recording_realism(read_recording(root / "data", rid, cache=False))
        thr = rep["throughput_per_h"]
        want = rate * 3600.0
        # entries are the compass sectors of the first positions; the rate is per arm
        dev = {k: round(v / want - 1.0, 4) for k, v in thr.items()}
        rows.append({
            "location": loc, "dataset": ds, "duration_s": duration, "seed": seed, "right_of_way": right_of_way,
            "arrival_rate_per_arm": rate, "generate_s": round(t_gen, 1),
            "vehicles": rep["vehicles"], "overlapping_pairs": rep["overlapping_pairs"],
            "standing_over_60s": rep["standing_over"], "longest_standing_s": rep["longest_standing_s"],
            "throughput_per_h": thr, "throughput_rel_dev": dev,
            "speed": rep["speed"], "acceleration": rep["acceleration"], "pet": rep["pet"], "ttc": rep["ttc"],
        })
        print(json.dumps(rows[-1]), flush=True)
        if on_row is not None:  # the table so far (a long run keeps what it has measured)
            on_row(rows)
    return rows


def timing(duration: float, seed: int) -> dict:
    """Seconds per simulated hour at Heckstraße, right of way off and on, same process."""
    from isgmt_data.scenes import get_scene
    from isgmt_data.synth.right_of_way import RightOfWayConfig
    from isgmt_data.synth.traffic import TrafficConfig, simulate_traffic

    scene = get_scene("heckstrasse")
    out = {"duration_s": duration, "seed": seed}
    for name, row in (("before (no right of way)", RightOfWayConfig(enabled=False)),
                      ("right of way, hold only (no re-plan)", RightOfWayConfig(enabled=True, replan=False)),
                      ("after", RightOfWayConfig(enabled=True))):
        t0, c0 = time.perf_counter(), time.process_time()
        # the same traffic for both (rate and truck sizes of the right-of-way defaults):
        # only the rules differ
        cfg = TrafficConfig(right_of_way=row, arrival_rate=0.1, truck_length=(7.0, 9.0))
        tr = simulate_traffic(scene, duration_s=duration, seed=seed, config=cfg)
        sec, cpu = time.perf_counter() - t0, time.process_time() - c0
        out[name] = {"seconds": round(sec, 1), "s_per_sim_hour": round(sec * 3600.0 / duration, 1),
                     "cpu_seconds": round(cpu, 1), "cpu_s_per_sim_hour": round(cpu * 3600.0 / duration, 1),
                     "vehicles": int(len(tr.route)), "holds": int(tr.n_holds),
                     "forced": int(tr.decisions["forced"].sum())}
        print(name, out[name], flush=True)
    out["ratio_after_before"] = round(out["after"]["seconds"] / out["before (no right of way)"]["seconds"], 2)
    out["cpu_ratio_after_before"] = round(out["after"]["cpu_seconds"] / out["before (no right of way)"]["cpu_seconds"], 2)
    return out


def recovery(duration: float, noise: list[float], seeds: list[int], recordings: int, on_row=None,
             sites: tuple[str, ...] = ("heckstrasse", "neuweiler")) -> list[dict]:
    """IRL recovery on measured recordings, per noise level [m], site and seed.

    Each recording is generated once; its features (``build_features``, as ``extract``)
    are fitted twice in the same process: the nearest candidate taken as the choice
    (``observation="nearest"``, the IRL before issue 14's observation model) and the
    default (``"auto"``: the Gaussian observation model on measured tracks, the nearest
    candidate on exact ones). Metrics over the identifiable, converged vehicles with a
    ground-truth β (the metrics of ``benchmarks/irl_recovery.py``).
    """
    sys.path.insert(0, str(HERE))
    from irl_recovery import load_truth, recovery_metrics

    from isgmt_data.ingest import read_recording
    from isgmt_data.irl.estimator import MaxEntBetaEstimator
    from isgmt_data.irl.features import build_features
    from isgmt_data.synth import generate_dataset
    from isgmt_data.synth.measurement import MeasurementConfig

    dataset_of = {loc: ds for ds, loc in LOCATIONS}
    rows = []
    for sd in noise:
        meas = MeasurementConfig(noise_m=sd, jitter_m=0.6 * sd, smooth=sd > 0)
        for loc in sites:
            ds = dataset_of[loc]
            for seed in seeds:
                with tempfile.TemporaryDirectory() as tmp:
                    t0 = time.perf_counter()
                    root = Path(generate_dataset(Path(tmp) / f"{ds}-dataset-v1.1", dataset=ds, location=loc,
                                                 n_recordings=recordings, duration_s=duration, seed=seed,
                                                 measurement=meas))
                    t_gen = time.perf_counter() - t0
                    rids = sorted(int(p.name[:2]) for p in (root / "data").glob("*_tracks.csv"))
                    recs = [read_recording(root / "data", r, cache=False) for r in rids]
                    c0 = time.process_time()
                    feats = build_features(recs)
                    t_feat = time.process_time() - c0
                    truth, _ = load_truth(root)
                for model in ("nearest", "auto"):
                    c0 = time.process_time()
                    est = MaxEntBetaEstimator(observation=model).fit(feats)
                    t_fit = time.process_time() - c0
                    table = est.to_frame()
                    j = table.merge(truth, on=["recordingId", "trackId"], how="left")
                    j = j[j["beta_true"].notna()]
                    ok = j["identifiable"] & j["converged"]
                    cov = est.observation_cov_
                    rows.append({"noise_m": sd, "jitter_m": 0.6 * sd, "location": loc, "seed": seed,
                                 "recordings": recordings, "duration_s": duration, "model": model,
                                 "observation": est.observation_,
                                 "observation_sd": None if cov is None else [round(float(np.sqrt(cov[0, 0])), 4),
                                                                              round(float(np.sqrt(cov[1, 1])), 4)],
                                 "observation_corr": None if cov is None else
                                 round(float(cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1])), 3),
                                 "em_rounds": len(est.observation_em_),
                                 "vehicles": int(len(table)), "decisions": int(feats.n_decisions),
                                 "n_identifiable": int(ok.sum()), "lambda_hat": float(est.lambda_),
                                 "generate_s": round(t_gen, 1), "features_cpu_s": round(t_feat, 1),
                                 "fit_cpu_s": round(t_fit, 1),
                                 **{k: v for k, v in recovery_metrics(j[ok]).items()}})
                    print(json.dumps(rows[-1]), flush=True)
                    if on_row is not None:  # a long run keeps what it has measured
                        on_row(rows)
    return rows


def irl_before_after(duration: float, seed: int, locations: list[str]) -> list[dict]:
    """β recovery from exact tracks with the right of way off (before) and on (after).

    The chain of ``tests/irl/test_recovery.py`` (files written and read back, features,
    :class:`~isgmt_data.irl.estimator.MaxEntBetaEstimator`), one recording per location.
    """
    sys.path.insert(0, str(HERE.parent / "tests" / "irl"))
    from scipy.stats import spearmanr
    from test_recovery import _recover

    from isgmt_data.synth import generate_dataset
    from isgmt_data.synth.right_of_way import RightOfWayConfig
    from isgmt_data.synth.traffic import TrafficConfig

    rows = []
    for ds, loc in LOCATIONS:
        if loc not in locations:
            continue
        for name, on in (("before (no right of way)", False), ("after (right of way)", True)):
            traffic = TrafficConfig(right_of_way=RightOfWayConfig(enabled=on))
            with tempfile.TemporaryDirectory() as tmp:
                root = generate_dataset(Path(tmp) / f"{ds}-dataset-v1.1", dataset=ds, location=loc,
                                        n_recordings=1, duration_s=duration, seed=seed, traffic=traffic)
                rid = int(sorted(p.name[:2] for p in (root / "data").glob("*_tracks.csv"))[0])
                feats, est, beta = _recover(root, [rid])
            idf = est.identifiable_ & est.converged_ & np.isfinite(beta)
            b, bh, se = beta[idf], est.beta_[idf], est.beta_se_[idf]
            rows.append({"location": loc, "setting": name, "duration_s": duration, "seed": seed,
                         "vehicles": int(len(beta)), "identifiable": int(idf.sum()),
                         "lambda_hat": round(float(est.lambda_), 2),
                         "spearman": round(float(spearmanr(bh, b)[0]), 3) if idf.sum() > 2 else None,
                         "rmse": round(float(np.sqrt(np.mean((bh - b) ** 2))), 3) if idf.sum() else None,
                         "coverage90": round(float(np.mean(np.abs(bh - b) <= 1.645 * se)), 3) if idf.sum() else None})
            print(json.dumps(rows[-1]), flush=True)
    return rows


def markdown(doc: dict) -> str:
    """The committed tables."""
    lines = ["# Synthetic realism (benchmarks/synth_realism.py)", ""]
    for key in ("realism", "realism_right_of_way"):
        if key not in doc:
            continue
        lines += [f"Right of way {'on' if key.endswith('way') else 'off (the default)'}:", "", "| location | h | vehicles | overlapping pairs | standing > 60 s (longest s) | "
                  "throughput / configured rate − 1 per entry | speed p50 [m/s] | PET p5 / p50 [s] | TTC p5 [s] |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in doc[key]:
            dev = ", ".join(f"{k} {v:+.0%}" for k, v in r["throughput_rel_dev"].items())
            lines.append(
                f"| {r['location']} | {r['duration_s'] / 3600:.2f} | {r['vehicles']} | {r['overlapping_pairs']} | "
                f"{r['standing_over_60s']} ({r['longest_standing_s']:g}) | {dev} | {r['speed']['p50']} | "
                f"{r['pet']['p5']} / {r['pet']['p50']} | {r['ttc']['p5']} |")
        lines.append("")
    if "timing" in doc:
        t = doc["timing"]
        b, a = t["before (no right of way)"], t["after"]
        cpu = (f" CPU (time.process_time): before {b['cpu_s_per_sim_hour']} s, after {a['cpu_s_per_sim_hour']} s "
               f"per simulated hour (ratio {t['cpu_ratio_after_before']})." if "cpu_seconds" in a else "")
        lines += [f"Timing, Heckstraße {t['duration_s']:g} s, seed {t['seed']}: wall before {b['s_per_sim_hour']} s "
                  f"per simulated hour, after {a['s_per_sim_hour']} s (ratio {t['ratio_after_before']});{cpu} "
                  f"After: {a['holds']} overlap holds, {a['forced']} deadlock-breaker decisions."]
        h = t.get("right of way, hold only (no re-plan)")
        if h is not None:
            lines += [f"Without the re-plan (hold only): {h['cpu_s_per_sim_hour']} s CPU per simulated hour, "
                      f"{h['holds']} overlap holds (the re-plan's cost: CPU ratio "
                      f"{a['cpu_seconds'] / max(h['cpu_seconds'], 1e-9):.2f})."]
        lines += [""]
    if "irl" in doc:
        lines += ["IRL recovery from exact tracks, one recording, before / after the right of way "
                  "(`python benchmarks/synth_realism.py irl`):", "",
                  "| location | setting | s | seed | vehicles | identifiable | λ̂ | Spearman | RMSE | 90 % coverage |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r in doc["irl"]:
            lines.append(f"| {r['location']} | {r['setting']} | {r['duration_s']:g} | {r['seed']} | {r['vehicles']} | "
                         f"{r['identifiable']} | {r['lambda_hat']} | {r['spearman']} | {r['rmse']} | {r['coverage90']} |")
        lines.append("")
    if "recovery" in doc:
        lines += ["IRL recovery on measured recordings (`python benchmarks/synth_realism.py recovery`; "
                  "model: `nearest` = the nearest candidate taken as the choice, `auto` = the default, "
                  "the Gaussian observation model on measured tracks):", "",
                  "| noise [m] | location | seed | s | model | identifiable | Spearman | RMSE | 90 % coverage | λ̂ |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r in doc["recovery"]:
            def f(k, r=r):
                return "–" if r.get(k) is None else f"{r[k]:.3f}"

            model = r.get("model", "nearest")
            if model == "auto":
                model = f"auto ({r.get('observation')})"
            lines.append(f"| {r['noise_m']:g} | {r['location']} | {r['seed']} | {r['duration_s']:g} | {model} | "
                         f"{r['n_identifiable']} | {f('spearman')} | {f('rmse')} | {f('coverage90')} | "
                         f"{r['lambda_hat']:.1f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="part", required=True)
    p = sub.add_parser("realism")
    p.add_argument("--duration", type=float, default=7200.0)
    p.add_argument("--locations", default=",".join(loc for _, loc in LOCATIONS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--right-of-way", action="store_true", help="RightOfWayConfig(enabled=True)")
    p = sub.add_parser("timing")
    p.add_argument("--duration", type=float, default=600.0)
    p.add_argument("--seed", type=int, default=0)
    p = sub.add_parser("irl")
    p.add_argument("--duration", type=float, default=600.0)
    p.add_argument("--seed", type=int, default=21)
    p.add_argument("--locations", default="heckstrasse")
    p = sub.add_parser("recovery")
    p.add_argument("--duration", type=float, default=1800.0)
    p.add_argument("--recordings", type=int, default=1)
    p.add_argument("--noise", default="0.05")
    p.add_argument("--seeds", default="0,1")
    p.add_argument("--sites", default="heckstrasse,neuweiler")
    p.add_argument("--append", action="store_true", help="add the rows to the saved ones instead of replacing them")
    a = ap.parse_args()
    if a.part == "realism":
        key = "realism_right_of_way" if a.right_of_way else "realism"
        _save(key, realism(a.duration, a.locations.split(","), a.seed, a.right_of_way,
                           on_row=lambda rows: _save(key, rows)))
    elif a.part == "irl":
        _save("irl", irl_before_after(a.duration, a.seed, a.locations.split(",")))
    elif a.part == "timing":
        _save("timing", timing(a.duration, a.seed))
    else:
        kept = json.loads(_path("recovery").read_text()) if a.append and _path("recovery").is_file() else []
        _save("recovery", kept + recovery(a.duration, [float(x) for x in a.noise.split(",")],
                                          [int(x) for x in a.seeds.split(",")], a.recordings,
                                          on_row=lambda rows: _save("recovery", kept + rows),
                                          sites=tuple(a.sites.split(","))))


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
