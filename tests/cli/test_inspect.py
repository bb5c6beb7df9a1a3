"""``isgmt-data inspect`` on writer output, hand-written files, bad folders and kde.pkl."""

from __future__ import annotations

import json
import sys

import pytest

from isgmt_data.cli import run
from isgmt_data.ingest import write_recording
from isgmt_data.synth.random_tracks import random_recording

HAND_META = (
    "recordingId,locationId,frameRate,speedLimit,weekday,startTime,duration,numTracks,"
    "numVehicles,numVRUs,latLocation,lonLocation,xUtmOrigin,yUtmOrigin,orthoPxToMeter\n"
    "2,0,25,13.88889,Friday,14,0.12,2,1,1,50.89,6.06,301221.0,5641501.0,0.0101\n"
)
HAND_TRACKS_META = (
    "recordingId,trackId,initialFrame,finalFrame,numFrames,width,length,class\n"
    "2,0,0,2,3,1.9,4.6,car\n"
    "2,1,0,1,2,0,0,pedestrian\n"
)
HAND_TRACKS = (
    "recordingId,trackId,frame,trackLifetime,xCenter,yCenter,heading,width,length,xVelocity,"
    "yVelocity,xAcceleration,yAcceleration,lonVelocity,latVelocity,lonAcceleration,latAcceleration\n"
    "2,0,0,0,80.0,-46.0,0.0,1.9,4.6,6.0,0.0,0,0,6.0,0,0,0\n"
    "2,0,1,1,80.24,-46.0,0.0,1.9,4.6,6.0,0.0,0,0,6.0,0,0,0\n"
    "2,0,2,2,80.48,-46.0,0.0,1.9,4.6,6.0,0.0,0,0,6.0,0,0,0\n"
    "2,1,0,0,70.0,-40.0,90.0,0,0,0.0,1.0,0,0,1.0,0,0,0\n"
    "2,1,1,1,70.0,-39.96,90.0,0,0,0.0,1.0,0,0,1.0,0,0,0\n"
)


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("ISGMT_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))


@pytest.fixture
def ind_root(tmp_path):
    root = tmp_path / "inD-dataset-v1.1"
    for rid in (30, 31):
        rec = random_recording(25, 80, recording_id=rid, location_id=3, seed=rid, background=True)
        write_recording(root / "data", rec)
    return root


def test_table_on_writer_output(ind_root, capsys):
    assert run(["inspect", str(ind_root)]) == 0
    out = capsys.readouterr().out
    assert "inD v1.1" in out and "Heckstraße (3)" in out
    assert out.count("│  30 │") == 1 and "│  31 │" in out
    assert "2 recording(s)" in out


def test_json_on_writer_output(ind_root, capsys):
    assert run(["inspect", str(ind_root / "data"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["dataset"] == "inD" and doc["version"] == "1.1"
    recs = doc["recordings"]
    assert [r["recordingId"] for r in recs] == [30, 31]
    for r in recs:
        assert r["locationId"] == 3 and r["location"] == "Heckstraße"
        assert r["numTracks"] == 25 and sum(r["classes"].values()) == 25
        assert r["duration"] > 0 and r["warnings"] == []
        assert 0 < r["movingVehicles"] <= r["vehicles"]


def test_hand_written_recording_file(tmp_path, capsys, monkeypatch):
    d = tmp_path / "rounD-dataset-v1.0" / "data"
    d.mkdir(parents=True)
    (d / "02_recordingMeta.csv").write_text(HAND_META)
    (d / "02_tracksMeta.csv").write_text(HAND_TRACKS_META)
    (d / "02_tracks.csv").write_text(HAND_TRACKS)
    assert run(["inspect", str(d / "02_tracksMeta.csv"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    (r,) = doc["recordings"]
    assert r["location"] == "Neuweiler" and r["classes"] == {"car": 1, "pedestrian": 1}
    assert r["movingVehicles"] == 1 and r["frames"] == 3
    assert r["warnings"] == ["no background image (02_background.png)"]
    monkeypatch.setenv("ISGMT_DATA_ROOT", str(d.parent))
    assert run(["inspect"]) == 0
    out = capsys.readouterr().out
    assert "Neuweiler (0)" in out and "warning: 02: no background image" in out


def test_bad_folder_one_line_exit_2(tmp_path, capsys, monkeypatch):
    (tmp_path / "nothing").mkdir()
    assert run(["inspect", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err
    assert (
        err.count("\n") == 1
        and err.startswith("isgmt-data: error:")
        and "no levelX recordings" in err
    )
    assert run(["inspect", str(tmp_path / "missing")]) == 2
    monkeypatch.delenv("ISGMT_DATA_ROOT", raising=False)
    assert run(["inspect"]) == 2
    assert "ISGMT_DATA_ROOT" in capsys.readouterr().err


def test_broken_recording_reported_exit_2(ind_root, capsys):
    p = ind_root / "data" / "31_tracks.csv"
    p.write_bytes(p.read_bytes()[:-25])  # cut the last line
    assert run(["inspect", str(ind_root), "--json"]) == 2
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert [r["recordingId"] for r in doc["recordings"]] == [30]
    assert "truncated" in doc["errors"][0]["error"]
    assert captured.err.count("\n") == 1 and "31_tracks.csv" in captured.err


def test_pkl_delegates_to_density_artifact(tmp_path, capsys, monkeypatch):
    import isgmt_data.density.artifact as art

    monkeypatch.setattr(art, "summarize", lambda p: {"path": str(p), "n": 3})
    monkeypatch.setattr(art, "format_summary", lambda d: f"summary of {d['path']}")
    assert run(["inspect", str(tmp_path / "kde.pkl"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"path": str(tmp_path / "kde.pkl"), "n": 3}
    assert run(["inspect", str(tmp_path / "kde.pkl")]) == 0
    assert capsys.readouterr().out.strip() == f"summary of {tmp_path / 'kde.pkl'}"
    monkeypatch.setitem(sys.modules, "isgmt_data.density.artifact", None)
    assert run(["inspect", str(tmp_path / "kde.pkl")]) == 2
    assert "isgmt_data.density.artifact" in capsys.readouterr().err
