"""Experiments end to end at ``--budget small``: files, resume by skipping, Ray = local.

The small budget checks the plumbing (every run trains, estimates and lands in the
table), not the numbers: its egos train for 512 env steps on 5-s episodes.
"""

from __future__ import annotations

import csv
import io
import json
import shutil

import pytest

from isgmt_train.cli import run as cli
from isgmt_train.experiments import run_experiment


@pytest.fixture(scope="module")
def table1_local(tmp_path_factory):
    out = tmp_path_factory.mktemp("table1-local")
    seen = []
    summary = run_experiment("table1", out, seeds=2, budget="small", backend="local", workers=2,
                             on_run=lambda r, i, n: seen.append((i, n, bool(r.get("skipped")))))
    return out, summary, seen


def test_table1_writes_every_file_and_row(table1_local):
    out, summary, seen = table1_local
    assert [s[:2] for s in seen] == [(i, 10) for i in range(1, 11)] and not any(s[2] for s in seen)
    for f in ("table1.csv", "table1.md", "table1.png", "table1.json"):
        assert (out / f).stat().st_size > 0
    cells = list(csv.DictReader(io.StringIO((out / "table1.csv").read_text())))
    assert [c["row"] for c in cells] == [r for r in ("GEP", "GIS", "NEP", "CEIS k=1", "scripted-careful")
                                         for _ in range(3)]
    assert all(c["n_seeds"] == "2" for c in cells)
    assert {c["training"] for c in cells} == {"U(-1, 3)", "N(1.5, 0.5²)", "CE Gaussian", "-"}
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert len(runs) == 10 and not any(".partial" in r for r in runs)
    for r in runs:
        res = json.loads((out / "runs" / r / "result.json").read_text())
        assert res["spec"]["budget"] == "small" and res["wall_time_s"] > 0
    assert summary["run_wall_time_s"] > 0 and not any(r["skipped"] for r in summary["runs"])


def test_rerun_skips_finished_runs_and_gives_the_same_table(table1_local, tmp_path):
    out, _summary, _ = table1_local
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    csv_before = (copy / "table1.csv").read_bytes()
    # an interrupted run leaves its partial folder (checkpoint, maybe a policy) and no
    # result: it continues from there, the rest is reused
    victim = next((copy / "runs").glob("*__gep__s1__*"))  # trained, then evaluated
    assert (victim / "checkpoint.pt").is_file()
    (victim / "result.json").unlink()
    partial = victim.with_name(f".{victim.name}.partial")
    victim.rename(partial)
    # the stopped attempt's clock (what WallClock's beat leaves behind): its time is kept
    (partial / "wall_time.json").write_text(json.dumps({"wall_time_s": 1000.0, "segments": 1}))
    seen = []
    summary = run_experiment("table1", copy, seeds=2, budget="small", workers=1,
                             on_run=lambda r, i, n: seen.append(bool(r.get("skipped"))))
    assert sorted(seen) == [False] + [True] * 9
    assert sum(r["skipped"] for r in summary["runs"]) == 9
    assert (copy / "table1.csv").read_bytes() == csv_before  # the rerun run is deterministic
    res = json.loads((victim / "result.json").read_text())
    assert res["wall_time_segments"] == 2 and 0 < res["wall_time_last_segment_s"] < 1000
    assert res["wall_time_s"] == pytest.approx(1000.0 + res["wall_time_last_segment_s"], abs=2e-3)


def test_wall_clock_beats_so_a_killed_attempt_keeps_its_time(tmp_path):
    import time

    from isgmt_train.experiments.run import WallClock

    with WallClock(tmp_path, interval_s=0.05) as clock:
        time.sleep(0.3)
        mid = json.loads((tmp_path / "wall_time.json").read_text())  # what a kill now would leave
    assert mid["segments"] == 1 and 0.1 < mid["wall_time_s"] <= clock.total_s
    again = WallClock(tmp_path)
    assert again.segments == 2 and again.before_s == pytest.approx(clock.total_s, abs=1e-3)
    (tmp_path / "wall_time.json").write_text("{broken")
    assert WallClock(tmp_path).before_s == 0.0  # an unreadable clock starts afresh


def test_tables_only_tabulates_the_finished_runs_and_trains_nothing(table1_local, tmp_path):
    out, _summary, _ = table1_local
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    for victim in (copy / "runs").glob("*__s1__*"):  # seed 1 of every row not finished yet
        shutil.rmtree(victim)
    summary = run_experiment("table1", copy, seeds=2, budget="small", tables_only=True)
    assert summary["finished"] == "5/10" and all(r["skipped"] for r in summary["runs"])
    assert not any((copy / "runs").glob("*__s1__*"))  # nothing was trained
    cells = list(csv.DictReader(io.StringIO((copy / "table1.csv").read_text())))
    assert len(cells) == 15 and all(c["n_seeds"] == "1" for c in cells)
    # seed 0's cells are the full table's seed-0 results
    res = json.loads(next((copy / "runs").glob("*__gis__s0__*")).joinpath("result.json").read_text())
    sr = next(c for c in cells if c["row"] == "GIS" and c["metric"] == "SR")
    assert float(sr["mean"]) == pytest.approx(res["rows"][0]["metrics"]["SR"]["p"], abs=1e-6)
    empty = tmp_path / "empty"
    assert cli(["experiment", "table1", "--budget", "small", "--out", str(empty), "--tables-only"]) == 2


