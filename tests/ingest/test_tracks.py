"""Per-track helpers and filters on hand-built tracks with known motion."""

from __future__ import annotations

import numpy as np
import pytest

from isgmt_data.ingest import Recording
from isgmt_data.ingest import tracks as T

FPS = 25.0


def _track(tid, x, y, vx, vy, cls, init=0):
    n = len(x)
    heading = np.mod(np.degrees(np.arctan2(vy, vx)), 360.0)
    return {
        "trackId": np.full(n, tid),
        "frame": np.arange(init, init + n),
        "xCenter": x,
        "yCenter": y,
        "heading": heading,
        "width": np.zeros(n),
        "length": np.zeros(n),
        "xVelocity": vx,
        "yVelocity": vy,
        "xAcceleration": np.zeros(n),
        "yAcceleration": np.zeros(n),
        "lonVelocity": np.hypot(vx, vy),
        "latVelocity": np.zeros(n),
        "lonAcceleration": np.zeros(n),
        "latAcceleration": np.zeros(n),
    }, cls


@pytest.fixture
def rec():
    n = 500  # 20 s
    rng = np.random.default_rng(0)
    z = np.zeros(n)
    parts = []
    # 0: parked car with detection jitter (1 cm), present the whole time.
    jit = rng.normal(0, 0.01, (2, n))
    parts.append(_track(0, 10 + jit[0], -10 + jit[1], z + 0.02, z, "car"))
    # 1: car standing 16 s at a stop line, then leaving at 8 m/s for 4 s.
    v = np.where(np.arange(n) < 400, 0.0, 8.0)
    x = 20 + np.cumsum(v) / FPS
    parts.append(_track(1, x, z - 20, v, z, "car"))
    # 2: pedestrian walking 1.2 m/s north for 10 s.
    m = 250
    parts.append(
        _track(
            2,
            np.full(m, 5.0),
            -30 + 1.2 * np.arange(m) / FPS,
            np.zeros(m),
            np.full(m, 1.2),
            "pedestrian",
            init=100,
        )
    )
    # 3 and 4: truck and its trailer driving east at 10 m/s for 6 s.
    k = 150
    xs = 10 * np.arange(k) / FPS
    parts.append(_track(3, xs, np.full(k, -40.0), np.full(k, 10.0), np.zeros(k), "truck", init=50))
    parts.append(
        _track(4, xs - 8, np.full(k, -40.0), np.full(k, 10.0), np.zeros(k), "trailer", init=50)
    )
    tracks = {key: np.concatenate([p[0][key] for p in parts]) for key in parts[0][0]}
    tid = tracks["trackId"]
    starts = np.r_[0, np.flatnonzero(np.diff(tid)) + 1]
    counts = np.diff(np.r_[starts, len(tid)])
    init = tracks["frame"][starts]
    meta = {
        "trackId": np.arange(5),
        "initialFrame": init,
        "finalFrame": init + counts - 1,
        "numFrames": counts,
        "width": np.array([1.8, 1.8, 0.0, 2.5, 2.5]),
        "length": np.array([4.5, 4.5, 0.0, 7.0, 6.0]),
        "class": np.array([p[1] for p in parts], dtype=object),
    }
    rm = {
        "recordingId": 0,
        "locationId": 1,
        "frameRate": FPS,
        "speedLimit": 13.9,
        "weekday": "Monday",
        "startTime": 8,
        "latLocation": 0.0,
        "lonLocation": 0.0,
        "xUtmOrigin": 0.0,
        "yUtmOrigin": 0.0,
        "orthoPxToMeter": 0.01,
    }
    return Recording.from_columns(rm, meta, tracks)


def test_kinematics(rec):
    assert T.row_track_index(rec).tolist()[:1] == [0] and len(T.row_track_index(rec)) == rec.n_rows
    pl = T.path_length(rec)
    assert pl[1] == pytest.approx(8.0 * 100 / FPS, rel=1e-9)  # 100 steps at 8 m/s (from frame 399)
    assert pl[2] == pytest.approx(1.2 * 249 / FPS, rel=1e-9)
    assert pl[3] == pytest.approx(10 * 149 / FPS, rel=1e-9)
    np.testing.assert_allclose(T.duration(rec), [20, 20, 10, 6, 6])
    sp = T.speed(rec)
    assert sp.max() == pytest.approx(10.0)
    assert T.heading_rad(rec)[rec.track_offsets[2]] == pytest.approx(np.pi / 2)
    assert T.standing_time(rec)[1] == pytest.approx(16.0)
    assert T.moving_fraction(rec)[1] == pytest.approx(0.2)
    assert T.extent(rec)[3] == pytest.approx(10 * 149 / FPS)


def test_filters(rec):
    parked = T.parked_mask(rec)
    # The jittering parked car has a path length well above 0 (jitter adds up) but is
    # parked; the car that stood for 16 s and left is not.
    assert T.path_length(rec)[0] > 3.0
    assert parked.tolist() == [True, False, False, False, False]
    assert T.standing_mask(rec, min_standing_s=10).tolist() == [True, True, False, False, False]
    assert T.trailer_mask(rec).tolist() == [False, False, False, False, True]
    assert T.class_mask(rec, "pedestrian").tolist() == [False, False, True, False, False]
    assert T.min_duration_mask(rec, 8.0).tolist() == [True, True, True, False, False]
    assert T.select_tracks(rec).tolist() == [False, True, False, True, False]
    assert T.select_tracks(rec, min_duration_s=8).tolist() == [False, True, False, False, False]
    assert T.select_tracks(rec, classes=["car"], exclude_parked=False).tolist() == [
        True,
        True,
        False,
        False,
        False,
    ]
