"""What each experiment runs: one :class:`RunSpec` per (method, seed, configuration).

A run trains one ego policy (a CEIS run: one policy per round) and estimates its rates
under the test density; the rows it fills in the experiment's table are named in
``rows``. Specs are plain data, so a process pool or a Ray cluster can run them anywhere,
and their :meth:`RunSpec.key` names the run's folder: the same spec always lands in the
same place, which is what lets a rerun skip finished runs.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from isgmt_data.errors import InputError
from isgmt_train.experiments.budgets import Budget

__all__ = ["EXPERIMENTS", "SCRIPTED_REFERENCE", "SITES", "RunSpec", "experiment_runs"]

#: The naturalistic sites of Table III and their scenario (the paper's four locations).
SITES: dict[str, str] = {"heckstrasse": "t-intersection", "aseag": "t-intersection",
                         "neuweiler": "roundabout", "thiergarten": "roundabout"}
#: Table I's synthetic naturalistic density (β units).
SYNTHETIC_NATURAL = "normal:1.5,0.5"
#: The row of the scripted reference ego (not trained; evaluated like the others).
SCRIPTED_REFERENCE = "scripted-careful"


@dataclass(frozen=True)
class RunSpec:
    """One run of an experiment.

    Attributes
    ----------
    experiment : str
        ``table1``, ``table2``, ``table3`` or ``iterations``.
    column : str
        The table column the run fills: a scenario, or ``scenario/site``.
    method : str
        ``gep``, ``gis``, ``nep``, ``ceis`` (trained) or ``scripted-careful`` (evaluated
        only).
    rows : tuple of str
        The table rows the run fills, in order (a CEIS run: one per round, ``CEIS k=1``…).
    training : str
        How the training distribution is printed in the table (``U(-1, 3)``, ``KDE``…).
    scenario : str
    seed : int
        Seeds the training and the evaluation of the run.
    natural : str
        The test density of the estimates (spec or ``kde.pkl`` path; for Table III a name
        ``site:test`` resolved by the experiment's data step).
    natural_train, natural_eval : str or None
        Table III's training-weight and intermediate-evaluation densities.
    p0 : str or None
        CEIS's first training distribution when given (Table II's Gaussians).
    iterations : int
        CEIS rounds K.
    budget : str
        The budget's name (its values are in :mod:`budgets`).
    extra : dict
        Further :class:`~isgmt_train.ego.config.EgoTrainConfig` fields.
    social : str
        The social traffic of training and evaluation (``--social``: ``default``,
        ``scripted`` or a path). ``scripted`` is left out of :meth:`to_dict`, so the runs
        made before the field existed (all scripted) keep their keys and are reused.
    social_sha256 : str or None
        Content hash of the learned social policy the run meets (None for ``scripted``),
        so that a run is tied to the policy, not to a name: a new shipped default makes
        new runs, and a run whose policy changed under it is refused
        (:func:`~isgmt_train.experiments.run.run_spec`).
    """

    experiment: str
    column: str
    method: str
    rows: tuple[str, ...]
    training: str
    scenario: str
    seed: int
    natural: str
    natural_train: str | None = None
    natural_eval: str | None = None
    p0: str | None = None
    iterations: int = 1
    budget: str = "paper"
    extra: dict[str, Any] = field(default_factory=dict)
    social: str = "scripted"
    social_sha256: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """The spec as JSON-able data."""
        d = asdict(self)
        d["rows"] = list(self.rows)
        if d["social"] == "scripted":
            del d["social"]
        if d["social_sha256"] is None:
            del d["social_sha256"]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunSpec:
        """The spec written by :meth:`to_dict`."""
        return cls(**{"social": "scripted", "social_sha256": None, **d, "rows": tuple(d["rows"])})

    def key(self) -> str:
        """The run's folder name: readable, and unique by a hash of the whole spec."""
        digest = hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()[:10]
        col = self.column.replace("/", "-")
        label = self.method if self.p0 is None else f"{self.method}-{self.p0.replace(':', '').replace(',', '_')}"
        return f"{col}__{label}__s{self.seed}__{digest}"


def _table1(seeds: range, budget: Budget, name: str) -> list[RunSpec]:
    common = dict(experiment="table1", column="t-intersection", scenario="t-intersection",
                  natural=SYNTHETIC_NATURAL, budget=name)
    out = []
    for s in seeds:
        out += [RunSpec(method="gep", rows=("GEP",), training="U(-1, 3)", seed=s, **common),
                RunSpec(method="gis", rows=("GIS",), training="U(-1, 3)", seed=s, **common),
                RunSpec(method="nep", rows=("NEP",), training="N(1.5, 0.5²)", seed=s, **common),
                RunSpec(method="ceis", rows=("CEIS k=1",), training="CE Gaussian", seed=s, iterations=1,
                        **common),
                RunSpec(method=SCRIPTED_REFERENCE, rows=("scripted-careful",), training="-", seed=s,
                        **common)]
    return out


