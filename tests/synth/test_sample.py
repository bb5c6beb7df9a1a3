"""The cached synthetic sample dataset: generated once, atomically, again when its stamp changes."""

from __future__ import annotations

from isgmt_data.synth import sample


def test_sample_root_generates_once_and_regenerates_when_stale(tmp_path, monkeypatch):
    monkeypatch.setitem(sample.SAMPLE_PARAMS, "duration_s", 40.0)  # small, real generator
    announced = []
    target, made = sample.sample_root("ind", "Heckstraße", cache_dir=tmp_path, announce=announced.append)
    assert made and announced == [target]
    assert target == tmp_path / "sample" / "inD-dataset-v1.1-heckstrasse"
    assert (target / "data" / "30_tracks.csv").is_file() and (target / "groundtruth").is_dir()
    first = (target / "data" / "30_tracks.csv").read_bytes()
    assert sample.sample_root("inD", "heckstrasse", cache_dir=tmp_path) == (target, False)
    monkeypatch.setitem(sample.SAMPLE_PARAMS, "seed", 1)
    assert sample.sample_root("inD", "heckstrasse", cache_dir=tmp_path) == (target, True)
    assert (target / "data" / "30_tracks.csv").read_bytes() != first
    assert [p.name for p in (tmp_path / "sample").iterdir()] == [target.name]
