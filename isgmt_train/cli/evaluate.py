"""``isgmt-train evaluate``: CE-IS evaluation of an ego policy → report.json, metrics.csv, PNGs."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from isgmt_train.cli._app import app


def _g(v: float | None) -> str:
    """Four significant digits (rates span 1 down to 1e-5)."""
    import math

    return "–" if v is None or not math.isfinite(v) else f"{v:.4g}"


def _fmt(v: float | None, digits: int = 4) -> str:
    import math

    return "–" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


@app.command("evaluate")
def evaluate(
    ego: Annotated[str, typer.Option("--ego", help="Ego policy: ego.pt (with its ego.json sidecar) "
                                     "or its folder, or a scripted reference ego: "
                                     "'scripted-careful' | 'always-fast'. An SB3 .zip made "
                                     "elsewhere: convert it first with 'isgmt-train import-sb3'.", show_default=False)],
    natural: Annotated[str, typer.Option("--natural", help="Naturalistic β density: kde.pkl or a spec "
                                         "such as normal:1.5,0.5 (β units).", show_default=False)],
    episodes: Annotated[int, typer.Option(help="Episodes from the final CE proposal (N_s).")] = 5000,
    ce_episodes: Annotated[int, typer.Option(help="Episodes per CE iteration.")] = 1000,
    max_iter: Annotated[int, typer.Option(help="Iteration cap of the CE search. It stops earlier "
                                          "once the level reached the failure level and the "
                                          "mean settled within its standard error (the "
                                          "paper's rule: |Δμ| < 0.01).")] = 10,
    sigma: Annotated[str, typer.Option(help="Fixed standard deviation of every Gaussian "
                                       "proposal component (β units; the paper's 0.5), or "
                                       "'natural': the sd of --natural, the paper's width "
                                       "relative to its p_nat.")] = "0.5",
    rho: Annotated[float, typer.Option(help="Elite fraction: the level is the ρ-quantile of the "
                                       "criticality from the top (the paper's rule: the ρ "
                                       "lowest episode rewards).")] = 0.1,
    family: Annotated[str, typer.Option(help="Proposal family: 'gaussian' (N(μ, σ²), the paper's) "
                                        "or 'mixture' (Gaussians of the same σ fitted by "
                                        "weighted EM, one per failure mode).")] = "gaussian",
    components: Annotated[int, typer.Option(help="Components of the mixture family.")] = 2,
    event: Annotated[str, typer.Option(help="CE target: 'failure' (collision or timeout), "
                                       "'collision' or 'timeout'.")] = "failure",
    alpha: Annotated[float, typer.Option(help="Weight of the defensive p_nat component of the "
                                         "proposal; every weight is then ≤ 1/α. 0 turns it "
                                         "off.")] = 0.1,
    rule: Annotated[str, typer.Option(help="'multilevel' (SPEC §4: level = min(failure level, "
                                      "ρ-quantile of the criticality), elite at or beyond it) "
                                      "or 'paper' (elite = lowest ρ episode rewards, stop at "
                                      "|Δμ| < 0.01). The paper's setup is --rule paper "
                                      "--alpha 0.")] = "multilevel",
    seed: Annotated[int, typer.Option(help="Seed of every β draw and simulator world.")] = 0,
    mu0: Annotated[float | None, typer.Option(help="Initial CE mean (β units). Default: mean of "
                                              "--natural.")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder of report.json, "
                                      "metrics.csv and the figures.")] = Path("runs/evaluate"),
    scenario: Annotated[str | None, typer.Option(help="Only with a scripted --ego: the scenario "
                                                 "(a policy file brings its own). Default: "
                                                 "t-intersection.")] = None,
    social: Annotated[str | None, typer.Option(help="Only with a scripted --ego: the social policy "
                                               "('default': the learned one shipped for the "
                                               "scenario, 'scripted', or a social.pt path; a "
                                               "policy file brings its own). Default: "
                                               "'default'.")] = None,
    time_limit: Annotated[float | None, typer.Option(help="Only with a scripted --ego: episode "
                                                     "time limit [s]. Default: the simulator's.")] = None,
    deterministic: Annotated[bool, typer.Option("--deterministic", help="Act with the policy's "
                                                "most likely action (the authors' evaluation) "
                                                "instead of sampling it from seeded per-episode "
                                                "streams. The argmax of a trained ego is the "
                                                "top speed almost everywhere: see "
                                                "docs/training.md.")] = False,
    collision_measure: Annotated[str, typer.Option(help="Collision closeness in the CE "
                                                   "criticality: 'ttc' (smallest time-to-collision "
                                                   "with any vehicle) or 'conflict-ttc' (only "
                                                   "vehicles whose path conflicts with the ego's; "
                                                   "about 2x the simulation cost). See "
                                                   "docs/evaluation.md.")] = "ttc",
) -> None:
    """Cross-entropy search for the ego's failures, then the unbiased IS estimate (SPEC §4)."""
    from isgmt_data.cli.common import (
        check_output,
        claim_output,
        commit_folder,
        discard_folder,
        progress,
        staging_folder,
        watch_folder,
    )
    from isgmt_data.density import load_density
    from isgmt_data.errors import InputError
    from isgmt_train.evaluation.cross_entropy import EVENTS, FAMILIES, RULES
    from isgmt_train.evaluation.evaluate import check_budget, evaluate_policy, proposal_sigma
    from isgmt_train.evaluation.policy_files import load_policy
    from isgmt_train.evaluation.report import METRIC_ROWS, write_report
    from isgmt_train.evaluation.rollout import COLLISION_MEASURES
    from isgmt_train.sim.scripted_ego import SCRIPTED_EGOS

    check_budget(episodes, ce_episodes, max_iter, names=("--episodes", "--ce-episodes", "--max-iter"))
    for name, value, allowed in (("--family", family, FAMILIES), ("--event", event, tuple(EVENTS)),
                                 ("--rule", rule, RULES),
                                 ("--collision-measure", collision_measure, COLLISION_MEASURES)):
        if value not in allowed:
            raise InputError(f"{name} must be one of {', '.join(allowed)}, got {value!r}")
    if not 0 < rho < 1:
        raise InputError(f"--rho must lie in (0, 1), got {rho}")
    if not 0 <= alpha < 1:
        raise InputError(f"--alpha must lie in [0, 1), got {alpha}")
    scripted = ego in SCRIPTED_EGOS
    if not scripted and (scenario is not None or time_limit is not None or social is not None):
        raise InputError("--scenario, --social and --time-limit go with a scripted --ego only; a policy "
                         "file brings its own in its sidecar")
    if scripted:
        from isgmt_train.evaluation.policy_files import DEFAULT_SOCIAL, resolve_social
        from isgmt_train.sim.config import normalise_scenario

        scenario = normalise_scenario(scenario or "t-intersection")
        social = DEFAULT_SOCIAL if social is None else social
        resolve_social(social, scenario)  # a bad path or file fails here, with one line
    inputs = ([] if scripted else [Path(ego)]) + ([natural] if Path(natural).exists() else [])
    check_output(out, "folder", inputs=inputs)
    sigma_value = proposal_sigma(sigma, load_density(natural))  # a bad spec or σ fails before torch loads
    if not scripted:
        load_policy(ego)
    extra = ({"scenario": scenario, "social": social,
              "sim_options": {} if time_limit is None else {"time_limit": time_limit}}
             if scripted else {})
    # every input is checked: one evaluation (or training) at a time writes --out; holding
    # it, the staging folder a killed evaluation left beside --out is removed (and named)
    claim_output(out)
    watch_folder(out)
    total = max_iter * ce_episodes + episodes
    with progress() as bar:
        task = bar.add_task("CE search", total=total)

        def on_iter(k: int, mu, level: float) -> None:
            text = ", ".join(f"{m:.3f}" for m in (mu if isinstance(mu, tuple) else (mu,)))
            bar.update(task, description=f"CE iteration {k + 1}: μ={text}")

        def on_ep(n: int) -> None:
            bar.advance(task, n)

        report, ce = evaluate_policy(ego, natural, episodes, ce_episodes, seed, mu0=mu0,
                                     sigma=sigma_value, rho=rho, max_iter=max_iter, family=family,
                                     components=components, alpha=alpha, event=event, rule=rule,
                                     deterministic=deterministic, collision_measure=collision_measure,
                                     on_episodes=on_ep, on_iteration=on_iter, **extra)
        bar.update(task, total=bar.tasks[0].completed, description="CE-IS evaluation")
    # the report's files are written together beside --out and renamed into place in one
    # step: a reader sees the previous report or this one, never a mix of the two
    staging = staging_folder(out, carry_over=True)
    try:
        name = write_report(report, ce, staging).name
        commit_folder(staging, out)
    except BaseException:
        discard_folder(staging)
        raise
    path = out / name

    from rich import box
    from rich.console import Console
    from rich.table import Table

    e = ce.estimate
    mu_text = ", ".join(f"{m:.3f}" for m in (ce.mu if isinstance(ce.mu, tuple) else (ce.mu,)))
    t = Table(title=f"{report['scenario']} · {report['policy'].get('scheme') or '?'} policy · "
              f"p_nat {report['p_nat']} · CE μ* {mu_text}", box=box.SIMPLE_HEAD, padding=(0, 1))
    for col in ("rate", "IS p̂", "SE", "± per ep.", "90% CI", "k̂", "events"):
        t.add_column(col, justify="right", no_wrap=True)
    # the same rows and numbers as metrics.csv (95 % CI, raw rates, relative half-width: there)
    for label, name, _how in METRIC_ROWS[:3]:
        r = getattr(e, name)
        t.add_row("SR (compl.)" if label == "SR" else label, _g(r.p), _g(r.se), _g(r.sd),
                  f"{_g(r.ci90[0])}–{_g(r.ci90[1])}", _fmt(r.pareto_k, 2), str(r.n_events))
    t.caption = (f"k̂: Pareto k̂ of the rate's weights · ESS {e.ess:.0f} / {e.n_episodes} · max weight share {e.max_weight_share:.3f} · "
                 f"episodes {e.n_episodes} final, {e.n_episodes_total} with CE. SR (compl.) is "
                 f"the complement, covered p_nat mass − CR − TR; the direct estimate "
                 f"{_g(e.success.p)} (SE {_g(e.success.se)}) differs by its larger sampling "
                 "error: a failure-seeking proposal samples successes where their weights are large.")
    console = Console()
    console.print(t)
    console.print(ce.describe_stop())
    for warning in e.warnings():
        console.print(f"[bold red]warning:[/] {warning}")
    typer.echo(f"wrote {path} (+ metrics.csv, ce_mu.png, weights.png, estimates.png)")
