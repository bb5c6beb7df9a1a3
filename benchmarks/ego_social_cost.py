"""What the learned default social traffic costs ego training and evaluation (issue 11 → 15).

Trains the same GEP ego (T-intersection and roundabout, the paper's PPO settings, a short
budget) once against the scripted model and once against the shipped meta-policy
(``--social default``), in one process, and evaluates the scripted-careful reference ego
with CE-IS under p_nat = N(1.5, 0.5²) against both. Prints and writes the env steps/s of
training, the episodes/s of the evaluation and the ratios. Usage::

    python benchmarks/ego_social_cost.py [--timesteps 524288] [--json benchmarks/ego_social_cost.json]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--timesteps", type=int, default=524_288)
    p.add_argument("--episodes", type=int, default=2000, help="final episodes of the CE-IS evaluation")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    import torch

    from isgmt_train.ego.config import EgoTrainConfig
    from isgmt_train.ego.train import train_ego
    from isgmt_train.evaluation.evaluate import evaluate_policy

    torch.set_num_threads(1)
    out = {"timesteps": args.timesteps, "load_average_before": list(os.getloadavg()), "rows": []}
    for scenario in ("t-intersection", "roundabout"):  # warm-up: numba compilation, torch, imports
        for social in ("scripted", "default"):
            with tempfile.TemporaryDirectory() as d:
                train_ego(EgoTrainConfig(scheme="gep", scenario=scenario, natural="normal:1.5,0.5", social=social,
                                         timesteps=32_768, seed=0, out_dir=d))
    for scenario in ("t-intersection", "roundabout"):
        for social in ("scripted", "default"):
            with tempfile.TemporaryDirectory() as d:
                cfg = EgoTrainConfig(scheme="gep", scenario=scenario, natural="normal:1.5,0.5", social=social,
                                     timesteps=args.timesteps, seed=0, out_dir=d)
                t0 = time.perf_counter()
                path = train_ego(cfg)
                train_s = time.perf_counter() - t0
                side = json.loads(path.with_suffix(".json").read_text(encoding="utf-8"))
            t0 = time.perf_counter()
            report, _ = evaluate_policy("scripted-careful", "normal:1.5,0.5", args.episodes, 1000, 0,
                                        scenario=scenario, social=social)
            eval_s = time.perf_counter() - t0
            est = report["estimate"]
            row = {"scenario": scenario, "social": social, "train_wall_s": round(train_s, 1),
                   "train_env_steps_per_s": round(args.timesteps / train_s),
                   "train_outcomes": side["train_outcomes"], "sim_options": side["sim_options"],
                   "careful_ego_eval_wall_s": round(eval_s, 1),
                   "careful_ego_episodes": est["n_episodes_total"],
                   "careful_ego_SR": round(est["success_complement"]["p"], 4),
                   "careful_ego_CR": round(est["collision"]["p"], 4), "careful_ego_TR": round(est["timeout"]["p"], 4)}
            out["rows"].append(row)
            print(json.dumps(row), flush=True)
    by = {(r["scenario"], r["social"]): r for r in out["rows"]}
    out["ratios_default_vs_scripted"] = {
        s: {"train": round(by[(s, "default")]["train_env_steps_per_s"] / by[(s, "scripted")]["train_env_steps_per_s"], 3),
            "eval": round(by[(s, "scripted")]["careful_ego_eval_wall_s"] / by[(s, "default")]["careful_ego_eval_wall_s"], 3)}
        for s in ("t-intersection", "roundabout")}
    out["load_average_after"] = list(os.getloadavg())
    print(json.dumps(out["ratios_default_vs_scripted"]))
    if args.json:
        from isgmt_data._atomic import write_text_atomic

        write_text_atomic(args.json, json.dumps(out, indent=2) + "\n")
    return out


if __name__ == "__main__":
    main()
