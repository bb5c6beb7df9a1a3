"""``isgmt-data extract``: summary, output file, one-line errors, the cached sample dataset."""

from __future__ import annotations

import os

import pyarrow.parquet as pq
import pytest

import isgmt_data.synth
from isgmt_data.cli import run
from isgmt_data.ingest import write_recording
from isgmt_data.ingest.sample import random_recording


def _write_tiny(root, seed=0):
    for rid in (30, 31):
        rec = random_recording(n_tracks=10, mean_frames=150, recording_id=rid, location_id=3, seed=seed + rid)
        write_recording(root / "data", rec)
    return root


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return _write_tiny(tmp_path_factory.mktemp("cli") / "inD-dataset-v1.1")


@pytest.fixture(autouse=True)
def _isolated(monkeypatch, tmp_path):
    monkeypatch.delenv("ISGMT_DATA_ROOT", raising=False)
    monkeypatch.setenv("ISGMT_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)


def test_extract_writes_table_and_prints_summary(root, tmp_path, capsys):
    assert run(["extract", "--dataset", "ind", "--location", "Heckstraße", "--root", str(root)]) == 0
    out = capsys.readouterr().out
    path = tmp_path / "betas.parquet"  # default output in the working directory
    assert path.is_file()
    table = pq.read_table(path).to_pandas()
    n_id = int(table["identifiable"].sum())
    assert f"{len(table)} vehicles, {n_id} identifiable" in out and "λ̂ = " in out
    if n_id:
        mean = table.loc[table["identifiable"], "beta"].mean()
        assert f"β̂ mean {mean:.3f}" in out
    else:
        assert "no identifiable β" in out
    assert f"wrote {path.name}" in out


def test_extract_options(root, tmp_path, capsys):
    out_path = tmp_path / "o" / "b.parquet"
    argv = ["extract", "--root", str(root), "--recordings", "31", "--lambda", "2.5", "--out", str(out_path)]
    assert run(argv) == 0
    assert "λ = 2.5 (given)" in capsys.readouterr().out
    assert set(pq.read_table(out_path).column("recordingId").to_pylist()) == {31}


def test_env_root(root, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ISGMT_DATA_ROOT", str(root))
    assert run(["extract", "--recordings", "30", "--lambda", "1"]) == 0
    assert "synthetic sample" not in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--location", "nowhere"], "unknown inD location 'nowhere'"),
        (["--location", "bendplatz"], "no inD recordings of bendplatz"),
        (["--recordings", "3x"], "--recordings must be comma-separated"),
        (["--recordings", "33"], "not heckstrasse recordings here"),
        (["--lambda", "-1"], "--lambda must be > 0"),
        (["--dataset", "foo"], "foo"),
    ],
)
def test_bad_input_is_one_line_exit_2(root, argv, needle, capsys):
    assert run(["extract", "--root", str(root), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("isgmt-data: error:") and needle in err
    assert "\n" not in err and "Traceback" not in err


def test_missing_root_is_exit_2(tmp_path, capsys):
    assert run(["extract", "--root", str(tmp_path / "nope")]) == 2
    assert "nope" in capsys.readouterr().err


def test_sample_dataset_generated_once_into_the_cache(tmp_path, monkeypatch, capsys):
    calls = []

    def fake_generate(out_root, *, dataset, location, n_recordings, duration_s, seed, lam=None):
        calls.append((dataset, location, seed))
        return _write_tiny(out_root, seed=seed)

    monkeypatch.setattr(isgmt_data.synth, "generate_dataset", fake_generate, raising=False)
    assert run(["extract", "--lambda", "1"]) == 0
    err = capsys.readouterr().err
    sample = tmp_path / "cache" / "sample" / "inD-dataset-v1.1-heckstrasse"
    lines = [ln for ln in err.splitlines() if "synthetic sample" in ln]
    assert len(lines) == 1 and "generated" in lines[0] and str(sample) in lines[0]
    assert (sample / "data" / "30_tracks.csv").is_file()
    assert calls == [("inD", "heckstrasse", 0)]
    assert run(["extract", "--lambda", "1", "--out", "b2.parquet"]) == 0
    assert calls == [("inD", "heckstrasse", 0)]  # reused, not generated again
    assert "using the synthetic sample" in capsys.readouterr().err
    assert [p.name for p in sample.parent.iterdir()] == [sample.name]  # no temp folders left


def test_crash_during_sample_generation_leaves_nothing(tmp_path, monkeypatch, capsys):
    def crashing(out_root, **kw):
        _write_tiny(out_root)
        os.remove(out_root / "data" / "31_tracks.csv")
        raise RuntimeError("killed")

    monkeypatch.setattr(isgmt_data.synth, "generate_dataset", crashing, raising=False)
    with pytest.raises(RuntimeError):
        run(["extract", "--lambda", "1"])
    sample_dir = tmp_path / "cache" / "sample"
    assert list(sample_dir.iterdir()) == []
    assert not (tmp_path / "betas.parquet").exists()
