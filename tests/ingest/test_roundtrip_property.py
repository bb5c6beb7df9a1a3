"""Property: any valid small recording survives write → read → write → read unchanged."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from isgmt_data.ingest import TRACKS_COLUMNS, Recording, read_recording, write_recording

FLOATS = [c for c, t in TRACKS_COLUMNS.items() if str(t) == "double"]


@st.composite
def recordings(draw):
    n_tracks = draw(st.integers(0, 5))
    lengths = draw(st.lists(st.integers(1, 8), min_size=n_tracks, max_size=n_tracks))
    inits = draw(st.lists(st.integers(0, 50), min_size=n_tracks, max_size=n_tracks))
    ids = np.array(
        sorted(draw(st.sets(st.integers(0, 999), min_size=n_tracks, max_size=n_tracks))),
        dtype=np.int64,
    )
    n = int(sum(lengths))
    off = np.r_[0, np.cumsum(lengths)].astype(np.int64)
    trk = np.repeat(np.arange(n_tracks), lengths)
    life = np.arange(n) - off[:-1][trk] if n else np.zeros(0, np.int64)
    tracks = {
        "trackId": ids[trk] if n else np.zeros(0, np.int64),
        "frame": np.asarray(inits, np.int64)[trk] + life if n else np.zeros(0, np.int64),
    }
    for c in FLOATS:
        # Values with 4 decimals (the writer's precision), incl. negatives and zero.
        q = draw(hnp.arrays(np.int64, n, elements=st.integers(-(10**8), 10**8)))
        tracks[c] = q / 1e4
    q = draw(hnp.arrays(np.int64, n, elements=st.integers(0, 360 * 10**4 - 1)))
    tracks["heading"] = q / 1e4  # [0, 360) deg
    if draw(st.booleans()):
        words = draw(st.lists(st.sampled_from(["a", "1;2", "x y", "-"]), min_size=n, max_size=n))
        tracks["laneletId"] = np.array(words, dtype=object) if n else np.array([], dtype=object)
    classes = draw(
        st.lists(
            st.sampled_from(["car", "pedestrian", "bicycle", "truck_bus"]),
            min_size=n_tracks,
            max_size=n_tracks,
        )
    )
    sizes = draw(hnp.arrays(np.int64, (2, n_tracks), elements=st.integers(0, 200000))) / 1e4
    meta = {
        "trackId": ids,
        "initialFrame": np.asarray(inits, np.int64),
        "finalFrame": np.asarray(inits, np.int64) + np.asarray(lengths, np.int64) - 1,
        "numFrames": np.asarray(lengths, np.int64),
        "width": sizes[0],
        "length": sizes[1],
        "class": np.array(classes, dtype=object) if n_tracks else np.array([], dtype=object),
    }
    rm = {
        "recordingId": draw(st.integers(0, 99)),
        "locationId": draw(st.integers(0, 4)),
        "frameRate": 25.0,
        "speedLimit": draw(st.floats(0, 40, allow_nan=False)),
        "weekday": draw(st.sampled_from(["Monday", "Tuesday"])),
        "startTime": float(draw(st.integers(0, 23))),
        "latLocation": draw(st.floats(-90, 90)),
        "lonLocation": draw(st.floats(-180, 180)),
        "xUtmOrigin": draw(st.floats(0, 1e6)),
        "yUtmOrigin": draw(st.floats(0, 1e7)),
        "orthoPxToMeter": draw(st.floats(1e-4, 1.0)),
    }
    return Recording.from_columns(rm, meta, tracks)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rec=recordings())
def test_write_read_identical(rec):
    with tempfile.TemporaryDirectory() as tmp:
        write_recording(Path(tmp) / "a", rec)
        first = read_recording(Path(tmp) / "a", rec.recording_id, cache=False)
        assert first.equals(rec)
        write_recording(Path(tmp) / "b", first)
        second = read_recording(Path(tmp) / "b", rec.recording_id, cache=False)
        assert second.equals(first)
        for name in ("tracks", "tracksMeta", "recordingMeta"):
            f = f"{rec.recording_id:02d}_{name}.csv"
            assert (Path(tmp) / "a" / f).read_bytes() == (Path(tmp) / "b" / f).read_bytes()
