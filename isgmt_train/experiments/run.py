"""One run of an experiment: train (unless scripted), estimate, write ``result.json``.

A run's folder is ``<out>/runs/<spec.key()>``. It is built in the sibling folder
``.<key>.partial`` and renamed into place when ``result.json`` is complete, so a finished
run is a folder that exists, and an interrupted one leaves nothing a reader could mistake
for a result. A rerun of the experiment skips every run whose folder holds a
``result.json`` of the same spec (:func:`finished_result`), and continues an interrupted
one from its last training checkpoint (every :data:`CHECKPOINT_EVERY` PPO rollouts, and
after every CEIS round): a paper-budget run that outlasts a working session resumes.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import threading
import time
from pathlib import Path
from typing import Any

from isgmt_data._atomic import write_text_atomic
from isgmt_data.provenance import json_default, package_version
from isgmt_train.experiments.budgets import budget_named
from isgmt_train.experiments.specs import SCRIPTED_REFERENCE, RunSpec

__all__ = ["CHECKPOINT_EVERY", "METRICS", "WallClock", "finished_result", "row_metrics", "run_spec"]

#: PPO rollouts between training checkpoints of a run (part of the run: the same value
#: gives the same policy, resumed or not).
CHECKPOINT_EVERY = 50

#: Table metrics and the estimate fields they come from (SR is the complement estimate,
#: as in every report of a CE evaluation).
METRICS: dict[str, str] = {"SR": "success_complement", "CR": "collision", "TR": "timeout"}


def _resolve_density(name: str | None, data: dict[str, str]) -> str | None:
    """A spec's density: a ``site:split`` name from the data step, or a spec/path as given."""
    if name is None:
        return None
    return data.get(name, name)


def row_metrics(rates: dict[str, Any]) -> dict[str, dict[str, float | None]]:
    """Per metric: the estimate ``p``, its ``se``, the per-episode ``sd`` (the paper's ±), ``ci90``.

    Parameters
    ----------
    rates : dict
        Per estimate field (``success_complement``, ``collision``, ``timeout``): a dict with
        ``p``, ``se``, ``ci90`` and either ``sd`` or ``n`` (then ``sd = se·√n``, the same
        number: ``se = sd/√n``).
    """
    out = {}
    for metric, field in METRICS.items():
        r = rates[field]
        sd = r.get("sd")
        if sd is None and r.get("se") is not None and r.get("n"):
            sd = float(r["se"]) * math.sqrt(float(r["n"]))
        out[metric] = {"p": r["p"], "se": r["se"], "sd": sd, "ci90": list(r["ci90"])}
    return out


