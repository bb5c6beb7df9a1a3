"""``isgmt-train experiment NAME``: the paper's Tables I–III and the CEIS iterations figure."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from isgmt_train.cli._app import app


@app.command("experiment")
def experiment(
    name: Annotated[str, typer.Argument(help="table1 (synthetic p_nat), table2 (Gaussian ablation), "
                                        "table3 (naturalistic KDEs of four sites) or iterations "
                                        "(CEIS k = 1..10).", show_default=False)],
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Output folder. Default: "
                                             "results/<NAME>. Finished runs in it are reused, so "
                                             "rerunning an interrupted experiment resumes it.")] = None,
    seeds: Annotated[int, typer.Option(help="Training seeds per method (the paper reports one "
                                       "run per method).")] = 5,
    budget: Annotated[str, typer.Option(help="'paper' (1e7 env steps per policy, 5000-episode "
                                        "estimates) or 'small' (a smoke run: checks the "
                                        "plumbing, not the numbers).")] = "paper",
    backend: Annotated[str, typer.Option(help="'local' (a process pool over this machine's "
                                         "cores) or 'ray' (one Ray task per run; pip install "
                                         "'isgmt[ray]').")] = "local",
    address: Annotated[str | None, typer.Option(help="Ray cluster address (with --backend ray); "
                                                "default: a local Ray instance.")] = None,
    workers: Annotated[int | None, typer.Option(help="Processes (local) or CPUs of the local Ray "
                                                "instance. Default: all cores.")] = None,
    data: Annotated[Path | None, typer.Option(help="table3 / iterations: a folder with "
                                              "<site>/kde-train.pkl, kde-eval.pkl, kde-test.pkl "
                                              "(e.g. fitted on the real inD / rounD recordings with "
                                              "'isgmt-data fit-kde BETAS --split train,eval,test --out "
                                              "DIR/<site>'). "
                                              "Default: synthesize each site's recordings and fit "
                                              "them into OUT/data/.")] = None,
    sites: Annotated[str | None, typer.Option(help="table3 / iterations: only these sites' columns, "
                                              "comma-separated (heckstrasse, aseag, neuweiler, "
                                              "thiergarten); a later run with all of them reuses "
                                              "the finished runs. Default: all.")] = None,
    social: Annotated[str, typer.Option(help="Social traffic of every run: 'default' (the learned "
                                            "meta-policy shipped per scenario), 'scripted' (the "
                                            "scripted model: the committed tables in results/ were "
                                            "run with it) or a social.pt path.")] = "default",
    tables_only: Annotated[bool, typer.Option("--tables-only", help="Train nothing: write the "
                                              "tables from the runs finished so far in --out "
                                              "(an experiment that spans several sessions).")] = False,
) -> None:
    """Run a paper experiment: train every (method, seed), estimate under p_nat, write the tables.

    Writes OUT/NAME.csv and OUT/NAME.md (mean over seeds, std over seeds, the paper's
    per-episode '±', the 90 % CI of the mean, and the paper's numbers beside them),
    OUT/NAME.png, OUT/NAME.json (runs, wall times) and every run's outputs in OUT/runs/.
    """
    from isgmt_data.cli.common import check_output, claim_output, progress
    from isgmt_data.errors import InputError
    from isgmt_train.experiments import (
        BACKENDS,
        EXPERIMENTS,
        budget_named,
        experiment_runs,
        run_experiment,
    )

    if name not in EXPERIMENTS:
        raise InputError(f"unknown experiment {name!r}; choose one of {', '.join(EXPERIMENTS)}")
    if backend not in BACKENDS:
        raise InputError(f"--backend {backend}: choose one of {', '.join(BACKENDS)}")
    if workers is not None and workers < 1:
        raise InputError(f"--workers must be >= 1, got {workers}")
    site_list = None if sites is None else sites.split(",")
    from isgmt_train.evaluation.policy_files import resolve_social
    from isgmt_train.experiments.specs import SITES

    for scenario in sorted({"t-intersection", *SITES.values()}):  # a bad --social fails before any run
        resolve_social(social, scenario)
    total = len(experiment_runs(name, seeds, budget_named(budget), budget, sites=site_list, social=social))
    out = claim_output(check_output(out or Path("results") / name, "folder"))
    with progress() as bar:
        task = bar.add_task(f"{name}: runs", total=total)

        def on_run(result: dict, done: int, _total: int) -> None:
            spec = result["spec"]
            how = "reused" if result.get("skipped") else f"{result['wall_time_s']:.0f} s"
            bar.update(task, completed=done,
                       description=f"{name}: {spec['column']} {spec['method']} seed {spec['seed']} ({how})")

        summary = run_experiment(name, out, seeds=seeds, budget=budget, backend=backend, workers=workers,
                                 address=address, data=data, on_run=on_run, tables_only=tables_only,
                                 sites=site_list, social=social)
    skipped = sum(r["skipped"] for r in summary["runs"])
    typer.echo((out / f"{name}.md").read_text(encoding="utf-8"))
    typer.echo(f"wrote {out / (name + '.csv')}, {name}.md, {name}.png, {name}.json "
               f"({summary['finished']} runs finished, {skipped} reused; {summary['wall_time_s']:.0f} s)")