def _table2(seeds: range, budget: Budget, name: str) -> list[RunSpec]:
    out = []
    for s in seeds:
        for sigma in (0.5, 0.75, 1.0):
            for mu in (-0.5, 0.5, 1.5, 2.5):
                out.append(RunSpec(experiment="table2", column="t-intersection", method="ceis",
                                   rows=(f"N({mu:g}, {sigma:g}²)",), training=f"N({mu:g}, {sigma:g}²)",
                                   scenario="t-intersection", seed=s, natural=SYNTHETIC_NATURAL,
                                   p0=f"normal:{mu:g},{sigma:g}", iterations=1, budget=name))
    return out


def _table3(seeds: range, budget: Budget, name: str, k: int = 3) -> list[RunSpec]:
    out = []
    for s in seeds:
        for site, scenario in SITES.items():
            common = dict(experiment="table3", column=f"{scenario}/{site}", scenario=scenario, seed=s,
                          natural=f"{site}:test", natural_train=f"{site}:train", natural_eval=f"{site}:eval",
                          budget=name)
            out += [RunSpec(method="gep", rows=("GEP",), training="U(-1, 3)", **common),
                    RunSpec(method="gis", rows=("GIS",), training="U(-1, 3)", **common),
                    RunSpec(method="nep", rows=("NEP",), training="KDE", **common),
                    RunSpec(method="ceis", rows=tuple(f"CEIS k={i}" for i in range(1, k + 1)),
                            training="CE mixture", iterations=k, **common),
                    RunSpec(method=SCRIPTED_REFERENCE, rows=("scripted-careful",), training="-", **common)]
    return out


def _iterations(seeds: range, budget: Budget, name: str, k: int = 10) -> list[RunSpec]:
    k = k if budget.max_rounds is None else min(k, budget.max_rounds)
    out = []
    for s in seeds:
        for site in ("heckstrasse", "neuweiler"):
            scenario = SITES[site]
            out.append(RunSpec(experiment="iterations", column=f"{scenario}/{site}", method="ceis",
                               rows=tuple(f"CEIS k={i}" for i in range(1, k + 1)), training="CE mixture",
                               scenario=scenario, seed=s, natural=f"{site}:test",
                               natural_train=f"{site}:train", natural_eval=f"{site}:eval",
                               iterations=k, budget=name))
    return out


#: Experiment name -> (what it is, spec builder).
EXPERIMENTS = {
    "table1": ("Table I: synthetic p_nat = N(1.5, 0.5²), T-intersection; GEP, GIS, NEP, CEIS k=1", _table1),
    "table2": ("Table II: Gaussian training distributions, CEIS-weighted, μ × σ ablation", _table2),
    "table3": ("Table III: naturalistic KDEs of four synthetic sites (train/eval/test recordings); "
               "GEP, GIS, NEP, CEIS k=1..3", _table3),
    "iterations": ("CEIS over k = 1..10 at Heckstraße (T-intersection) and Neuweiler (roundabout)",
                   _iterations),
}


def _social_sha256(social: str, scenario: str) -> str | None:
    """The content hash of the learned social policy ``social`` names for ``scenario`` (None: scripted)."""
    from isgmt_train.evaluation.policy_files import social_record

    return social_record(social, scenario).get("content_sha256")


def experiment_runs(name: str, seeds: int, budget: Budget, budget_name: str,
                    sites: list[str] | None = None, social: str = "default") -> list[RunSpec]:
    """Every run of experiment ``name`` for seeds ``0 .. seeds-1``.

    Parameters
    ----------
    name : str
        A key of :data:`EXPERIMENTS`.
    seeds : int
        Training seeds per method.
    budget : Budget
    budget_name : str
    sites : list of str, optional
        Table III / iterations: only the columns of these sites (keys of :data:`SITES`),
        e.g. while one site's data are being remade; a later run with every site reuses
        the finished runs. Default: all of the experiment's sites.
    social : str, default "default"
        Social traffic of every run (:attr:`RunSpec.social`); ``"scripted"`` gives the
        runs of the tables in ``results/`` (made before the learned default).

    Raises
    ------
    InputError
        An unknown experiment, fewer than one seed, or ``sites`` that the experiment does
        not have.
    """
    if name not in EXPERIMENTS:
        raise InputError(f"unknown experiment {name!r}; choose one of {', '.join(EXPERIMENTS)}")
    if not isinstance(seeds, int) or seeds < 1:
        raise InputError(f"--seeds must be an integer >= 1, got {seeds!r}")
    specs = EXPERIMENTS[name][1](range(seeds), budget, budget_name)
    sha = {sc: _social_sha256(str(social), sc) for sc in {s.scenario for s in specs}}  # one sidecar read each
    specs = [replace(s, social=str(social), social_sha256=sha[s.scenario]) for s in specs]
    if sites is None:
        return specs
    have = sorted({s.column.split("/", 1)[1] for s in specs if "/" in s.column})
    wanted = [str(x).strip().lower() for x in sites if str(x).strip()]
    unknown = [x for x in wanted if x not in have]
    if not have or unknown or not wanted:
        raise InputError(f"--sites {','.join(sites)}: {name} has "
                         f"{'the sites ' + ','.join(have) if have else 'no sites (it is synthetic)'}")
    return [s for s in specs if s.column.split("/", 1)[-1] in wanted]
