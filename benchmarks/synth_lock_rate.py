"""How often the synthetic traffic locks: longest standing time per run, by site and arrival rate.

Runs :func:`isgmt_data.synth.traffic.simulate_traffic` alone (no recording, no IRL) at
each (location, arrival rate, seed) and prints one JSON line per run: vehicles generated,
the longest time any vehicle stood (speed < 0.1 m/s) [s], and how many stood > 60 s.
A locked ring shows as a standing time of the order of the run's length and few vehicles.

    python benchmarks/synth_lock_rate.py --locations thiergarten,neuweiler \\
        --rates 0.1,0.08,0.06 --seeds 0-7 --duration 1800 --out benchmarks/synth_lock_rate.jsonl
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from isgmt_data.behaviour import DT
from isgmt_data.scenes.locations import get_scene
from isgmt_data.synth.traffic import TrafficConfig, simulate_traffic


def standing_runs(v: np.ndarray, offsets: np.ndarray, stand_speed: float = 0.1) -> np.ndarray:
    """Longest uninterrupted standing time of each vehicle [s] (samples every ``DT``)."""
    veh = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    stand = v < stand_speed
    # a new run starts where standing starts, stops, or the vehicle changes
    start = np.r_[True, (~stand[1:] | ~stand[:-1]) | (veh[1:] != veh[:-1])]
    run_id = np.cumsum(start)
    run_len = np.bincount(run_id, weights=stand.astype(float))
    longest = np.zeros(len(offsets) - 1)
    np.maximum.at(longest, veh, run_len[run_id])
    return longest * DT


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--locations", default="thiergarten")
    ap.add_argument("--rates", default="0.1", help="arrivals per second per entry, comma list")
    ap.add_argument("--seeds", default="0-7", help="'0-7' or '0,3,5'")
    ap.add_argument("--duration", type=float, default=1800.0, help="[s]")
    ap.add_argument("--out", type=Path, default=None, help="append the JSON lines here too")
    args = ap.parse_args()
    for loc in args.locations.split(","):
        scene = get_scene(loc)
        for rate in (float(r) for r in args.rates.split(",")):
            for seed in _seeds(args.seeds):
                t0 = time.perf_counter()
                res = simulate_traffic(scene, duration_s=args.duration, seed=seed,
                                       config=TrafficConfig(arrival_rate=rate))
                longest = standing_runs(res.v, res.offsets)
                row = {"location": loc, "arrival_rate": rate, "seed": seed, "duration_s": args.duration,
                       "vehicles": int(len(res.offsets) - 1), "longest_standing_s": round(float(longest.max()), 1),
                       "standing_over_60s": int((longest > 60).sum()),
                       "wall_s": round(time.perf_counter() - t0, 1)}
                line = json.dumps(row)
                print(line, flush=True)
                if args.out is not None:
                    with args.out.open("a") as f:
                        f.write(line + "\n")


if __name__ == "__main__":
    main()
