"""``extract`` with the recordings' features computed by 1 and by N worker processes.

Generates a synthetic inD Heckstraße dataset (``--recordings`` × ``--duration`` s) once,
then runs :func:`isgmt_data.irl.pipeline.extract_betas` alternately with ``workers=1``
and ``workers=N`` (``--repeat`` times each) in this process, checks that the tables are
identical, and prints the wall times and their ratio. Usage::

    python benchmarks/extract_workers.py --recordings 2 --duration 600 --workers 2 --json benchmarks/extract_workers.json
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path


def main() -> None:
    from isgmt_data.irl.pipeline import extract_betas
    from isgmt_data.synth import generate_dataset

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recordings", type=int, default=2)
    ap.add_argument("--duration", type=float, default=600.0, help="seconds per recording")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = generate_dataset(Path(tmp) / "inD-dataset-v1.1", dataset="inD", location="heckstrasse",
                                n_recordings=args.recordings, duration_s=args.duration, seed=0)
        times: dict[int, list[float]] = {1: [], args.workers: []}
        tables = {}
        for _ in range(args.repeat):
            for w in (1, args.workers):
                t0 = time.perf_counter()
                tables[w] = extract_betas(root, "inD", "heckstrasse", workers=w)[0]
                times[w].append(time.perf_counter() - t0)
        same = tables[1].drop(columns=[]).equals(tables[args.workers])
    best = {w: min(v) for w, v in times.items()}
    doc = {"recordings": args.recordings, "duration_s": args.duration, "workers": args.workers,
           "cores": os.cpu_count(), "load_average": os.getloadavg(), "wall_s": times,
           "ratio_best": best[1] / best[args.workers], "identical_tables": bool(same)}
    print(json.dumps(doc, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