def _ceis_rows(doc: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for it in doc["iterations"]:
        est = it["estimate"]
        n = est["n_episodes"]
        rates = {"success_complement": {**est["rates"]["SR"], "n": n},
                 "collision": {**est["rates"]["CR"], "n": n},
                 "timeout": {**est["rates"]["TR"], "n": n}}
        rows.append({"k": it["k"], "metrics": row_metrics(rates), "n_episodes": n,
                     "proposal": it.get("proposal")})
    return rows


def _train_config(spec: RunSpec, data: dict[str, str], out_dir: Path) -> Any:
    from isgmt_train.ego.config import EgoTrainConfig

    b = budget_named(spec.budget)
    return EgoTrainConfig(
        scheme=spec.method, scenario=spec.scenario, seed=spec.seed, out_dir=str(out_dir),
        natural=_resolve_density(spec.natural, data),
        natural_train=_resolve_density(spec.natural_train, data),
        natural_eval=_resolve_density(spec.natural_eval, data), social=spec.social,
        timesteps=b.timesteps, iterations=spec.iterations, ce_episodes=b.ce_episodes,
        ce_final_episodes=b.episodes, ce_max_iter=b.ce_max_iter, check_episodes=b.check_episodes,
        **{**b.train, **spec.extra})


def _evaluate(ego: Any, spec: RunSpec, natural: str, out_dir: Path, **policy_object: Any) -> dict[str, Any]:
    from isgmt_train.evaluation.evaluate import evaluate_policy
    from isgmt_train.evaluation.report import write_report

    b = budget_named(spec.budget)
    report, ce = evaluate_policy(ego, natural, b.episodes, b.ce_episodes, spec.seed, max_iter=b.ce_max_iter,
                                 **policy_object)
    write_report(report, ce, out_dir)
    est = report["estimate"]
    rates = {f: est[f] for f in METRICS.values()}
    return {"k": None, "metrics": row_metrics(rates), "n_episodes": est["n_episodes"], "proposal": None}


def _check_social(spec: RunSpec) -> None:
    """Refuse a run whose learned social policy is not the one its spec was made with."""
    if spec.social_sha256 is None:
        return
    from isgmt_data.errors import InputError
    from isgmt_train.evaluation.policy_files import social_record

    now = social_record(spec.social, spec.scenario).get("content_sha256")
    if now != spec.social_sha256:
        raise InputError(f"run {spec.key()}: --social {spec.social} is now the policy {str(now)[:12]}, the run "
                         f"was made for {spec.social_sha256[:12]}; rerun the experiment (new runs get new keys)")


def _execute(spec: RunSpec, data: dict[str, str], work: Path) -> list[dict[str, Any]]:
    natural = _resolve_density(spec.natural, data)
    if spec.method == SCRIPTED_REFERENCE:
        from isgmt_train.evaluation.policy_files import resolve_social
        from isgmt_train.sim.config import SimConfig
        from isgmt_train.sim.scripted_ego import scripted_ego
        from isgmt_train.sim.vector_env import social_sim_options

        b = budget_named(spec.budget)
        # the dynamics of a learned social policy, as a trained ego's runs have them
        sim_options = social_sim_options(resolve_social(spec.social, spec.scenario))
        if "time_limit" in b.train:
            sim_options["time_limit"] = b.train["time_limit"]
        cfg = SimConfig.from_kwargs(scenario=spec.scenario, **sim_options)
        return [_evaluate(scripted_ego(spec.method, cfg), spec, natural, work, scenario=spec.scenario,
                          social=spec.social, sim_options=sim_options)]
    cfg = _train_config(spec, data, work)
    if spec.method == "ceis":
        from isgmt_train.ego.ceis import train_ceis

        train_ceis(cfg, p0=spec.p0, checkpoint_every=CHECKPOINT_EVERY, resume=True)
        return _ceis_rows(json.loads((work / "ceis.json").read_text(encoding="utf-8")))
    from isgmt_train.ego.train import train_ego

    policy = train_ego(cfg, checkpoint_every=CHECKPOINT_EVERY, resume=True)
    return [_evaluate(policy, spec, natural, work)]


class WallClock:
    """A run's wall time summed over the sessions it took, kept in ``work/wall_time.json``.

    A paper-budget run can be stopped and resumed; the time of a stopped attempt is
    otherwise lost with its process. A daemon thread rewrites the file (atomically) every
    ``interval_s`` seconds with the earlier attempts' total plus this one's elapsed time, so
    a killed attempt loses at most ``interval_s`` of it.

    Use as a context manager; :attr:`total_s`, :attr:`segment_s` and :attr:`segments` are
    the totals once it has exited.
    """

    FILE = "wall_time.json"

    def __init__(self, work: Path, interval_s: float = 30.0) -> None:
        self.path = Path(work) / self.FILE
        self.interval_s = float(interval_s)
        try:
            doc = json.loads(self.path.read_text(encoding="utf-8"))
            self.before_s, self.segments = float(doc["wall_time_s"]), int(doc["segments"])
        except (OSError, ValueError, KeyError, TypeError):
            self.before_s, self.segments = 0.0, 0
        self.segments += 1
        self.segment_s = 0.0
        self._stop = threading.Event()

    @property
    def total_s(self) -> float:
        """Wall time of every attempt so far [s]."""
        return self.before_s + self.segment_s

    def _write(self) -> None:
        self.segment_s = time.perf_counter() - self._t0
        write_text_atomic(self.path, json.dumps({"wall_time_s": round(self.total_s, 3),
                                                 "segments": self.segments}) + "\n")

    def _beat(self) -> None:
        while not self._stop.wait(self.interval_s):
            self._write()

    def __enter__(self) -> WallClock:
        self._t0 = time.perf_counter()
        self._write()
        self._thread = threading.Thread(target=self._beat, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self._write()


def finished_result(run_dir: Path, spec: RunSpec) -> dict[str, Any] | None:
    """The ``result.json`` of a finished run of ``spec`` in ``run_dir``, or None."""
    f = Path(run_dir) / "result.json"
    if not f.is_file():
        return None
    try:
        doc = json.loads(f.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if doc.get("spec") == spec.to_dict() else None


def run_spec(spec_dict: dict[str, Any], root: str, data: dict[str, str]) -> dict[str, Any]:
    """Run one spec under ``root/runs`` unless it is finished; return its result.

    A plain function of plain data, so that a process pool or Ray can call it.

    Parameters
    ----------
    spec_dict : dict
        :meth:`RunSpec.to_dict`.
    root : str
        The experiment's ``--out`` folder.
    data : dict
        Density names (``site:split``) to ``kde.pkl`` paths, from the data step.

    Returns
    -------
    dict
        The run's ``result.json``: the spec, one entry per row (metrics with ``p``, ``se``,
        ``sd`` and ``ci90``), the budget, the wall time [s].
    """
    import torch

    torch.set_num_threads(1)  # one process per core: intra-op threads only contend
    spec = RunSpec.from_dict(spec_dict)
    final = Path(root) / "runs" / spec.key()
    done = finished_result(final, spec)
    if done is not None:
        return done
    _check_social(spec)
    work = final.with_name(f".{final.name}.partial")  # kept when interrupted: training resumes from it
    work.mkdir(parents=True, exist_ok=True)
    with WallClock(work) as clock:
        rows = _execute(spec, data, work)
    # wall_time_s: every attempt's (a resumed run's sessions summed, to within the clock's beat)
    result = {"spec": spec.to_dict(), "rows": [{"row": r, **v} for r, v in zip(spec.rows, rows, strict=True)],
              "budget": budget_named(spec.budget).to_dict(), "package_version": package_version(),
              "wall_time_s": round(clock.total_s, 3), "wall_time_segments": clock.segments,
              "wall_time_last_segment_s": round(clock.segment_s, 3)}
    write_text_atomic(work / "result.json", json.dumps(result, indent=2, default=json_default) + "\n")
    if final.exists():  # an older, different spec's folder of the same key cannot exist (hash); a stale one can
        shutil.rmtree(final)
    os.replace(work, final)
    return result
