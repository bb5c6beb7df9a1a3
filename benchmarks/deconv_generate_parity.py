"""The compiled partner reaction leaves the synthetic sample unchanged: bytes and time (issue 13).

``python benchmarks/deconv_generate_parity.py OUT_DIR`` generates one 300 s Heckstraße
recording (seed 3) with whatever ``isgmt_data`` is first on ``PYTHONPATH`` and prints one
JSON line: wall and CPU seconds, the load, and a sha256 prefix of every file written. Run
once with the tree of the commit before the kernel (``git archive 989ec86 isgmt_data``)
and once with this one; ``deconv_generate_parity.json`` holds both lines.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import time
from pathlib import Path

import isgmt_data
from isgmt_data.synth import generate_dataset

root = Path(sys.argv[1])
shutil.rmtree(root, ignore_errors=True)
t = time.perf_counter()
c = time.process_time()
generate_dataset(root / "inD-dataset-v1.1", dataset="inD", location="heckstrasse", n_recordings=1, duration_s=300.0, seed=3)
h = {p.name: hashlib.sha256(p.read_bytes()).hexdigest()[:16] for p in sorted((root / "inD-dataset-v1.1").rglob("*")) if p.is_file()}
print(json.dumps({"package": isgmt_data.__file__, "wall_s": round(time.perf_counter() - t, 1), "cpu_s": round(time.process_time() - c, 1), "load": os.getloadavg()[0], "sha": h}))
