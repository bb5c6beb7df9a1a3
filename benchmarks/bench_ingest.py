"""Benchmark of the levelX reader on a generated recording of about 1 M rows.

Run as ``python benchmarks/bench_ingest.py [--tracks 400] [--frames 2500] [--repeats 5]``.
In one run it writes a recording with the isgmt writer into a temporary folder, then
measures, each in a fresh forked process (so one method's memory does not count for the
next):

(a) the official importer's way: pandas ``read_csv`` of the three files, then ``groupby``
    trackId into per-track dicts of numpy arrays (``drone-dataset-tools``),
(b) raw ``pyarrow.csv.read_csv`` of the three files (the ceiling: no validation),
(c) isgmt cold: ``read_recording(cache=False)`` (parse + full validation + offsets),
(d) isgmt warm: ``read_recording()`` from the Parquet cache.

Times are medians over interleaved rounds (a, b, c, d, a, b, …; a fresh process per
read). Peak memory is the peak resident set size (Linux
``VmHWM``, reset through ``/proc/self/clear_refs``) above the process's resident size
before the read: it counts Arrow, numpy and pandas memory alike. The parsed table size is
``Recording.tracks.nbytes + tracks_meta.nbytes``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

TARGETS = {"a/c": 5.0, "b/c": 1 / 1.5, "d/c": 10.0}


def _status_kb(field: str) -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return -1


def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def method_a(data_dir: Path, rid: int):
    """The official importer: pandas, then one dict of arrays per track."""
    import numpy as np
    import pandas as pd

    tracks = pd.read_csv(data_dir / f"{rid:02d}_tracks.csv")
    meta = pd.read_csv(data_dir / f"{rid:02d}_tracksMeta.csv")
    rec_meta = pd.read_csv(data_dir / f"{rid:02d}_recordingMeta.csv").to_dict(orient="records")[0]
    out = []
    for track_id, rows in tracks.groupby("trackId", sort=False):
        t = {"trackId": np.int64(track_id)}
        for col in tracks.columns:
            if col not in ("trackId", "recordingId"):
                t[col] = rows[col].values
        t["bbox"] = np.transpose(
            np.array(
                [
                    rows["xCenter"].values,
                    rows["yCenter"].values,
                    rows["length"].values,
                    rows["width"].values,
                ]
            )
        )
        out.append(t)
    return out, meta.to_dict(orient="records"), rec_meta


def method_b(data_dir: Path, rid: int):
    """Raw pyarrow parse of the three files, with type inference, nothing else."""
    import pyarrow.csv as pacsv

    return tuple(
        pacsv.read_csv(data_dir / f"{rid:02d}_{name}.csv")
        for name in ("tracks", "tracksMeta", "recordingMeta")
    )


def method_c(data_dir: Path, rid: int):
    from isgmt_data.ingest import read_recording

    return read_recording(data_dir, rid, cache=False, background=False)


def method_d(data_dir: Path, rid: int):
    from isgmt_data.ingest import read_recording

    return read_recording(data_dir, rid, background=False)


METHODS = {"a": method_a, "b": method_b, "c": method_c, "d": method_d}
LABELS = {
    "a": "pandas + groupby dicts (official)",
    "b": "raw pyarrow.csv (ceiling)",
    "c": "isgmt cold (CSV, validated)",
    "d": "isgmt warm (Parquet cache)",
}


def _child(key: str, data_dir: str, rid: int, q) -> None:
    fn = METHODS[key]
    can_reset = _reset_peak()
    base = _status_kb("VmRSS")
    t0 = time.perf_counter()
    result = fn(Path(data_dir), rid)
    elapsed = time.perf_counter() - t0
    peak_kb = _status_kb("VmHWM") - base if can_reset else -1
    del result
    q.put((elapsed, peak_kb * 1024))


def run_once(key: str, data_dir: Path, rid: int) -> tuple[float, int]:
    """One timed read in a fresh forked process: (seconds, peak RSS increase in bytes)."""
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_child, args=(key, str(data_dir), rid, q))
    p.start()
    out = q.get()
    p.join()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracks", type=int, default=400, help="number of tracks")
    ap.add_argument("--frames", type=int, default=2500, help="mean frames per track")
    ap.add_argument("--repeats", type=int, default=5, help="rounds over all methods (median)")
    args = ap.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="isgmt-bench-") as tmp:
        tmp = Path(tmp)
        os.environ["ISGMT_CACHE_DIR"] = str(tmp / "cache")
        data_dir, rid = tmp / "data", 7
        # Generate and write in a child so the parent stays small for the forked readers.
        ctx = mp.get_context("fork")
        p = ctx.Process(target=_generate, args=(data_dir, rid, args.tracks, args.frames))
        p.start()
        p.join()
        if p.exitcode != 0:
            print("generation failed", file=sys.stderr)
            return 1
        size_mb = (data_dir / f"{rid:02d}_tracks.csv").stat().st_size / 1e6

        # Fill the cache once (not timed), then learn the parsed size.
        from isgmt_data.ingest import read_recording

        rec = read_recording(data_dir, rid, background=False)
        n_rows, parsed = rec.n_rows, rec.tracks.nbytes + rec.tracks_meta.nbytes
        del rec

        # Rounds interleave the methods, so load from other processes on the machine
        # affects all of them alike; medians over the rounds.
        runs: dict[str, list[tuple[float, int]]] = {k: [] for k in METHODS}
        for _ in range(args.repeats):
            for k in METHODS:
                runs[k].append(run_once(k, data_dir, rid))
        res = {
            k: (statistics.median(t for t, _ in v), int(statistics.median(m for _, m in v)))
            for k, v in runs.items()
        }

    t = {k: v[0] for k, v in res.items()}
    print(
        f"recording: {n_rows:,} rows, {args.tracks} tracks, tracks CSV {size_mb:.1f} MB, "
        f"parsed tables {parsed / 1e6:.1f} MB; cores: {os.cpu_count()}; "
        f"median of {args.repeats} interleaved rounds, a fresh process per read; "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    print(
        f"{'method':<36} {'time [s]':>9} {'rows/s':>12} {'peak RSS +[MB]':>15} {'peak/parsed':>12}"
    )
    for k in METHODS:
        tm, peak = res[k]
        mem = f"{peak / 1e6:15.1f}" if peak >= 0 else f"{'n/a':>15}"
        ratio = f"{peak / parsed:12.2f}" if peak >= 0 else f"{'n/a':>12}"
        print(f"({k}) {LABELS[k]:<32} {tm:9.3f} {n_rows / tm:12,.0f} {mem} {ratio}")
    ratios = {"a/c": t["a"] / t["c"], "b/c": t["b"] / t["c"], "d/c": t["c"] / t["d"]}
    print()
    print(f"a/c  official / isgmt cold  = {ratios['a/c']:6.2f}x  (target >= 5)")
    print(f"c/b  isgmt cold / raw arrow = {t['c'] / t['b']:6.2f}x  (target <= 1.5)")
    print(f"c/d  cold / warm cache      = {ratios['d/c']:6.2f}x  (target >= 10)")
    peak_c = res["c"][1]
    if peak_c >= 0:
        print(f"peak memory of (c) / parsed table = {peak_c / parsed:.2f}  (target <= 3)")
    return 0


def _generate(data_dir: Path, rid: int, n_tracks: int, frames: int) -> None:
    from isgmt_data.ingest import write_recording
    from isgmt_data.ingest.sample import random_recording

    t0 = time.perf_counter()
    rec = random_recording(n_tracks, frames, recording_id=rid, seed=0, parked_fraction=0.05)
    t1 = time.perf_counter()
    write_recording(data_dir, rec)
    t2 = time.perf_counter()
    print(
        f"generated {rec.n_rows:,} rows in {t1 - t0:.2f} s, written in {t2 - t1:.2f} s", flush=True
    )


if __name__ == "__main__":
    sys.exit(main())
