"""``isgmt-train evaluate``: CE-IS evaluation of an ego policy → report.json, metrics.csv, PNGs."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from isgmt_train.cli._app import app


def _fmt(v: float | None, digits: int = 4) -> str:
    import math

    return "–" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


@app.command("evaluate")
def evaluate(
    ego: Annotated[Path, typer.Option("--ego", help="Ego policy .zip (with its .json sidecar) or "
                                      "its folder.", show_default=False)],
    natural: Annotated[str, typer.Option("--natural", help="Naturalistic β density: kde.pkl or a spec "
                                         "such as normal:1.5,0.5 (β units).", show_default=False)],
    episodes: Annotated[int, typer.Option(help="Episodes from the final CE proposal (N_s).")] = 5000,
    ce_episodes: Annotated[int, typer.Option(help="Episodes per CE iteration.")] = 1000,
    max_iter: Annotated[int, typer.Option(help="At most this many CE iterations (stop earlier "
                                          "when |Δμ| < 0.01).")] = 10,
    seed: Annotated[int, typer.Option(help="Seed of every β draw and simulator world.")] = 0,
    mu0: Annotated[float | None, typer.Option(help="Initial CE mean (β units). Default: mean of "
                                              "--natural.")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder of report.json, "
                                      "metrics.csv and the figures.")] = Path("runs/evaluate"),
) -> None:
    """Cross-entropy search for the ego's failures, then the unbiased IS estimate (SPEC §4)."""
    from isgmt_data.cli.common import progress
    from isgmt_data.density import load_density
    from isgmt_train.evaluation.evaluate import check_budget, evaluate_policy
    from isgmt_train.evaluation.policy_files import load_policy
    from isgmt_train.evaluation.report import write_report

    check_budget(episodes, ce_episodes, max_iter, names=("--episodes", "--ce-episodes", "--max-iter"))
    load_density(natural)  # fail on a bad spec before loading torch
    load_policy(ego)
    total = max_iter * ce_episodes + episodes
    with progress() as bar:
        task = bar.add_task("CE search", total=total)

        def on_iter(k: int, mu: float, level: float) -> None:
            bar.update(task, description=f"CE iteration {k + 1}: μ={mu:.3f}")

        def on_ep(n: int) -> None:
            bar.advance(task, n)

        report, ce = evaluate_policy(ego, natural, episodes, ce_episodes, seed, mu0=mu0,
                                     max_iter=max_iter, on_episodes=on_ep, on_iteration=on_iter)
        bar.update(task, total=bar.tasks[0].completed, description="CE-IS evaluation")
    path = write_report(report, ce, out)

    from rich.console import Console
    from rich.table import Table

    e = ce.estimate
    t = Table(title=f"{report['scenario']} · {report['policy'].get('scheme') or '?'} policy · "
              f"p_nat {report['p_nat']} · CE μ* {ce.mu:.3f} ({ce.n_iter} it.)")
    for col in ("rate", "IS estimate", "SE", "90% CI", "95% CI", "rel. hw 90%", "raw", "events"):
        t.add_column(col, justify="right")
    for label, r in (("SR", e.success_complement), ("CR", e.collision), ("TR", e.timeout)):
        t.add_row(label, _fmt(r.p), _fmt(r.se), f"[{_fmt(r.ci90[0])}, {_fmt(r.ci90[1])}]",
                  f"[{_fmt(r.ci95[0])}, {_fmt(r.ci95[1])}]", _fmt(r.rel_half_width90, 3),
                  _fmt(r.raw, 3), str(r.n_events))
    t.caption = (f"ESS {e.ess:.0f} / {e.n_episodes} · max weight share {e.max_weight_share:.3f} · "
                 f"Pareto k̂ {_fmt(e.pareto_k, 2)} · episodes {e.n_episodes} final, "
                 f"{e.n_episodes_total} with CE · SR = covered mass − CR − TR "
                 f"(direct {_fmt(e.success.p)} ± {_fmt(e.success.se)})")
    Console().print(t)
    typer.echo(f"wrote {path} (+ metrics.csv, ce_mu.png, weights.png, estimates.png)")
