"""The compiled projection, candidate profiles and twin check against the array versions (issue 13).

One process, CPU time (``time.process_time``), old and new alternating ``--repeats`` times
on inputs of extract's sizes: a chunk of 2,048 projections onto resampled tracks of up to
250 points (``PathTable.project``'s batch), and 8,192 decisions × 17 candidates × 21 steps
with leaders on 60 % of them. The array versions are those of commit e6efb14
(``project_to_polylines`` read from git; ``candidate_profiles`` / ``distinct_prefixes`` the
verbatim references of ``tests/irl/test_candidate_kernel.py``). Results must be identical.

Usage: ``python benchmarks/deconv_kernels_speed.py [--repeats 5] [--json benchmarks/deconv_kernels_speed.json]``
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "irl"))
from test_candidate_kernel import _reference_distinct, _reference_profiles, _state  # noqa: E402

from isgmt_data.irl.candidates import candidate_profiles, distinct_prefixes  # noqa: E402
from isgmt_data.scenes.geometry import project_to_polylines  # noqa: E402


def _old_projection(commit: str):
    src = subprocess.run(["git", "-C", str(REPO), "show", f"{commit}:isgmt_data/scenes/geometry.py"],
                         capture_output=True, text=True, check=True).stdout
    path = Path(tempfile.mkdtemp()) / "geometry_old.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("geometry_old", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["geometry_old"] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod.project_to_polylines


def _cpu(f, *a, **k):
    c = time.process_time()
    out = f(*a, **k)
    return time.process_time() - c, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline", default="e6efb14")
    ap.add_argument("--json", type=Path, default=Path(__file__).with_name("deconv_kernels_speed.json"))
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    b, m = 2048, 250
    ang = np.linspace(0, 1, m)[None, :] * rng.uniform(0.5, 3, (b, 1))
    v = np.stack([60 * np.cos(ang), 60 * np.sin(ang)], axis=-1) + rng.normal(0, 10, (b, 1, 2))
    arcs = np.concatenate([np.zeros((b, 1)), np.cumsum(np.linalg.norm(np.diff(v, axis=1), axis=2), axis=1)], axis=1)
    pts = v[:, rng.integers(0, m, 1)] + rng.normal(0, 2, (b, 1, 2))
    n_v = rng.integers(50, m + 1, b)
    old_proj = _old_projection(args.baseline)
    v0, v_max, gap, u_lead = _state(rng, 8192)
    # warm up (numba compiles or loads its cache once per process)
    project_to_polylines(pts[:2], v[:2], arcs[:2], n_v[:2])
    distinct_prefixes(candidate_profiles(v0[:2], v_max[:2], gap[:2], u_lead[:2]), 2, 0.01)
    cases = {
        "project_to_polylines": (lambda: old_proj(pts, v, arcs, n_v), lambda: project_to_polylines(pts, v, arcs, n_v)),
        "candidate_profiles": (lambda: _reference_profiles(v0, v_max, gap, u_lead),
                               lambda: candidate_profiles(v0, v_max, gap, u_lead)),
    }
    prof = candidate_profiles(v0, v_max, gap, u_lead)
    cases["distinct_prefixes"] = (lambda: _reference_distinct(prof, 2, 0.01), lambda: distinct_prefixes(prof, 2, 0.01))
    out = {"baseline": args.baseline, "repeats": args.repeats, "load": os.getloadavg()[0], "cases": {}}
    for name, (old, new) in cases.items():
        t_old, t_new = [], []
        for _ in range(args.repeats):
            dt, r_old = _cpu(old)
            t_old.append(dt)
            dt, r_new = _cpu(new)
            t_new.append(dt)
        if isinstance(r_old, tuple):
            same = all(np.array_equal(x, y) for x, y in zip(r_old, r_new, strict=True))
        elif hasattr(r_old, "v"):
            same = np.array_equal(r_old.v, r_new.v) and np.array_equal(r_old.ds, r_new.ds)
        else:
            same = bool(np.array_equal(r_old, r_new))
        out["cases"][name] = {"cpu_s_old_median": float(np.median(t_old)), "cpu_s_new_median": float(np.median(t_new)),
                              "ratio_new_over_old": float(np.median(t_new) / np.median(t_old)), "identical": bool(same),
                              "cpu_s_old": t_old, "cpu_s_new": t_new}
        print(name, json.dumps({k: v for k, v in out["cases"][name].items() if "median" in k or k in ("ratio_new_over_old", "identical")}), flush=True)
    out["load_after"] = os.getloadavg()[0]
    args.json.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
