"""Experiment specs and tables: what runs, and how the cells are computed (no training here)."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest
from scipy import stats

from isgmt_data.errors import InputError
from isgmt_train.experiments import (
    BUDGETS,
    RunSpec,
    budget_named,
    experiment_runs,
    row_metrics,
    table_csv,
    table_markdown,
    table_rows,
)


@pytest.mark.parametrize(("name", "per_seed"), [("table1", 5), ("table2", 12), ("table3", 20), ("iterations", 2)])
def test_every_experiment_has_its_runs(name, per_seed):
    specs = experiment_runs(name, 3, BUDGETS["paper"], "paper")
    assert len(specs) == 3 * per_seed
    keys = [s.key() for s in specs]
    assert len(set(keys)) == len(keys)  # one folder per run
    assert all(RunSpec.from_dict(s.to_dict()) == s for s in specs)
    assert {s.seed for s in specs} == {0, 1, 2}


def test_paper_budget_and_rounds():
    t3 = experiment_runs("table3", 1, BUDGETS["paper"], "paper")
    ceis = [s for s in t3 if s.method == "ceis"]
    assert {s.iterations for s in ceis} == {3} and ceis[0].rows == ("CEIS k=1", "CEIS k=2", "CEIS k=3")
    assert {s.column for s in t3} == {"t-intersection/heckstrasse", "t-intersection/aseag",
                                      "roundabout/neuweiler", "roundabout/thiergarten"}
    it_paper = experiment_runs("iterations", 1, BUDGETS["paper"], "paper")
    it_small = experiment_runs("iterations", 1, BUDGETS["small"], "small")
    assert {s.iterations for s in it_paper} == {10} and {s.iterations for s in it_small} == {2}
    assert BUDGETS["paper"].timesteps == 10_000_000 and BUDGETS["paper"].episodes == 5000
    t2 = experiment_runs("table2", 1, BUDGETS["paper"], "paper")
    assert {s.p0 for s in t2} == {f"normal:{m:g},{s:g}" for m in (-0.5, 0.5, 1.5, 2.5) for s in (0.5, 0.75, 1.0)}


def test_sites_select_columns_and_keep_the_run_keys():
    every = experiment_runs("table3", 2, BUDGETS["paper"], "paper")
    some = experiment_runs("table3", 2, BUDGETS["paper"], "paper", sites=["heckstrasse", "Neuweiler"])
    assert {s.column for s in some} == {"t-intersection/heckstrasse", "roundabout/neuweiler"}
    # the same runs as in the full experiment (same folders), so a later full run reuses them
    assert {s.key() for s in some} == {s.key() for s in every
                                       if s.column.endswith(("heckstrasse", "neuweiler"))}
    assert len(experiment_runs("iterations", 1, BUDGETS["paper"], "paper", sites=["neuweiler"])) == 1
    with pytest.raises(InputError, match="table3 has the sites aseag,heckstrasse,neuweiler,thiergarten"):
        experiment_runs("table3", 1, BUDGETS["paper"], "paper", sites=["kackertstrasse"])
    with pytest.raises(InputError, match="iterations has the sites heckstrasse,neuweiler"):
        experiment_runs("iterations", 1, BUDGETS["paper"], "paper", sites=["aseag"])
    with pytest.raises(InputError, match="no sites"):
        experiment_runs("table1", 1, BUDGETS["paper"], "paper", sites=["heckstrasse"])


def test_keys_are_stable_and_depend_on_every_field():
    a = experiment_runs("table1", 1, BUDGETS["small"], "small")[0]
    assert a.key() == RunSpec.from_dict(a.to_dict()).key()
    assert a.key() != RunSpec.from_dict({**a.to_dict(), "budget": "paper"}).key()
    assert a.key() != RunSpec.from_dict({**a.to_dict(), "seed": 7}).key()


def test_bad_names_are_refused():
    with pytest.raises(InputError, match="unknown experiment 'table9'"):
        experiment_runs("table9", 1, BUDGETS["small"], "small")
    with pytest.raises(InputError, match="--seeds must be an integer >= 1"):
        experiment_runs("table1", 0, BUDGETS["small"], "small")
    with pytest.raises(InputError, match="--budget huge"):
        budget_named("huge")


def _result(spec: RunSpec, p: dict[str, float], n: int = 400) -> dict:
    rates = {}
    for metric, field in (("SR", "success_complement"), ("CR", "collision"), ("TR", "timeout")):
        sd = math.sqrt(p[metric] * (1 - p[metric]))
        se = sd / math.sqrt(n)
        rates[field] = {"p": p[metric], "se": se, "n": n, "ci90": [p[metric] - 1.645 * se, p[metric] + 1.645 * se]}
    return {"spec": spec.to_dict(), "rows": [{"row": spec.rows[0], "metrics": row_metrics(rates)}],
            "wall_time_s": 1.0}


def test_cells_are_mean_std_and_t_interval_over_seeds():
    specs = experiment_runs("table1", 3, BUDGETS["small"], "small")
    gep = [s for s in specs if s.method == "gep"]
    srs = [0.70, 0.64, 0.61]
    results = [_result(s, {"SR": sr, "CR": 0.9 - sr, "TR": 0.1}) for s, sr in zip(gep, srs, strict=True)]
    rows = table_rows(results[::-1], [s.to_dict() for s in specs])  # input order does not matter
    sr = next(r for r in rows if r["metric"] == "SR")
    assert sr["row"] == "GEP" and sr["n_seeds"] == 3
    assert sr["mean"] == pytest.approx(np.mean(srs))
    assert sr["std_seeds"] == pytest.approx(np.std(srs, ddof=1))
    half = stats.t.ppf(0.95, 2) * np.std(srs, ddof=1) / math.sqrt(3)
    assert (sr["ci90_lo"], sr["ci90_hi"]) == pytest.approx((np.mean(srs) - half, np.mean(srs) + half))
    assert sr["pm"] == pytest.approx(np.mean([math.sqrt(p * (1 - p)) for p in srs]))  # sd = se·√n
    assert (sr["paper_mean"], sr["paper_pm"]) == (0.66, 0.47)
    assert [r["metric"] for r in rows] == ["SR", "CR", "TR"]


def test_one_seed_uses_the_runs_own_interval_and_csv_is_fixed_format():
    spec = experiment_runs("table1", 1, BUDGETS["small"], "small")[3]  # CEIS k=1
    res = _result(spec, {"SR": 0.8, "CR": 0.15, "TR": 0.05})
    rows = table_rows([res])
    cr = next(r for r in rows if r["metric"] == "CR")
    assert math.isnan(cr["std_seeds"])
    assert (cr["ci90_lo"], cr["ci90_hi"]) == tuple(res["rows"][0]["metrics"]["CR"]["ci90"])
    text = table_csv(rows)
    parsed = list(csv.DictReader(io.StringIO(text)))
    assert parsed[1]["row"] == "CEIS k=1" and parsed[1]["mean"] == "0.150000" and parsed[1]["std_seeds"] == ""
    assert parsed[1]["paper_mean"] == "0.110000"
    md = table_markdown(rows, "Table I")
    assert "| t-intersection | CEIS k=1 | CE Gaussian | 1 | 0.800 [" in md and "0.81 ± 0.39" in md


def test_social_is_part_of_the_key_and_scripted_keeps_the_committed_runs():
    """The learned default makes new runs; ``social="scripted"`` finds the committed tables' runs again."""
    from pathlib import Path

    learned = experiment_runs("table1", 5, BUDGETS["paper"], "paper")
    scripted = experiment_runs("table1", 5, BUDGETS["paper"], "paper", social="scripted")
    assert {s.social for s in learned} == {"default"} and {s.social for s in scripted} == {"scripted"}
    assert "social" not in scripted[0].to_dict() and learned[0].to_dict()["social"] == "default"
    from isgmt_train.evaluation.policy_files import resolve_social

    # the key names the policy by content: a new shipped default makes new runs
    assert {s.social_sha256 for s in learned} == {resolve_social("default", "t-intersection").content_sha256}
    assert "social_sha256" not in scripted[0].to_dict() and scripted[0].social_sha256 is None
    other = RunSpec.from_dict({**learned[0].to_dict(), "social_sha256": "0" * 64})
    assert other.key() != learned[0].key()
    assert not {s.key() for s in learned} & {s.key() for s in scripted}
    assert all(RunSpec.from_dict(s.to_dict()) == s for s in learned + scripted)
    committed = Path(__file__).resolve().parents[2] / "results" / "table1" / "runs"
    if committed.is_dir():  # results/ holds the paper-budget runs made with the scripted model
        assert {p.name for p in committed.iterdir() if p.is_dir()} == {s.key() for s in scripted}


def test_a_run_whose_social_policy_changed_is_refused(tmp_path):
    from isgmt_train.experiments.run import run_spec

    spec = experiment_runs("table1", 1, BUDGETS["small"], "small")[0]
    stale = RunSpec.from_dict({**spec.to_dict(), "social_sha256": "0" * 64})
    with pytest.raises(InputError, match="was made for 000000000000"):
        run_spec(stale.to_dict(), str(tmp_path), {})
    assert not (tmp_path / "runs").exists()  # refused before anything was written
