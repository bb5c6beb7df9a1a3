"""Benchmark of the levelX reader on a generated recording of about 1 M rows.

Run as ``python benchmarks/bench_ingest.py [--tracks 400] [--frames 2500] [--repeats 5]``.
In one run it writes a recording with the isgmt writer into a temporary folder, then
measures, each in a fresh forked process (so one method's memory does not count for the
next):

(a) the official importer's way, operation for operation (``drone-dataset-tools``
    ``read_from_csv``): pandas ``read_csv``, ``groupby`` trackId, each group through
    ``to_dict(orient="list")`` back to numpy arrays, centre and rotated box corners;
    (a2) a lighter pandas variant (group views, no list round trip), for reference,
(b) raw ``pyarrow.csv.read_csv`` of the three files (the ceiling: no validation),
(c) isgmt cold: ``read_recording(cache=False)`` (parse + full validation + offsets),
(d) isgmt warm: ``read_recording()`` from the Parquet cache.

Times are medians over interleaved rounds (a, b, c, d, a, b, …; a fresh process per
read). Peak memory is given two ways: the rise of the peak resident set size (Linux
``VmHWM``, reset through ``/proc/self/clear_refs``) over the resident size before the
read, which counts Arrow, numpy and pandas memory alike but also allocator slack; and
the peak of pyarrow's memory pool (``max_memory``), which counts Arrow buffers only. The parsed table size is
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


def _rotated_corners(x, y, length, width, heading_rad):
    """Corners (n, 4, 2) [m] of boxes centred at (x, y): the official importer's bbox."""
    import numpy as np

    c, s = np.cos(heading_rad), np.sin(heading_rad)
    hl, hw = length / 2, width / 2
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float)  # (±l, ±w) signs
    dx = local[None, :, 0] * (hl * c)[:, None] - local[None, :, 1] * (hw * s)[:, None]
    dy = local[None, :, 0] * (hl * s)[:, None] + local[None, :, 1] * (hw * c)[:, None]
    return np.stack([x[:, None] + dx, y[:, None] + dy], axis=-1)


def method_a(data_dir: Path, rid: int):
    """The official importer (drone-dataset-tools ``read_from_csv``), operation for operation.

    pandas ``read_csv``; ``groupby(["trackId"], sort=True)``; each group converted with
    ``to_dict(orient="list")`` and every column back to a numpy array; ``center`` stacked
    and, for objects with a size, the rotated bounding-box corners; tracksMeta as a sorted
    list of record dicts, recordingMeta as one dict.
    """
    import numpy as np
    import pandas as pd

    rec_meta = pd.read_csv(data_dir / f"{rid:02d}_recordingMeta.csv").to_dict(orient="records")[0]
    meta = sorted(
        pd.read_csv(data_dir / f"{rid:02d}_tracksMeta.csv").to_dict(orient="records"),
        key=lambda entry: entry["trackId"],
    )
    out = []
    for _, rows in pd.read_csv(data_dir / f"{rid:02d}_tracks.csv").groupby(["trackId"], sort=True):
        track = rows.to_dict(orient="list")
        for key, value in track.items():
            track[key] = value[0] if key in ("trackId", "recordingId") else np.array(value)
        track["center"] = np.stack([track["xCenter"], track["yCenter"]], axis=-1)
        if np.count_nonzero(track["length"]) and np.count_nonzero(track["width"]):
            track["bbox"] = _rotated_corners(
                track["xCenter"], track["yCenter"], track["length"], track["width"],
                np.deg2rad(track["heading"]),
            )
        else:
            track["bbox"] = None
        out.append(track)
    return out, meta, rec_meta


def method_a_lite(data_dir: Path, rid: int):
    """A lighter pandas variant (no list round trip): groupby, one dict of array views per track."""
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


METHODS = {"a": method_a, "a2": method_a_lite, "b": method_b, "c": method_c, "d": method_d}
LABELS = {
    "a": "official importer (pandas, to_dict)",
    "a2": "pandas groupby, array views (lite)",
    "b": "raw pyarrow.csv (ceiling)",
    "c": "isgmt cold (CSV, validated)",
    "d": "isgmt warm (Parquet cache)",
}


def _child(key: str, data_dir: str, rid: int, q) -> None:
    fn = METHODS[key]
    import pyarrow as pa

    pool = pa.default_memory_pool()
    pool.release_unused()
    arrow0 = pa.total_allocated_bytes()
    can_reset = _reset_peak()
    base = _status_kb("VmRSS")
    c0, t0 = time.process_time(), time.perf_counter()
    result = fn(Path(data_dir), rid)
    elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
    peak_kb = _status_kb("VmHWM") - base if can_reset else -1
    # The pool's peak is process-wide; the parent allocated no Arrow data before forking.
    arrow_peak = pool.max_memory() - arrow0
    del result
    q.put((elapsed, cpu, peak_kb * 1024, arrow_peak))