def test_ray_backend_gives_byte_identical_tables(table1_local, tmp_path):
    pytest.importorskip("ray")
    out, _summary, _ = table1_local
    run_experiment("table1", tmp_path / "ray", seeds=2, budget="small", backend="ray", workers=2)
    assert (tmp_path / "ray" / "table1.csv").read_bytes() == (out / "table1.csv").read_bytes()


@pytest.mark.parametrize(("argv", "message"), [
    (["experiment", "table9"], "unknown experiment 'table9'"),
    (["experiment", "table1", "--backend", "slurm"], "--backend slurm"),
    (["experiment", "table1", "--budget", "huge"], "--budget huge"),
    (["experiment", "table1", "--seeds", "0"], "--seeds must be an integer >= 1"),
    (["experiment", "table1", "--workers", "0"], "--workers must be >= 1"),
])
def test_bad_arguments_are_one_line_errors(argv, message, capsys, tmp_path):
    assert cli([*argv, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


#: Stand-in naturalistic densities for Table III / iterations at the small budget (the data
#: step itself is tested below on one site): train / eval / test differ a little, as
#: KDEs of disjoint recordings do.
_DENSITIES = {f"{site}:{part}": f"normal:{mu + shift:g},0.6"
              for site, mu in (("heckstrasse", 0.7), ("aseag", 1.6), ("neuweiler", 1.0), ("thiergarten", 1.2))
              for part, shift in (("train", 0.0), ("eval", 0.05), ("test", -0.05))}


@pytest.mark.parametrize(("name", "n_runs", "n_lines"), [
    ("table2", 12, 12 * 3),              # 12 Gaussians, one row each
    ("table3", 20, 4 * (3 + 3 + 1) * 3),  # 4 sites × (GEP, GIS, NEP + CEIS k=1..3 + scripted)
    ("iterations", 2, 2 * 2 * 3),         # 2 sites × K rounds (capped at 2 by the small budget)
])
def test_every_experiment_runs_at_the_small_budget(name, n_runs, n_lines, tmp_path):
    summary = run_experiment(name, tmp_path, seeds=1, budget="small", workers=2, data=_DENSITIES)
    assert len(summary["runs"]) == n_runs
    cells = list(csv.DictReader(io.StringIO((tmp_path / f"{name}.csv").read_text())))
    assert len(cells) == n_lines
    assert (tmp_path / f"{name}.png").stat().st_size > 0
    n_ceis_columns = {"table2": 12, "table3": 4, "iterations": 2}[name]  # seed 0's proposals per column
    assert len(list(tmp_path.glob(f"{name}-*-ceis.png"))) == n_ceis_columns
    if name == "table3":
        spec = json.loads(next((tmp_path / "runs").glob("*neuweiler__nep*/result.json")).read_text())["spec"]
        assert spec["scenario"] == "roundabout" and spec["natural_train"] == "neuweiler:train"
        side = json.loads(next((tmp_path / "runs").glob("*neuweiler__nep*/ego.json")).read_text())
        assert _DENSITIES["neuweiler:test"] in json.dumps(side)  # the spec's name resolved to its density


def test_missing_given_densities_are_named(tmp_path):
    from isgmt_data.errors import MissingInputError

    with pytest.raises(MissingInputError, match="kde-train.pkl not found"):
        run_experiment("table3", tmp_path / "out", seeds=1, budget="small", data=tmp_path / "none")


def test_data_step_synthesizes_extracts_and_splits_one_site(tmp_path):
    from isgmt_data.density import load_density
    from isgmt_train.experiments.naturalistic import prepare_site

    paths = prepare_site("heckstrasse", str(tmp_path), "small")
    assert sorted(paths) == ["heckstrasse:eval", "heckstrasse:test", "heckstrasse:train"]
    means = [float(load_density(p).mean()) for p in paths.values()]
    assert all(-1.0 < m < 3.0 for m in means)
    stamp = {p: (tmp_path / "data" / "heckstrasse" / "betas.parquet").stat().st_mtime_ns for p in paths}
    assert prepare_site("heckstrasse", str(tmp_path), "small") == paths  # made once, then reused
    assert stamp == {p: (tmp_path / "data" / "heckstrasse" / "betas.parquet").stat().st_mtime_ns for p in paths}


def test_sites_get_their_recording_ids_and_the_same_simulated_time():
    from isgmt_train.experiments.naturalistic import site_recordings

    assert site_recordings("heckstrasse", 6, 900.0) == (3, 1800.0, "recording")  # ids 30-32
    assert site_recordings("aseag", 6, 900.0) == (6, 900.0, "recording")  # ids 00-06
    assert site_recordings("heckstrasse", 3, 300.0) == (3, 300.0, "recording")
    # rounD's Thiergarten has one recording id: one recording as long, split into time blocks
    assert site_recordings("thiergarten", 6, 900.0) == (1, 5400.0, "time")
