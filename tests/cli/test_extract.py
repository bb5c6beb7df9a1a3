"""``isgmt-data extract``: summary, output file, one-line errors, the cached sample dataset."""

from __future__ import annotations

import os
import shutil

import pyarrow.parquet as pq
import pytest

import isgmt_data.synth
import isgmt_data.synth.sample
from isgmt_data.cli import run


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    """Synthetic heckstrasse recordings 30, 31 of 60 s each."""
    return isgmt_data.synth.generate_dataset(
        tmp_path_factory.mktemp("cli") / "inD-dataset-v1.1",
        dataset="inD", location="heckstrasse", n_recordings=2, duration_s=60.0, seed=2,
    )


def _copy_of(root):
    """A stand-in for the generator: writes a copy of the fixture dataset."""

    def fake_generate(out_root, *, dataset, location, n_recordings, duration_s, seed, lam=None,
                      progress=None):
        shutil.copytree(root, out_root)
        calls.append((dataset, location, seed))
        for _ in range(n_recordings):
            if progress is not None:
                progress(1)
        return out_root

    calls: list = []
    return fake_generate, calls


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


def test_sample_dataset_generated_once_into_the_cache(root, tmp_path, monkeypatch, capsys):
    # The real generator is exercised by the root fixture; here the copy makes the test fast.
    fake_generate, calls = _copy_of(root)
    monkeypatch.setattr(isgmt_data.synth.sample, "generate_dataset", fake_generate)
    assert run(["extract", "--lambda", "1"]) == 0
    err = capsys.readouterr().err
    sample = tmp_path / "cache" / "sample" / "inD-dataset-v1.1-heckstrasse"
    lines = [ln for ln in err.splitlines() if "synthetic sample" in ln]
    assert len(lines) == 1 and "generating" in lines[0] and str(sample) in lines[0]
    assert (sample / "data" / "30_tracks.csv").is_file()
    assert calls == [("inD", "heckstrasse", 0)]
    assert run(["extract", "--lambda", "1", "--out", "b2.parquet"]) == 0
    assert calls == [("inD", "heckstrasse", 0)]  # reused, not generated again
    assert "using the synthetic sample" in capsys.readouterr().err
    assert [p.name for p in sample.parent.iterdir()] == [sample.name]  # no temp folders left


def test_sample_generation_reports_progress(root, tmp_path, monkeypatch):
    """The ~18 s sample generation drives a bar: (done, total) per recording, from 0."""
    fake_generate, _calls = _copy_of(root)
    monkeypatch.setattr(isgmt_data.synth.sample, "generate_dataset", fake_generate)
    seen = []
    isgmt_data.synth.sample.sample_root("inD", "heckstrasse", cache_dir=tmp_path / "c",
                                        progress=lambda done, total: seen.append((done, total)))
    n = isgmt_data.synth.sample.SAMPLE_PARAMS["n_recordings"]
    assert seen == [(k, n) for k in range(n + 1)]


def test_crash_during_sample_generation_leaves_nothing(root, tmp_path, monkeypatch, capsys):
    def crashing(out_root, **kw):
        shutil.copytree(root, out_root)
        os.remove(out_root / "data" / "31_tracks.csv")
        raise RuntimeError("killed")

    monkeypatch.setattr(isgmt_data.synth.sample, "generate_dataset", crashing)
    with pytest.raises(RuntimeError):
        run(["extract", "--lambda", "1"])
    sample_dir = tmp_path / "cache" / "sample"
    assert list(sample_dir.iterdir()) == []
    assert not (tmp_path / "betas.parquet").exists()