def run_once(key: str, data_dir: Path, rid: int) -> tuple[float, float, int, int]:
    """One read in a fresh forked process: wall [s], CPU [s], peak RSS rise [B], Arrow
    memory pool peak [B]."""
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

    # Import everything the readers use before forking, so neither import time nor the
    # modules' memory count for any method; the parent holds no table data.
    import pandas  # noqa: F401
    import pyarrow.csv  # noqa: F401
    import pyarrow.parquet  # noqa: F401

    import isgmt_data.ingest  # noqa: F401
    import isgmt_data.ingest.cache  # noqa: F401

    load0 = os.getloadavg()[0]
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

        # Fill the cache once (not timed) and learn the parsed size, in a child: memory
        # the parent's allocator kept would be reused by the readers and hide their peaks.
        q = ctx.Queue()
        p = ctx.Process(target=_fill_cache, args=(data_dir, rid, q))
        p.start()
        n_rows, parsed = q.get()
        p.join()

        # Rounds interleave the methods, so load from other processes on the machine
        # affects all of them alike; medians over the rounds.
        runs: dict[str, list[tuple[float, float, int, int]]] = {k: [] for k in METHODS}
        for _ in range(args.repeats):
            for k in METHODS:
                runs[k].append(run_once(k, data_dir, rid))
        res = {
            k: tuple(statistics.median(r[i] for r in v) for i in range(4)) for k, v in runs.items()
        }

    t = {k: v[0] for k, v in res.items()}
    cpu = {k: v[1] for k, v in res.items()}
    print(
        f"recording: {n_rows:,} rows, {args.tracks} tracks, tracks CSV {size_mb:.1f} MB, "
        f"parsed tables {parsed / 1e6:.1f} MB; cores: {os.cpu_count()}; median of "
        f"{args.repeats} interleaved rounds, a fresh process per read; load average before "
        f"{load0:.1f}, after {os.getloadavg()[0]:.1f}"
    )
    print(
        f"{'method':<36} {'wall [s]':>9} {'CPU [s]':>8} {'rows/s':>12} "
        f"{'RSS peak+ [MB]':>15} {'/parsed':>8} {'Arrow peak [MB]':>16} {'/parsed':>8}"
    )
    for k in METHODS:
        tm, c, peak, apeak = res[k]
        mem = f"{peak / 1e6:15.1f} {peak / parsed:8.2f}" if peak >= 0 else f"{'n/a':>24}"
        print(
            f"({k}) {LABELS[k]:<32} {tm:9.3f} {c:8.3f} {n_rows / tm:12,.0f} {mem} "
            f"{apeak / 1e6:16.1f} {apeak / parsed:8.2f}"
        )
    print()
    print("ratio                          wall     CPU   target")
    print(f"a/c  official / isgmt cold  {t['a'] / t['c']:7.2f}x {cpu['a'] / cpu['c']:6.2f}x   >= 5")
    print(f"a2/c pandas lite / cold     {t['a2'] / t['c']:7.2f}x {cpu['a2'] / cpu['c']:6.2f}x   (for reference)")
    print(
        f"c/b  isgmt cold / raw arrow {t['c'] / t['b']:7.2f}x {cpu['c'] / cpu['b']:6.2f}x   <= 1.5"
    )
    print(
        f"c/d  cold / warm cache      {t['c'] / t['d']:7.2f}x {cpu['c'] / cpu['d']:6.2f}x   >= 10"
    )
    peak_c, arrow_c = res["c"][2], res["c"][3]
    print(
        f"peak memory of (c) / parsed table: RSS rise {peak_c / parsed:.2f}, Arrow pool "
        f"{arrow_c / parsed:.2f}  (target <= 3; pandas/numpy memory shows in RSS only)"
    )
    return 0


def _fill_cache(data_dir: Path, rid: int, q) -> None:
    from isgmt_data.ingest import read_recording

    rec = read_recording(data_dir, rid, background=False)
    q.put((rec.n_rows, rec.tracks.nbytes + rec.tracks_meta.nbytes))


def _generate(data_dir: Path, rid: int, n_tracks: int, frames: int) -> None:
    from isgmt_data.ingest import write_recording
    from isgmt_data.synth.random_tracks import random_recording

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
