"""Synthetic recordings: layout, plausible and consistent columns, determinism, CLI."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from isgmt_data.synth import dataset_root, generate_dataset
from isgmt_data.synth.standins import standin_density

DUR = 60.0


def _digest(root):
    h = {}
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h[str(p.relative_to(root))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return h


@pytest.fixture(scope="module")
def heck(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "inD-dataset-v1.1"
    return generate_dataset(out, dataset="inD", location="heckstrasse", n_recordings=2, duration_s=DUR, seed=4)


def test_layout_and_ground_truth(heck):
    names = sorted(p.name for p in (heck / "data").iterdir())
    assert names == [
        f"{r}_{k}" for r in ("30", "31")
        for k in ("background.png", "recordingMeta.csv", "tracks.csv", "tracksMeta.csv")
    ]
    gt = heck / "groundtruth"
    assert {p.name for p in gt.iterdir()} == {"30_groundtruth.csv", "31_groundtruth.csv", "density.json", "README.md"}
    doc = json.loads((gt / "density.json").read_text())
    assert "stand-in" in doc["description"] and "NOT the real data" in doc["description"]
    assert doc["standin"] is True and doc["location"] == "heckstrasse" and doc["lambda"] > 0
    assert len(doc["x"]) == len(doc["density"]) and doc["x"][0] == -1.0 and doc["x"][-1] == 3.0
    np.testing.assert_allclose([doc["mean"], doc["std"], doc["mode"]], [0.69, 0.63, 0.60], atol=0.01)
    assert "not the real data" in (gt / "README.md").read_text()
    header = (gt / "30_groundtruth.csv").read_text().splitlines()[0]
    assert header == "trackId,beta,class,route"


def test_recordings_read_without_warnings_and_are_consistent(heck):
    from isgmt_data.ingest import TRACKS_COLUMNS, read_recording

    for rid in (30, 31):
        rec = read_recording(heck / "data", rid, cache=False)
        assert rec.warnings == ()
        m = rec.recording_meta
        assert (m["locationId"], m["frameRate"]) == (3, 25.0)
        assert m["orthoPxToMeter"] == pytest.approx(0.0081464)
        assert m["speedLimit"] == pytest.approx(50 / 3.6)
        assert (m["xUtmOrigin"], m["yUtmOrigin"]) == pytest.approx((300127.0, 5629091.0))
        assert m["duration"] == pytest.approx(DUR, abs=0.1)
        assert list(rec.tracks.column_names[: len(TRACKS_COLUMNS)]) == list(TRACKS_COLUMNS)
        cls = rec.meta_column("class").astype(str)
        assert m["numTracks"] == len(cls)
        assert m["numVRUs"] == np.isin(cls, ["pedestrian", "bicycle"]).sum()
        assert rec.background is not None and rec.background.shape[2] == 3

        col = rec.column
        hd = col("heading")
        assert hd.min() >= 0.0 and hd.max() < 360.0
        vx, vy = col("xVelocity"), col("yVelocity")
        speed = np.hypot(vx, vy)
        moving = speed > 1.0
        # heading is the direction of travel
        ang = np.rad2deg(np.arctan2(vy, vx)) % 360.0
        dang = np.abs((ang - hd + 180.0) % 360.0 - 180.0)
        assert np.percentile(dang[moving], 99) < 0.01
        # lon/lat components are the x/y ones rotated into the heading frame
        h = np.deg2rad(hd)
        np.testing.assert_allclose(col("lonVelocity"), vx * np.cos(h) + vy * np.sin(h), atol=2e-4)
        np.testing.assert_allclose(col("latVelocity"), -vx * np.sin(h) + vy * np.cos(h), atol=2e-4)
        ax, ay = col("xAcceleration"), col("yAcceleration")
        np.testing.assert_allclose(col("lonAcceleration"), ax * np.cos(h) + ay * np.sin(h), atol=2e-4)
        np.testing.assert_allclose(col("latAcceleration"), -ax * np.sin(h) + ay * np.cos(h), atol=2e-4)
        # velocities are the derivative of the positions (central differences inside tracks)
        off = rec.track_offsets
        x, y = col("xCenter"), col("yCenter")
        inner = np.ones(len(x), bool)
        inner[off[:-1]] = False
        inner[np.maximum(off[1:] - 1, 0)] = False
        i = np.nonzero(inner)[0]
        dx = (x[i + 1] - x[i - 1]) * 12.5
        dy = (y[i + 1] - y[i - 1]) * 12.5
        err = np.hypot(dx - vx[i], dy - vy[i])
        assert np.percentile(err, 99) < 0.25 and np.median(err) < 0.01
        # plausible magnitudes; VRUs have zero size; trackLifetime counts frames
        assert speed.max() < 50 / 3.6 + 0.01 and np.abs(col("lonAcceleration")).max() <= 8.0 + 1e-6
        vru = np.isin(cls, ["pedestrian", "bicycle"])
        assert np.all(rec.meta_column("width")[vru] == 0) and np.all(rec.meta_column("length")[vru] == 0)
        assert np.all(rec.meta_column("length")[~vru] >= 4.0)
        life = col("trackLifetime")
        assert np.all(life[off[:-1][np.diff(off) > 0]] == 0)


def test_every_class_and_parked_cars_are_there(heck):
    from isgmt_data.ingest import read_recording
    from isgmt_data.irl.features import select_vehicles

    rec = read_recording(heck / "data", 30, cache=False)
    cls = rec.meta_column("class").astype(str)
    assert {"car", "pedestrian"} <= set(cls.tolist())
    nf = rec.meta_column("numFrames")
    parked = nf == int(DUR * 25)
    assert parked.sum() >= 3  # present the whole recording, not moving
    sel = select_vehicles(rec)
    assert not sel[parked].any() and sel.sum() > 10
    gt = np.genfromtxt(heck / "groundtruth" / "30_groundtruth.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
    assert set(gt["class"].tolist()) <= {"car", "truck_bus"}
    assert np.all((gt["beta"] >= -1) & (gt["beta"] <= 3))
    ids = rec.meta_column("trackId")
    assert np.isin(gt["trackId"], ids).all()


def test_same_seed_same_bytes_other_seed_other_data(tmp_path):
    a = generate_dataset(tmp_path / "a", n_recordings=1, duration_s=40.0, seed=9)
    b = generate_dataset(tmp_path / "b", n_recordings=1, duration_s=40.0, seed=9)
    c = generate_dataset(tmp_path / "c", n_recordings=1, duration_s=40.0, seed=10)
    assert _digest(a) == _digest(b)
    assert _digest(a)["data/30_tracks.csv"] != _digest(c)["data/30_tracks.csv"]


def test_root_naming_and_roundabout(tmp_path):
    parent = tmp_path / "parent"
    parent.mkdir()
    (parent / "something.txt").write_text("x")
    assert dataset_root(parent, "rounD") == parent / "rounD-dataset-v1.1"
    assert dataset_root(tmp_path / "new", "inD") == tmp_path / "new"
    root = generate_dataset(parent, dataset="rounD", location="Neuweiler", n_recordings=1, duration_s=40.0, seed=1)
    assert root.name == "rounD-dataset-v1.1"
    assert (root / "data" / "02_tracks.csv").exists()
    doc = json.loads((root / "groundtruth" / "density.json").read_text())
    assert doc["published_summaries"] is False  # chosen, and the file says so
    assert "nothing published" in doc["description"]


@pytest.mark.parametrize(("dataset", "location", "rid"), [("rounD", "kackertstrasse", 0), ("inD", "bendplatz", 7)])
def test_sites_without_a_published_position_write_empty_position_columns(tmp_path, dataset, location, rid):
    # the reference gives no UTM origin for these: synth crashed (no lat/lon) and now
    # leaves the columns empty instead of making a position up
    from isgmt_data.ingest import read_recording

    root = generate_dataset(tmp_path, dataset=dataset, location=location, n_recordings=1, duration_s=30.0, seed=0)
    rec = read_recording(root / "data", rid, cache=False)
    assert rec.warnings == ()
    m = rec.recording_meta
    assert all(np.isnan(m[k]) for k in ("latLocation", "lonLocation", "xUtmOrigin", "yUtmOrigin"))
    assert m["locationId"] == 1  # Kackertstraße in rounD, Bendplatz in inD


def test_bad_input_is_refused(tmp_path):
    from isgmt_data.errors import InputError

    with pytest.raises(InputError, match="recording ids"):
        generate_dataset(tmp_path / "x", location="heckstrasse", n_recordings=4, duration_s=40.0)
    with pytest.raises(InputError):
        generate_dataset(tmp_path / "x", location="nowhere", duration_s=40.0)
    with pytest.raises(InputError):
        generate_dataset(tmp_path / "x", duration_s=5.0)
    with pytest.raises(InputError):
        generate_dataset(tmp_path / "x", duration_s=40.0, lam=-1.0)


@pytest.mark.parametrize("loc", ["heckstrasse", "aseag", "neuweiler", "thiergarten"])
def test_standins_match_their_summaries(loc):
    d = standin_density(loc)
    np.testing.assert_allclose([d.mean, d.std, d.mode], d.target, atol=0.02)
    assert d.x[0] == -1.0 and d.x[-1] == 3.0
    assert np.trapezoid(d.density, d.x) == pytest.approx(1.0)
    s = d.sample(np.random.default_rng(0), 20000)
    assert abs(s.mean() - d.mean) < 0.03 and s.min() >= -1.0 and s.max() <= 3.0
    assert "NOT the real data" in d.description


def test_cli(tmp_path, capsys):
    from isgmt_data.cli import run

    code = run(["synth", "--out", str(tmp_path / "inD-dataset-v1.1"), "--duration", "40", "--seed", "3"])
    assert code == 0
    out = capsys.readouterr().out
    assert "stand-in" in out and (tmp_path / "inD-dataset-v1.1" / "data" / "30_tracks.csv").exists()
    assert run(["synth", "--out", str(tmp_path / "y"), "--location", "atlantis"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "isgmt-data: error:" in err
    assert run(["synth", "--out", str(tmp_path / "y"), "--recordings", "0"]) == 2
    assert run(["synth", "--help"]) == 0


def test_cli_arrival_rate(tmp_path, capsys):
    """--arrival-rate reaches the traffic (fewer vehicles at a lower rate); a bad one is refused."""
    from isgmt_data.cli import run

    counts = {}
    for rate in ("0.02", "0.3"):
        root = tmp_path / rate / "inD-dataset-v1.1"
        assert run(["synth", "--out", str(root), "--duration", "60", "--seed", "3", "--arrival-rate", rate]) == 0
        counts[rate] = len((root / "data" / "30_tracksMeta.csv").read_text().splitlines()) - 1
    assert counts["0.02"] < counts["0.3"] / 3, counts
    capsys.readouterr()
    for bad in ("0", "-0.1", "inf"):
        assert run(["synth", "--out", str(tmp_path / "bad"), "--arrival-rate", bad]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--arrival-rate" in err
    assert not (tmp_path / "bad").exists()


def _decision_gaps(traffic):
    """Steps between consecutive decisions of each vehicle, and which ones were slow."""
    d = traffic.decisions
    order = np.lexsort((d["step"], d["vehicle"]))
    veh, step = d["vehicle"][order], d["step"][order]
    same = veh[1:] == veh[:-1]
    return np.diff(step)[same]


def test_drivers_decide_again_after_their_commit_steps():
    from dataclasses import replace

    from isgmt_data.irl.features import FeatureConfig
    from isgmt_data.scenes import get_scene
    from isgmt_data.synth.traffic import TrafficConfig, simulate_traffic

    scene = get_scene("heckstrasse")
    base = simulate_traffic(scene, duration_s=DUR, seed=3)
    M = TrafficConfig().features.candidates.commit
    assert M == 2 and (_decision_gaps(base) == M).all()  # default: every 0.2 s
    # twins are never chosen
    d = base.decisions
    assert d["valid"][np.arange(len(d["choice"])), d["choice"]].all()
    assert (~d["valid"]).any()
    fc = FeatureConfig()
    whole = TrafficConfig(features=replace(fc, candidates=replace(fc.candidates, commit_steps=None)))
    slow = simulate_traffic(scene, duration_s=DUR, seed=3, config=whole)
    H = fc.candidates.horizon_steps
    assert (_decision_gaps(slow) == H).all()  # None: the whole horizon
    assert len(base.decisions["step"]) > 5 * len(slow.decisions["step"])
    odd = TrafficConfig(features=replace(fc, candidates=replace(fc.candidates, commit_steps=3)))
    with pytest.raises(ValueError, match="commit_steps"):
        simulate_traffic(scene, duration_s=DUR, seed=3, config=odd)


def test_progress_adds_up_to_the_simulated_time(tmp_path):
    seen = []
    generate_dataset(tmp_path / "p", n_recordings=2, duration_s=33.0, seed=2, progress=seen.append)
    # fractions of a recording every 5 s, the remainder at its end: 6 + 1 calls each
    assert len(seen) == 2 * 7
    assert sum(seen) == pytest.approx(2.0)
    assert max(seen) == pytest.approx(5.0 / 33.0)


@pytest.mark.parametrize("location", ["heckstrasse", "neuweiler"])
def test_parked_cars_never_overlap(location):
    # routes of one entry share their approach's strip; before the fix two parked cars
    # drawn on such routes overlapped in ~20-35 % of recordings (64 / 109 pairs in 300)
    from itertools import combinations

    from isgmt_data.scenes.boxes import boxes_overlap
    from isgmt_data.scenes.locations import get_scene
    from isgmt_data.synth.recording import PARKING_GAP, vru_and_parked

    scene = get_scene(location)
    shared = 0
    for seed in range(150):
        groups = vru_and_parked(scene, np.random.default_rng(seed), 25 * 20, ped_rate=0, bike_rate=0)
        (p,) = [g for g in groups if g["class"][0] == "car"]
        f = p["frame"] == 0
        xy, h, ln, w = np.c_[p["x"][f], p["y"][f]], p["heading"][f], p["length"], p["width"]
        assert 1 <= len(ln) <= 3
        for i, j in combinations(range(len(ln)), 2):
            a, b = slice(i, i + 1), slice(j, j + 1)
            assert not boxes_overlap(xy[a], h[a], ln[a], w[a], xy[b], h[b], ln[b], w[b],
                                     margin=0.5 * PARKING_GAP - 1e-6)[0], (seed, i, j)
            shared += bool(np.linalg.norm(xy[i] - xy[j]) < 0.5 * (ln[i] + ln[j]) + 3.0)
    assert shared > 0  # some seeds do put two cars on one strip, bumper to bumper
