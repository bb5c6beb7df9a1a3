"""Inference cost of a wider social meta-policy (issue 11: would a 64 × 64 meta-policy keep ≥ 100k env steps/s?).

Random ego actions, T-intersection, 1024 worlds, learned social vehicles (sampled
actions) with MLPs of 32 × 32 (the shipped size), 64 × 64 and 128 × 128 hidden units,
and the scripted model; alternated three times in one process (a neighbour's burst of
load hits all alike), each row's best repeat and all repeats. Throughput does not depend
on the weights, so the wider MLPs are random. Usage::

    python benchmarks/social_width_speed.py [--json benchmarks/social_width_speed.json]
"""
from __future__ import annotations

import argparse
import json
import os

from bench_sim import bench_isgmt, random_social_mlp


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    policies = {w: random_social_mlp((w, w)) for w in (32, 64, 128)}
    rows: dict[str, list[float]] = {"scripted": [], **{f"learned {w}x{w}": [] for w in policies}}
    for _ in range(3):
        rows["scripted"].append(bench_isgmt("t-intersection", 1024, args.steps)["steps_per_s"])
        for w, pol in policies.items():
            rows[f"learned {w}x{w}"].append(bench_isgmt("t-intersection", 1024, args.steps, social=pol,
                                                        social_label=f"{w}x{w}")["steps_per_s"])
    base = max(rows["learned 32x32"])
    out = {"worlds": 1024, "scenario": "t-intersection", "load_average": list(os.getloadavg()), "rows": {}}
    for name, r in rows.items():
        out["rows"][name] = {"best_steps_per_s": max(r), "repeats": r, "vs_32x32": max(r) / base}
        print(f"{name:<18}{max(r):>12,.0f} env steps/s  {max(r) / base:5.2f}x of 32x32   repeats "
              + " ".join(f"{x:,.0f}" for x in r), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
