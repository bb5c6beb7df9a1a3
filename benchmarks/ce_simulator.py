"""CE-IS against naive Monte Carlo on a trained ego in the simulator (issue 10's "Must show").

A NEP ego (PPO, ``isgmt_train.ego.train_ego``, T-intersection, scripted social traffic,
``p_nat = N(1.5, 0.5²)``, SPEC's synthetic case) is evaluated on the same policy, every
episode through the batched evaluation code, with the evaluation's default (sampled)
ego actions:

1. ``evaluate_policy`` with the default search (multilevel rule, single Gaussian σ = 0.5,
   α = 0.1, 1000 episodes per iteration, 5000 final);
2. the same with the paper's rule (``rule="paper", alpha=0``): the old reward-elite rule
   beside the failure-targeted one;
2b. the default search with the path-conflict criticality
   (``episode_runner(..., collision_measure="conflict-ttc")``, the seeds of
   ``evaluate_policy``), ``--event`` runs for further events (e.g. ``collision``);
3. naive Monte Carlo of ``--naive`` episodes (default 100 000) with β ~ p_nat. The CE
   estimate is of ``P(outcome, β ∈ [−1, 3])`` (the simulator's β range), so the naive
   one counts the draws outside the range as "no event": ``#(outcome, β ∈ range) / N``;
4. the criticality score on the naive episodes: among the successes, Spearman's
   correlation of each candidate score with the failure rate at the episode's β (bins of
   0.25 with ≥ 200 episodes) and with −β, as ``benchmarks/criticality_score.py`` does for
   scripted egos; the candidates include the path-conflict time-to-collision
   (``min_conflict_ttc``, the naive episodes are run with ``conflicts=True``).

The policy is trained once (``--ego``, default ``runs/ce_sim_ego/ego.pt``, made with
``--train-steps`` if missing); its sidecar is recorded in the JSON. Writes
``benchmarks/ce_simulator.json``. Usage:
``python benchmarks/ce_simulator.py [--ego PATH] [--naive 100000] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
from scipy import stats

from isgmt_data.density import load_density
from isgmt_train.evaluation import (
    cross_entropy_search,
    evaluate_policy,
    load_policy,
    resolve_social,
)
from isgmt_train.evaluation.rollout import (
    FAILURE_LEVEL,
    TTC_SCALE,
    criticality,
    episode_runner,
    run_episode_records,
)
from isgmt_train.evaluation.seeds import subseed
from isgmt_train.sim.outcomes import COLLISION, SUCCESS, TIMEOUT

Z90 = 1.6448536269514722
NATURAL = "normal:1.5,0.5"
SIDECAR_FIELDS = ("scheme", "scenario", "natural", "social", "seed", "steps", "wall_time_s",
                  "steps_per_s", "sim_options", "train_outcomes", "train_mean_return",
                  "package_version")


def train(path: Path, steps: int) -> None:
    """Train the NEP ego of this benchmark (T-intersection, scripted traffic, seed 0)."""
    from isgmt_train.ego.config import EgoTrainConfig
    from isgmt_train.ego.train import train_ego

    cfg = EgoTrainConfig(scheme="nep", scenario="t-intersection", natural=NATURAL,
                         social="scripted", timesteps=steps, seed=0, out_dir=str(path.parent))
    train_ego(cfg, name=path.stem)


def rate(indicator_terms: np.ndarray) -> dict:
    """p, se and the 90 % interval of the mean of per-episode terms (w·1 or 1)."""
    n = indicator_terms.size
    p = float(indicator_terms.mean())
    se = float(indicator_terms.std(ddof=1) / math.sqrt(n))
    return {"p": p, "se": se, "ci90": [max(p - Z90 * se, 0.0), p + Z90 * se]}


def conflict_search(model, side: dict, seed: int, event: str, measure: str):
    """The default CE-IS evaluation with another collision measure or event: the search of
    ``evaluate_policy`` (its seeds 0 and 1 under ``seed``, its budget), run directly."""
    from isgmt_train.evaluation.evaluate import _CE_DRAWS, _WORLDS

    p_nat = load_density(NATURAL)
    run = episode_runner(model, side["scenario"], subseed(seed, _WORLDS), event=event,
                         social=resolve_social(side.get("social", "scripted")),
                         sim_options=side.get("sim_options") or {}, collision_measure=measure)
    return cross_entropy_search(run, p_nat, mu0=float(p_nat.mean()), sigma=0.5, n_per_iter=1000,
                                n_final=5000, event=event, failure_level=FAILURE_LEVEL,
                                seed=subseed(seed, _CE_DRAWS))


def ce_row(report: dict, ce, wall: float) -> dict:
    """Collision and failure rates of a CE-IS evaluation, its path and its cost."""
    w = np.exp(ce.log_w)
    col, fail = ce.outcomes == COLLISION, ce.outcomes != SUCCESS
    return {
        "rule": ce.settings["rule"], "alpha": ce.settings["alpha"],
        "mu_path": [round(float(m), 4) for m in ce.mu_path],
        "levels": [round(float(v), 4) for v in ce.elite_thresholds],
        "at_failure_level": list(ce.at_failure_level),
        "event_fractions": [round(float(v), 4) for v in ce.event_fractions],
        "stop": ce.stop_reason, "n_iter": ce.n_iter,
        "collision": rate(w * col), "failure": rate(w * fail),
        "timeout": rate(w * (ce.outcomes == TIMEOUT)),
        "pareto_k_collision": ce.estimate.collision.pareto_k, "ess": ce.estimate.ess,
        "warnings": report["warnings"] if report is not None else ce.estimate.warnings(),
        "episodes": int(ce.estimate.n_episodes_total), "wall_s": round(wall, 1),
    }


def agree(a: dict, b: dict) -> dict:
    """Whether two estimates agree: difference within 1.645 of its combined se, and
    whether each one's 90 % interval holds the other's point."""
    d = a["p"] - b["p"]
    s = math.hypot(a["se"], b["se"])
    return {"difference": d, "z": d / s if s > 0 else math.nan,
            "within_combined_90": bool(abs(d) <= Z90 * s),
            "intervals_overlap": bool(a["ci90"][0] <= b["ci90"][1] and b["ci90"][0] <= a["ci90"][1])}


def criticality_study(rec, betas: np.ndarray) -> dict:
    """Spearman's ρ, among the successes, of each score with the failure rate at β."""
    out = rec.outcome
    fail, suc = out != SUCCESS, out == SUCCESS
    edges = np.arange(-1.0, 3.0001, 0.25)
    b = np.clip(np.digitize(betas, edges) - 1, 0, edges.size - 2)
    counts = np.bincount(b, minlength=edges.size - 1)
    fr = np.bincount(b, fail, edges.size - 1) / np.maximum(counts, 1)
    ok = counts[b] >= 200
    scores = {
        "clearance": np.exp(-rec.min_gap / 5.0), "ttc": np.exp(-rec.min_ttc / TTC_SCALE),
        "conflict_ttc": np.exp(-rec.min_conflict_ttc / TTC_SCALE),
        "time": rec.duration / rec.time_limit, "criticality": criticality(rec, "failure"),
        "criticality_conflict_ttc": criticality(rec, "failure", collision_measure="conflict-ttc"),
        "minus_return": -rec.reward, "oracle_minus_beta": -betas,
    }
    m = suc & ok
    crit = scores["criticality"]
    top = crit >= np.quantile(crit, 0.9)
    return {
        "bins": [[float(edges[i]), float(edges[i + 1]), int(counts[i]), float(fr[i])]
                 for i in range(edges.size - 1) if counts[i] >= 200],
        "spearman_successes_vs_failure_rate_at_beta": {
            k: float(stats.spearmanr(v[m], fr[b][m])[0]) for k, v in scores.items()},
        "spearman_successes_vs_minus_beta": {
            k: float(stats.spearmanr(v[suc], -betas[suc])[0]) for k, v in scores.items()},
        "auc_failures_over_successes": {  # without the outcome on top: the measures alone
            k: float(stats.mannwhitneyu(v[fail], v[suc]).statistic / (fail.sum() * suc.sum()))
            for k, v in scores.items() if not k.startswith("criticality") and fail.any()},
        "criticality_quantiles_successes_5_50_95": [float(q) for q in np.quantile(crit[suc], [0.05, 0.5, 0.95])],
        "ttc_min_quantiles_successes_5_50_95_s": [float(q) for q in np.quantile(rec.min_ttc[suc], [0.05, 0.5, 0.95])],
        "conflict_ttc_min_quantiles_successes_5_50_95_s": [
            float(q) for q in np.quantile(rec.min_conflict_ttc[suc], [0.05, 0.5, 0.95])],
        "conflict_ttc_min_quantiles_failures_5_50_95_s": [
            float(q) for q in np.quantile(rec.min_conflict_ttc[fail], [0.05, 0.5, 0.95])] if fail.any() else None,
        "failures_in_top_10pct_criticality": float(fail[top].mean()),
        "failures_in_lowest_10pct_return": float(fail[rec.reward <= np.quantile(rec.reward, 0.1)].mean()),
        "return_quantiles_5_50_95": {
            k: [float(q) for q in np.quantile(rec.reward[mm], [0.05, 0.5, 0.95])] if mm.any() else None
            for k, mm in (("success", suc), ("collision", out == COLLISION), ("timeout", out == TIMEOUT))},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ego", default="runs/ce_sim_ego/ego.pt")
    ap.add_argument("--train-steps", type=int, default=600_000)
    ap.add_argument("--naive", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--event", action="append", default=[],
                    help="also run the default search for this event (repeatable)")
    ap.add_argument("--out", default="benchmarks/ce_simulator.json")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)  # as evaluate_policy does: the small MLP is faster on one thread
    ego = Path(args.ego)
    if not ego.is_file():
        train(ego, args.train_steps)
    model, side = load_policy(ego)
    doc: dict = {"ego": str(ego), "sidecar": {k: side.get(k) for k in SIDECAR_FIELDS},
                 "natural": NATURAL, "seed": args.seed}
    for name, kw in (("multilevel", {}), ("paper", {"rule": "paper", "alpha": 0.0})):
        t0 = time.perf_counter()
        report, ce = evaluate_policy(str(ego), NATURAL, seed=args.seed, **kw)
        doc[name] = ce_row(report, ce, time.perf_counter() - t0)
        print(name, json.dumps(doc[name]), flush=True)
    searches = [("multilevel_conflict_ttc", "failure", "conflict-ttc")]
    searches += [(f"multilevel_{e}", e, "ttc") for e in args.event]
    for name, event, measure in searches:
        t0 = time.perf_counter()
        ce = conflict_search(model, side, args.seed, event, measure)
        doc[name] = {"event": event, "collision_measure": measure,
                     **ce_row(None, ce, time.perf_counter() - t0)}
        print(name, json.dumps(doc[name]), flush=True)

    # naive Monte Carlo: β ~ p_nat; draws outside [-1, 3] count as no event
    p_nat = load_density(NATURAL)
    betas = np.asarray(p_nat.sample(args.naive, random_state=args.seed + 1000), np.float64)
    inside = (betas >= -1.0) & (betas <= 3.0)
    t0 = time.perf_counter()
    rec = run_episode_records(model, side["scenario"], betas[inside], seed=args.seed + 1000,
                              sim_options=side.get("sim_options") or {}, conflicts=True)
    wall = time.perf_counter() - t0
    out = np.zeros(args.naive, np.int8)
    out[inside] = rec.outcome
    doc["naive"] = {"episodes": int(inside.sum()), "draws": args.naive, "wall_s": round(wall, 1),
                    "collision": rate((out == COLLISION).astype(float)),
                    "failure": rate(((out == COLLISION) | (out == TIMEOUT)).astype(float)),
                    "timeout": rate((out == TIMEOUT).astype(float))}
    print("naive", json.dumps(doc["naive"]), flush=True)
    doc["agreement"] = {f"{r}/{k}": agree(doc[r][k], doc["naive"][k])
                        for r in ("multilevel", "paper", *(n for n, _, _ in searches))
                        for k in ("collision", "failure")}
    doc["criticality"] = criticality_study(rec, betas[inside])
    print(json.dumps({"agreement": doc["agreement"], "criticality": doc["criticality"]}, indent=1))
    with open(args.out, "w") as f:
        json.dump(doc, f, indent=1, default=float)
        f.write("\n")


if __name__ == "__main__":
    main()
