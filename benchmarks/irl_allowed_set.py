"""Where β's information goes when the synthetic drivers obey right of way (issue 14).

With the right-of-way rules on (``RightOfWayConfig(enabled=True)``) the generator's
drivers choose by the behaviour model's softmax over λ(R1 + β·R2) *within an allowed
set*: the candidates that stop before a zone they must yield at (a gap-acceptance rule
whose accepted gap grows with β), minus those whose box would meet another road user's
plan. The IRL's choice model knows only the distinct candidates (``valid``). This script
fits the IRL on the generator's own decisions (exact R1, R2 and choice: no tracks, no
measurement, no candidate matching) with three choice sets:

``valid``      the IRL's set (what ``extract`` sees);
``allowed``    the set the driver actually chose from;
``unforced``   the allowed set, without the decisions the deadlock breaker forced.

and, as references, the same location with the rules off at their own arrival rate and at
the rules' (lower) one, which separates "less traffic" from "the rules". Per case: λ̂ (true 100),
identifiable vehicles, Spearman and RMSE of β̂ against the true β of those.

Usage::

    python benchmarks/irl_allowed_set.py [--sites heckstrasse,neuweiler] [--duration 600] [--seeds 0,1]

Writes ``benchmarks/irl_allowed_set.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd
from irl_recovery import recovery_metrics  # a sibling script: benchmarks/ is on sys.path when run

from isgmt_data.irl.estimator import MaxEntBetaEstimator
from isgmt_data.irl.types import DecisionFeatures, chosen_first
from isgmt_data.scenes import get_scene
from isgmt_data.synth.right_of_way import RightOfWayConfig
from isgmt_data.synth.traffic import (
    DEFAULT_ARRIVAL_RATE,
    FREE_ARRIVAL_RATE,
    TrafficConfig,
    simulate_traffic,
)

HERE = Path(__file__).resolve().parent
ROUND_SITES = {"neuweiler", "thiergarten", "kackertstrasse"}


def features(res, valid: np.ndarray, keep: np.ndarray) -> DecisionFeatures:
    """The generator's decisions ``keep`` as IRL features, the chosen candidate first."""
    d = res.decisions
    r1, r2, ok = chosen_first(d["choice"][keep], d["r1"][keep], d["r2"][keep], valid[keep])
    n_veh = len(res.beta)
    return DecisionFeatures(r1=r1, r2=r2, valid=ok, vehicle=d["vehicle"][keep],
                            recording_id=np.zeros(n_veh, np.int64), track_id=np.arange(n_veh),
                            vehicle_class=res.vehicle_class)


def r2_range(r2: np.ndarray, mask: np.ndarray) -> float:
    """Mean over decisions of max − min R2 over the candidates in ``mask``."""
    hi = np.where(mask, r2, -np.inf).max(axis=1)
    lo = np.where(mask, r2, np.inf).min(axis=1)
    return float(np.mean(hi - lo))


def fit_row(res, f: DecisionFeatures) -> dict:
    """λ̂ and the recovery of β̂ on the identifiable vehicles (:func:`irl_recovery.recovery_metrics`)."""
    est = MaxEntBetaEstimator().fit(f)
    m = est.identifiable_
    joined = pd.DataFrame({"beta": est.beta_[m], "beta_true": res.beta[m], "beta_se": est.beta_se_[m]})
    return {"lambda_hat": float(est.lambda_), "n_identifiable": int(m.sum()), **recovery_metrics(joined)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sites", default="heckstrasse,neuweiler")
    ap.add_argument("--duration", type=float, default=600.0, help="simulated time per run [s]")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--json", type=Path, default=HERE / "irl_allowed_set.json")
    args = ap.parse_args()
    rows = []
    for site in args.sites.split(","):
        scene = get_scene(site, "rounD" if site in ROUND_SITES else "inD")
        for seed in (int(s) for s in args.seeds.split(",")):
            for enabled, rate in ((False, None), (False, DEFAULT_ARRIVAL_RATE[scene.kind]), (True, None)):
                t0 = time.process_time()
                res = simulate_traffic(scene, duration_s=args.duration, seed=seed, config=TrafficConfig(
                    arrival_rate=rate, right_of_way=RightOfWayConfig(enabled=enabled)))
                d = res.decisions
                every = np.ones(len(d["vehicle"]), bool)
                cases = {"valid": features(res, d["valid"], every)}
                if enabled:
                    cases["allowed"] = features(res, d["allowed"], every)
                    cases["unforced"] = features(res, d["allowed"], ~d["forced"])
                row = {"site": site, "seed": seed, "right_of_way": enabled,
                       "arrival_rate": rate or (DEFAULT_ARRIVAL_RATE if enabled else FREE_ARRIVAL_RATE)[scene.kind],
                       "vehicles": len(res.beta),
                       "decisions": len(d["vehicle"]), "forced_share": float(d["forced"].mean()),
                       "sim_cpu_s": round(time.process_time() - t0, 1),
                       # how many decisions leave the driver more than one candidate to choose from
                       "share_with_choice": float(((d["allowed"] if enabled else d["valid"]).sum(1) > 1).mean()),
                       # β's lever at a decision: how far R2 spreads over the set chosen from
                       "mean_r2_range_valid": r2_range(d["r2"], d["valid"]),
                       "mean_r2_range_allowed": r2_range(d["r2"], d["allowed"]) if enabled else None,
                       "fits": {name: fit_row(res, f) for name, f in cases.items()}}
                rows.append(row)
                print(json.dumps(row), flush=True)
    args.json.write_text(json.dumps({"duration_s": args.duration, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
