"""`extract` of one synthetic hour, with the likelihood curves: before and after (issue 13).

Runs :func:`isgmt_data.irl.extract_betas` on one dataset (default: one 3600 s Heckstraße
recording) alternately with a baseline commit's ``isgmt_data`` (exported with
``git archive`` into a temporary folder) and with this tree's, each run a fresh process
(so the numba kernel's load from its disk cache is counted, as a user's ``extract`` pays
it), ``--repeats`` times each. On a shared machine single timings are noisy, so the report
is the ratio of the medians of interleaved runs, with the absolute times, CPU times and
the load beside them. CPU time is the measure that survives the load: at load L on two
cores a process gets about 2/L of a core, so its wall time follows the load, not the code. It also checks that both give the same decisions and β̂.

Usage::

    python benchmarks/deconv_extract_speed.py --root /tmp/deconv-data/hour/inD-dataset-v1.1 \\
        [--baseline 989ec86] [--repeats 3] [--warmup-root SMALL_ROOT] [--json benchmarks/deconv_extract_speed.json]

The dataset is generated when missing (``generate_dataset(..., n_recordings=1,
duration_s=3600, seed=0)``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

# one run: extract, then the numbers the report needs (stdout: one JSON line)
_RUN = r"""
import json, os, sys, time
import numpy as np
t0 = time.perf_counter(); c0 = time.process_time()
from isgmt_data.irl import extract_betas
table, prov = extract_betas(sys.argv[1], sys.argv[2], sys.argv[3])
wall = time.perf_counter() - t0; cpu = time.process_time() - c0
import isgmt_data
from isgmt_data.irl.types import read_curves
np.savez(sys.argv[4], beta=table["beta"].to_numpy(float), n=table["n_decisions"].to_numpy(float),
         se=table["beta_se"].to_numpy(float), curves=read_curves(table), lam=float(prov.get("lambda") or np.nan))
print(json.dumps({"wall_s": wall, "cpu_s": cpu, "seconds": prov["seconds"],
                  "n_vehicles": prov["n_vehicles"], "n_decisions": prov["n_decisions"],
                  "curves": "loglik_curve" in table.columns, "lambda": prov.get("lambda"),
                  "package": isgmt_data.__file__, "load": os.getloadavg()[0]}))
"""


def _run(tree: Path, root: Path, dataset: str, location: str, out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    res = subprocess.run([sys.executable, "-c", _RUN, str(root), dataset, location, str(out)],
                         env=env, capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=Path("/tmp/deconv-data/hour/inD-dataset-v1.1"))
    ap.add_argument("--dataset", default="inD")
    ap.add_argument("--location", default="heckstrasse")
    ap.add_argument("--baseline", default="989ec86", help="commit before the speed-up")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--warmup-root", type=Path, default=None,
                    help="a small dataset extracted once per tree first (not timed), so that "
                    "numba's compilation is not in the timings")
    ap.add_argument("--json", type=Path, default=Path(__file__).with_name("deconv_extract_speed.json"))
    args = ap.parse_args()

    if not (args.root / "groundtruth" / "density.json").is_file():
        sys.path.insert(0, str(REPO))
        from isgmt_data.synth import generate_dataset

        t = time.perf_counter()
        generate_dataset(args.root, dataset=args.dataset, location=args.location, n_recordings=1,
                         duration_s=3600.0, seed=0)
        print(f"generated in {time.perf_counter() - t:.0f} s", flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        base.mkdir()
        archive = subprocess.run(["git", "-C", str(REPO), "archive", args.baseline, "isgmt_data"],
                                 capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(base)], input=archive, check=True)
        runs: dict[str, list[dict]] = {"baseline": [], "new": []}
        if args.warmup_root is not None:  # compile each tree's numba kernels into its cache first
            for tree in (base, REPO):
                _run(tree, args.warmup_root, args.dataset, args.location, Path(tmp) / "warmup.npz")
        for r in range(args.repeats):
            for name, tree in (("baseline", base), ("new", REPO)):
                res = _run(tree, args.root, args.dataset, args.location, Path(tmp) / f"{name}.npz")
                runs[name].append(res)
                print(name, r, json.dumps({k: res[k] for k in ("wall_s", "seconds", "load")}), flush=True)
        a, b = np.load(Path(tmp) / "baseline.npz"), np.load(Path(tmp) / "new.npz")
        same = bool(np.array_equal(a["n"], b["n"]) and np.allclose(a["beta"], b["beta"], equal_nan=True,
                                                                       rtol=0, atol=1e-9))
        identical = bool(all(np.array_equal(a[k], b[k], equal_nan=True) for k in ("n", "beta", "se", "curves", "lam")))

    def med(name: str, key: str, stage: str | None = None) -> float:
        vals = [x["seconds"][stage] if stage else x[key] for x in runs[name]]
        return float(np.median(vals))

    summary = {
        "dataset": str(args.root), "baseline": args.baseline, "repeats": args.repeats,
        "n_vehicles": runs["new"][0]["n_vehicles"], "n_decisions": runs["new"][0]["n_decisions"],
        "curves_written": runs["new"][0]["curves"], "same_decisions_and_betas": same,
        "identical_betas_se_curves_lambda": identical,
        "median_cpu_s": {k: round(med(k, "cpu_s"), 2) for k in runs},
        "ratio_cpu_new_over_baseline": round(med("new", "cpu_s") / med("baseline", "cpu_s"), 3),
        "median_wall_s": {k: round(med(k, "wall_s"), 2) for k in runs},
        "median_features_s": {k: round(med(k, "", "features"), 2) for k in runs},
        "median_estimate_s": {k: round(med(k, "", "estimate"), 2) for k in runs},
        "ratio_wall_new_over_baseline": round(med("new", "wall_s") / med("baseline", "wall_s"), 3),
        "ratio_features_new_over_baseline": round(med("new", "", "features") / med("baseline", "", "features"), 3),
        "load_range": [round(min(x["load"] for v in runs.values() for x in v), 1),
                       round(max(x["load"] for v in runs.values() for x in v), 1)],
        "runs": runs,
    }
    args.json.write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps({k: v for k, v in summary.items() if k != "runs"}, indent=1))


if __name__ == "__main__":
    main()
