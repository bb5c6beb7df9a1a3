"""Generate the synthetic datasets of the issue-13 tables, one at a time, timing each.

``python benchmarks/deconv_generate.py [NAME ...]`` writes ``/tmp/deconv-data/NAME/<dataset>-dataset-v1.1``
(outside the repository) for the jobs below (all, or the named ones), skipping those that
exist, and prints one JSON line per dataset: simulated seconds, wall and CPU seconds of
``generate_dataset``, the load. ``deconv_generate.jsonl`` holds the lines of the runs in
docs/density.md (``aseag-s0`` with the array partner reaction, the others with the
compiled one). Then ``deconv_density.py --cache /tmp/deconv-data --generate SPEC --parts
chain --only NAME`` extracts and fits each.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from pathlib import Path

from isgmt_data.synth import generate_dataset

OUT = Path("/tmp/deconv-data")
#: name, dataset, location, recordings, seconds each, seed, density
JOBS = [
    ("aseag-s0", "inD", "aseag", 3, 1800.0, 0, "standin"),
    ("bimodal-s0", "inD", "heckstrasse", 3, 600.0, 0, "bimodal"),
    ("skewed-s0", "inD", "heckstrasse", 3, 600.0, 0, "skewed"),
    ("neuweiler-600-s0", "rounD", "neuweiler", 3, 600.0, 0, "standin"),
    ("thiergarten-1800-s0", "rounD", "thiergarten", 1, 1800.0, 0, "standin"),  # one recording id
    ("heckstrasse-600-s1", "inD", "heckstrasse", 3, 600.0, 1, "standin"),
    ("neuweiler-s0", "rounD", "neuweiler", 3, 1800.0, 0, "standin"),
    ("heckstrasse-s0", "inD", "heckstrasse", 3, 1800.0, 0, "standin"),
]


def main() -> None:
    only = sys.argv[1:]
    for name, ds, loc, nrec, dur, seed, dens in JOBS:
        if only and name not in only:
            continue
        if (OUT / name / f"{ds}-dataset-v1.1" / "groundtruth" / "density.json").is_file():
            continue
        tmp = OUT / f"{name}.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        t, c = time.time(), time.process_time()
        generate_dataset(tmp / f"{ds}-dataset-v1.1", dataset=ds, location=loc, n_recordings=nrec,
                         duration_s=dur, seed=seed, density=dens)
        tmp.rename(OUT / name)
        print(json.dumps({"name": name, "simulated_s": nrec * dur, "generate_wall_s": round(time.time() - t, 1),
                          "generate_cpu_s": round(time.process_time() - c, 1), "load": os.getloadavg()}), flush=True)


if __name__ == "__main__":
    main()
