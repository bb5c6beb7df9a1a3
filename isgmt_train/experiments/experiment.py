"""Run an experiment end to end: data step, every run (skipping finished ones), tables, figures.

``run_experiment("table1", out, seeds=5)`` writes into ``out``:

- ``runs/<key>/``: each run's outputs (policy, training curve, ``report.json`` or
  ``ceis.json``) and its ``result.json`` (what the table reads);
- ``<name>.csv`` and ``<name>.md``: the table (:mod:`tables`), the paper's numbers beside ours;
- ``<name>.json``: the run list, wall times, backend, budget;
- figures: ``<name>.png`` (SR / CR / TR per row with intervals; for ``iterations``, against
  the round k) and ``<name>-<column>-ceis.png`` (seed 0's CEIS proposals over p_nat and its
  per-round rates, the paper's Figs. 4–6).

A rerun with the same arguments skips every finished run, so an interrupted experiment
resumes where it stopped (runs in flight start again).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from isgmt_data._atomic import write_bytes_atomic, write_text_atomic
from isgmt_data.provenance import json_default, package_version
from isgmt_train.experiments.backends import make_backend
from isgmt_train.experiments.budgets import budget_named
from isgmt_train.experiments.naturalistic import prepare_site
from isgmt_train.experiments.plots import experiment_figure, iterations_figure
from isgmt_train.experiments.run import finished_result, run_spec
from isgmt_train.experiments.specs import EXPERIMENTS, SITES, RunSpec, experiment_runs
from isgmt_train.experiments.tables import table_csv, table_markdown, table_rows

__all__ = ["given_densities", "run_experiment"]


def _sites(specs: list[RunSpec]) -> list[str]:
    """The Table III sites whose ``site:split`` densities the specs name (not density specs)."""
    names = (n for s in specs for n in (s.natural, s.natural_train, s.natural_eval) if n)
    return sorted({n.split(":", 1)[0] for n in names} & set(SITES))


def given_densities(data: str | Path | dict[str, str], sites: list[str]) -> dict[str, str]:
    """The ``site:split`` densities the user brings instead of the data step.

    Parameters
    ----------
    data : path-like or dict
        A folder with ``<site>/kde-train.pkl``, ``kde-eval.pkl``, ``kde-test.pkl`` (for
        example fitted on the real inD / rounD recordings with ``isgmt-data fit-kde
        --split train,eval,test``), or a dict from ``site:split`` to a ``kde.pkl`` path
        or a density spec.
    sites : list of str
        The sites the experiment needs.

    Raises
    ------
    MissingInputError
        A needed density is not there.
    """
    from isgmt_data.errors import MissingInputError
    from isgmt_train.experiments.naturalistic import SPLITS

    if isinstance(data, dict):
        missing = [f"{s}:{p}" for s in sites for p in SPLITS if f"{s}:{p}" not in data]
        if missing:
            raise MissingInputError(f"densities missing for {', '.join(missing)}")
        return {k: str(v) for k, v in data.items()}
    root = Path(data)
    out = {f"{s}:{p}": root / s / f"kde-{p}.pkl" for s in sites for p in SPLITS}
    missing = [str(v) for v in out.values() if not v.is_file()]
    if missing:
        raise MissingInputError(f"--data {root}: {missing[0]} not found (expected <site>/kde-train.pkl, "
                                "kde-eval.pkl, kde-test.pkl per site; make them with isgmt-data fit-kde BETAS "
                                f"--split train,eval,test --out {root}/<site>)")
    return {k: str(v) for k, v in out.items()}


def _copy_proposal_figures(out: Path, results: list[dict[str, Any]]) -> None:
    """Each column's CEIS proposals over p_nat (the run's ``ceis.png``, seed 0) beside the table."""
    for res in results:
        spec = RunSpec.from_dict(res["spec"])
        fig = out / "runs" / spec.key() / "ceis.png"
        if spec.method == "ceis" and spec.seed == 0 and fig.is_file():
            label = "-".join(spec.key().split("__")[:2])  # column and method (with p0) as in runs/
            write_bytes_atomic(out / f"{spec.experiment}-{label}-ceis.png", fig.read_bytes())


def run_experiment(name: str, out: str | Path, *, seeds: int = 5, budget: str = "paper", backend: str = "local",
                   workers: int | None = None, address: str | None = None,
                   data: str | Path | dict[str, str] | None = None,
                   on_run: Callable[[dict[str, Any], int, int], None] | None = None,
                   tables_only: bool = False, sites: list[str] | None = None,
                   social: str = "default") -> dict[str, Any]:
    """Run experiment ``name`` into ``out`` and write its tables; return the summary.

    Parameters
    ----------
    name : {"table1", "table2", "table3", "iterations"}
    out : path-like
        Output folder (created; finished runs inside it are reused).
    seeds : int, default 5
        Training seeds 0 .. seeds-1 per method.
    budget : {"paper", "small"}
    backend : {"local", "ray"}
    workers : int, optional
        Local processes / CPUs of a local Ray instance (default: all cores).
    address : str, optional
        Ray cluster address (``--backend ray``).
    data : path-like or dict, optional
        Table III / iterations: the naturalistic densities to use (see
        :func:`given_densities`); default: synthesize recordings of each site and fit them
        (``out/data/<site>/``).
    on_run : callable ``(result, done, total) -> None``, optional
        Called as each run finishes (also for skipped, already finished runs).
    tables_only : bool, default False
        Train nothing: write the tables of the runs finished so far (an experiment that
        spans several sessions); the summary's ``finished`` says how many of all.
    sites : list of str, optional
        Table III / iterations: only these sites' columns (see :func:`experiment_runs`).
    social : str, default "default"
        Social traffic of every run: the learned meta-policy shipped per scenario,
        ``"scripted"`` (the runs of the committed tables in ``results/``) or a path.

    Returns
    -------
    dict
        What ``<name>.json`` holds: runs (key, wall time, skipped), budget, backend, tables.
    """
    out = Path(out)
    b = budget_named(budget)
    specs = experiment_runs(name, seeds, b, budget, sites=sites, social=social)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    sites = _sites(specs)
    densities = given_densities(data, sites) if data is not None and sites else {}
    be = make_backend(backend if not tables_only else "local", workers=workers, address=address)
    try:
        if sites and data is None and not tables_only:
            for paths in be.map_unordered(prepare_site, [(s, str(out), budget) for s in sites]):
                densities.update(paths)
        todo, results = [], []
        for s in specs:
            done = finished_result(out / "runs" / s.key(), s)
            if done is None:
                todo.append(s)
            else:
                results.append({**done, "skipped": True})
        total = len(specs)
        if on_run is not None:
            for i, r in enumerate(results, start=1):
                on_run(r, i, total)
        for r in be.map_unordered(run_spec, [] if tables_only else
                                  [(s.to_dict(), str(out), densities) for s in todo]):
            results.append(r)
            if on_run is not None:
                on_run(r, len(results), total)
    finally:
        if hasattr(be, "shutdown"):
            be.shutdown()
    if not results:
        from isgmt_data.errors import MissingInputError

        raise MissingInputError(f"{out}: no finished run of {name} to tabulate; run the experiment first")
    rows = table_rows(results, [s.to_dict() for s in specs])
    title = EXPERIMENTS[name][0]
    write_text_atomic(out / f"{name}.csv", table_csv(rows))
    write_text_atomic(out / f"{name}.md", table_markdown(rows, title))
    write_bytes_atomic(out / f"{name}.png", (iterations_figure if name == "iterations" else experiment_figure)(rows, title))
    _copy_proposal_figures(out, results)
    summary = {
        "experiment": name, "title": title, "seeds": seeds, "budget": budget, "budget_values": b.to_dict(),
        "backend": backend, "sites": _sites(specs), "social": social, "package_version": package_version(),
        "runs": [{"key": RunSpec.from_dict(r["spec"]).key(), "wall_time_s": r["wall_time_s"],
                  "skipped": bool(r.get("skipped"))} for r in sorted(results, key=lambda r: json.dumps(r["spec"]))],
        "finished": f"{len(results)}/{len(specs)}",
        "wall_time_s": round(time.perf_counter() - t0, 3),
        "run_wall_time_s": round(sum(r["wall_time_s"] for r in results), 3),
        "data": densities,
    }
    write_text_atomic(out / f"{name}.json", json.dumps(summary, indent=2, default=json_default) + "\n")
    return summary
