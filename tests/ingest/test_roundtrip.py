"""Writer ↔ reader round trip, published layout, zero-copy access."""

from __future__ import annotations

import filecmp

import numpy as np

from isgmt_data.ingest import (
    TRACKS_COLUMNS,
    TRACKS_META_COLUMNS,
    read_recording,
    write_recording,
)


def test_read_write_read_identical(tmp_path, data_dir, small_recording):
    first = read_recording(data_dir, 7, cache=False)
    assert first.equals(small_recording)
    assert first.warnings == ()
    write_recording(tmp_path / "again", first)
    second = read_recording(tmp_path / "again", 7, cache=False)
    assert second.equals(first)
    for name in ("07_tracks.csv", "07_tracksMeta.csv", "07_recordingMeta.csv", "07_background.png"):
        assert filecmp.cmp(data_dir / name, tmp_path / "again" / name, shallow=False)


def test_published_layout(data_dir):
    header = (data_dir / "07_tracks.csv").read_text().splitlines()[0]
    assert header == ",".join(TRACKS_COLUMNS)
    meta_header = (data_dir / "07_tracksMeta.csv").read_text().splitlines()[0]
    assert meta_header == ",".join(TRACKS_META_COLUMNS)
    row = (data_dir / "07_tracks.csv").read_text().splitlines()[1].split(",")
    assert row[0] == "7" and row[1].isdigit() and row[2].isdigit()
    assert all(len(v.split(".")[1]) == 4 for v in row[4:])  # 4 decimals for every float


def test_track_slices_are_views(data_dir):
    rec = read_recording(data_dir, 7, cache=False)
    x = rec.column("xCenter")
    assert not x.flags.writeable  # shares the Arrow buffer
    i = rec.track_index(int(rec.track_ids[3]))
    tr = rec.track(i)
    a, b = rec.track_offsets[i], rec.track_offsets[i + 1]
    assert np.shares_memory(tr["xCenter"], x)
    assert np.array_equal(tr["xCenter"], x[a:b])
    assert np.all(tr["trackId"] == rec.track_ids[i])
    assert len(rec.track_offsets) == rec.n_tracks + 1


def test_metadata_floats_exact(tmp_path, small_recording):
    import dataclasses
    import math

    from isgmt_data.ingest.writer import format_float

    assert format_float(25.0) == "25" and format_float(-0.0) == "-0"
    assert format_float(0.00814636091724916) == "0.00814636091724916"
    meta = {**small_recording.recording_meta, "lonLocation": -0.0, "orthoPxToMeter": 1 / 3}
    rec = dataclasses.replace(small_recording, recording_meta=meta)
    write_recording(tmp_path, rec)
    back = read_recording(tmp_path, 7, cache=False).recording_meta
    assert math.copysign(1, back["lonLocation"]) < 0 and back["orthoPxToMeter"] == 1 / 3
