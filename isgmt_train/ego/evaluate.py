"""CE-IS evaluation of a saved ego policy: CE search, final IS estimate, report files.

:func:`evaluate_policy` runs the SPEC §4 procedure on a policy ``.zip`` (scenario, social
policy and simulator options from its sidecar) and returns the report dict and the
:class:`~isgmt_train.evaluation.cross_entropy.CEResult`; :func:`write_report` writes
``report.json``, ``metrics.csv`` and the figures, each atomically, ``report.json`` last.
"""

from __future__ import annotations

import csv
import io
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from isgmt_data._atomic import write_bytes_atomic, write_text_atomic
from isgmt_data.provenance import json_default, package_version
from isgmt_train.ego.train import load_policy, resolve_social

__all__ = ["METRIC_COLUMNS", "evaluate_policy", "write_report"]

#: Columns of ``metrics.csv`` (one row per outcome, plus ``success_complement``).
METRIC_COLUMNS = (
    "outcome", "p", "se", "ci90_lo", "ci90_hi", "ci95_lo", "ci95_hi", "rel_half_width90",
    "raw", "raw_ci95_lo", "raw_ci95_hi", "n_events", "pareto_k", "ess", "max_weight_share",
    "n_episodes", "n_episodes_total",
)


def evaluate_policy(
    ego: str | Path,
    natural: str,
    episodes: int = 5000,
    ce_episodes: int = 1000,
    seed: int = 0,
    *,
    mu0: float | None = None,
    sigma: float = 0.5,
    max_iter: int = 10,
    tol: float = 0.01,
    elite_frac: float = 0.1,
    failure_level: float | None = None,
    on_episodes: Callable[[int], None] | None = None,
    on_iteration: Callable[[int, float, float], None] | None = None,
) -> tuple[dict[str, Any], Any]:
    """Cross-entropy search for the ego's failures, then the IS estimate (SPEC §4).

    Parameters
    ----------
    ego : path
        Policy ``.zip`` (or a folder with ``ego.zip``) with its JSON sidecar.
    natural : str
        ``p_nat``: a ``kde.pkl`` path or a spec.
    episodes : int, default 5000
        ``N_s``, episodes from the final proposal.
    ce_episodes : int, default 1000
        Episodes per CE iteration.
    seed : int, default 0
        Seeds the β draws and the simulator worlds: same seed, same estimate.
    mu0 : float, optional
        Initial proposal mean (β units); default the mean of ``p_nat``.
    sigma, max_iter, tol, elite_frac, failure_level
        As in :func:`~isgmt_train.evaluation.cross_entropy.cross_entropy_search`.
    on_episodes : callable ``(n) -> None``, optional
        Called after each batch of ``n`` episodes.
    on_iteration : callable ``(k, mu, threshold) -> None``, optional

    Returns
    -------
    (report, ce) : (dict, CEResult)
        ``report`` is JSON-able: the estimate (every SPEC §4 field), the CE search, the
        policy sidecar, timings.
    """
    import torch

    from isgmt_data.density import load_density
    from isgmt_train.ego.rollout import episode_runner
    from isgmt_train.ego.train import subseed
    from isgmt_train.evaluation import cross_entropy_search

    # one intra-op thread: torch's spinning workers slow the small batched MLP ~5x here
    torch.set_num_threads(1)
    p_nat = load_density(natural)
    model, meta = load_policy(ego)
    social = resolve_social(meta.get("social", "scripted"))
    scenario = meta["scenario"]
    run = episode_runner(model, scenario, subseed(seed, 1), social=social,
                         sim_options=meta.get("sim_options") or {}, on_batch=on_episodes)
    start = float(p_nat.mean()) if mu0 is None else float(mu0)
    t0 = time.perf_counter()
    ce = cross_entropy_search(run, p_nat, mu0=start, sigma=sigma, n_per_iter=ce_episodes,
                              elite_frac=elite_frac, tol=tol, max_iter=max_iter, n_final=episodes,
                              seed=subseed(seed, 0), failure_level=failure_level,
                              on_iteration=on_iteration)
    wall = time.perf_counter() - t0
    est = ce.estimate
    n_all = est.n_episodes_total
    report = {
        "kind": "isgmt CE-IS evaluation",
        "package_version": package_version(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "ego": str(ego),
        "policy": {k: meta.get(k) for k in ("scheme", "scenario", "natural", "social", "seed",
                                            "steps", "training_distribution", "package_version")},
        "scenario": scenario,
        "natural": natural,
        "p_nat": str(getattr(p_nat, "spec", type(p_nat).__name__)),
        "seed": int(seed),
        "settings": {"episodes": episodes, "ce_episodes": ce_episodes, "mu0": start,
                     "sigma": sigma, "max_iter": max_iter, "tol": tol, "elite_frac": elite_frac,
                     "failure_level": failure_level},
        "rates": {
            "success": est.success_complement.p, "collision": est.collision.p,
            "timeout": est.timeout.p, "success_direct": est.success.p,
            "note": "success = covered p_nat mass - collision - timeout (unbiased, precise under "
                    "a failure-seeking proposal); success_direct = mean(w*1[success])",
        },
        "estimate": est.to_dict(),
        "ce": ce.to_dict(),
        "wall_time_s": round(wall, 3),
        "episodes_per_s": n_all / wall if wall > 0 else None,
    }
    return report, ce


def _metric_rows(est: Any) -> list[dict[str, Any]]:
    rows = []
    for name in ("success", "collision", "timeout", "success_complement"):
        r = getattr(est, name)
        rows.append({
            "outcome": name, "p": r.p, "se": r.se, "ci90_lo": r.ci90[0], "ci90_hi": r.ci90[1],
            "ci95_lo": r.ci95[0], "ci95_hi": r.ci95[1], "rel_half_width90": r.rel_half_width90,
            "raw": r.raw, "raw_ci95_lo": r.raw_ci95[0], "raw_ci95_hi": r.raw_ci95[1],
            "n_events": r.n_events, "pareto_k": r.pareto_k, "ess": est.ess,
            "max_weight_share": est.max_weight_share, "n_episodes": est.n_episodes,
            "n_episodes_total": est.n_episodes_total,
        })
    return rows


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def _figures(report: dict[str, Any], ce: Any) -> dict[str, bytes]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out: dict[str, bytes] = {}
    # CE μ path and the elite levels
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    it = np.arange(len(ce.mu_path))
    ax.plot(it, ce.mu_path, "o-", color="C0", label="proposal mean μ")
    ax.axhline(report["ce"]["mu_path"][0], color="0.6", ls=":", label="μ0")
    ax.set_xlabel("CE iteration")
    ax.set_ylabel("μ (β)")
    ax.set_ylim(-1.05, 3.05)
    if ce.elite_thresholds:
        ax2 = ax.twinx()
        ax2.plot(np.arange(1, len(ce.elite_thresholds) + 1), ce.elite_thresholds, "s--",
                 color="C3", ms=4, label="elite level γ")
        ax2.set_ylabel("elite level γ (episode reward)", color="C3")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"CE search: μ* = {ce.mu:.3f} ({'converged' if ce.converged else 'not converged'})")
    out["ce_mu.png"] = _png(fig)
    plt.close(fig)

    # weight distribution per outcome
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    lw10 = ce.log_w / np.log(10.0)
    finite = np.isfinite(lw10)
    bins = np.linspace(lw10[finite].min(), lw10[finite].max() + 1e-9, 41) if finite.any() else 10
    for code, name, col in ((1, "success", "C2"), (2, "collision", "C3"), (3, "timeout", "C1")):
        sel = finite & (ce.outcomes == code)
        if sel.any():
            ax.hist(lw10[sel], bins=bins, alpha=0.6, color=col, label=f"{name} ({sel.sum()})")
    e = ce.estimate
    ax.set_xlabel("log10 w = log10 p_nat(β)/q(β)")
    ax.set_ylabel("episodes")
    ax.set_title(f"weights: ESS {e.ess:.0f} of {e.n_episodes}, max share {e.max_weight_share:.3f}")
    ax.legend(fontsize=8)
    out["weights.png"] = _png(fig)
    plt.close(fig)

    # estimates with 90 / 95 % intervals
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    rates = [("SR", e.success_complement), ("CR", e.collision), ("TR", e.timeout)]
    for i, (_label, r) in enumerate(rates):
        ax.plot([i, i], r.ci95, color="C0", lw=2, alpha=0.4, label="95 % CI" if i == 0 else None)
        ax.plot([i, i], r.ci90, color="C0", lw=5, alpha=0.8, label="90 % CI" if i == 0 else None)
        ax.plot(i, r.p, "ko", label="IS estimate" if i == 0 else None)
        ax.plot(i + 0.15, r.raw, "x", color="C1", label="raw (under proposal)" if i == 0 else None)
    ax.set_xticks(range(3), [f"{lab}\n{r.p:.3f}" for lab, r in rates])
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("rate under p_nat")
    ax.set_title(f"{report['scenario']}: {report['policy'].get('scheme') or '?'} policy")
    ax.legend(fontsize=8, loc="best")
    out["estimates.png"] = _png(fig)
    plt.close(fig)
    return out


def write_report(report: dict[str, Any], ce: Any, out_dir: str | Path) -> Path:
    """Write ``metrics.csv``, ``ce_mu.png``, ``weights.png``, ``estimates.png``, ``report.json``.

    Every file goes through a temporary file and a rename; ``report.json`` is written last,
    so its presence means the run completed.

    Returns
    -------
    Path
        ``out_dir/report.json``.
    """
    out = Path(out_dir)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=METRIC_COLUMNS, lineterminator="\n")
    w.writeheader()
    for row in _metric_rows(ce.estimate):
        w.writerow({k: (v if not isinstance(v, float) or np.isfinite(v) else "") for k, v in row.items()})
    figs = _figures(report, ce)
    write_text_atomic(out / "metrics.csv", buf.getvalue())
    for name, data in figs.items():
        write_bytes_atomic(out / name, data)
    report = dict(report, files=["metrics.csv", *figs])
    path = out / "report.json"
    write_text_atomic(path, json.dumps(report, indent=2, default=json_default, allow_nan=False) + "\n")
    return path
