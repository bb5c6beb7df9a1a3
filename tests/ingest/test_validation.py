"""Every validation error of the reader, each on a small hand-broken file."""

from __future__ import annotations

import numpy as np
import pytest

from isgmt_data.errors import InputError, MissingInputError
from isgmt_data.ingest import (
    EmptyFileError,
    MalformedRowError,
    MissingColumnError,
    NonContiguousFramesError,
    NonFiniteValueError,
    NonNumericValueError,
    Recording,
    RecordingFormatError,
    RecordingIdMismatchError,
    TrackMetaInconsistentError,
    TrackMismatchError,
    TruncatedFileError,
    read_recording,
)

# A hand-written recording in the published layout (5 decimals, exportVersion, heading
# near 360, a VRU of zero size), as the real files look.
RECORDING_META = (
    "recordingId,locationId,frameRate,speedLimit,weekday,startTime,duration,numTracks,"
    "numVehicles,numVRUs,latLocation,lonLocation,xUtmOrigin,yUtmOrigin,orthoPxToMeter,exportVersion\n"
    "30,3,25,13.88889,Tuesday,8,0.16,2,1,1,50.77919,6.09335,300127.0,5629091.0,0.00814636091724916,1.1\n"
)
TRACKS_META = (
    "recordingId,trackId,initialFrame,finalFrame,numFrames,width,length,class\n"
    "30,0,0,2,3,1.84117,4.51282,car\n"
    "30,1,1,3,3,0.0,0.0,pedestrian\n"
)
_H = (
    "recordingId,trackId,frame,trackLifetime,xCenter,yCenter,heading,width,length,xVelocity,"
    "yVelocity,xAcceleration,yAcceleration,lonVelocity,latVelocity,lonAcceleration,latAcceleration\n"
)
TRACKS_ROWS = [
    "30,0,0,0,40.12345,-25.43210,359.99000,1.84117,4.51282,5.00000,0.00100,0.1,0.0,5.0,0.0,0.1,0.0",
    "30,0,1,1,40.32345,-25.43206,359.99500,1.84117,4.51282,5.00000,0.00100,0.1,0.0,5.0,0.0,0.1,0.0",
    "30,0,2,2,40.52345,-25.43202,0.00100,1.84117,4.51282,5.00000,0.00100,0.1,0.0,5.0,0.0,0.1,0.0",
    "30,1,1,0,50.00000,-20.00000,90.00000,0.0,0.0,0.0,1.2,0.0,0.0,1.2,0.0,0.0,0.0",
    "30,1,2,1,50.00000,-19.95200,90.00000,0.0,0.0,0.0,1.2,0.0,0.0,1.2,0.0,0.0,0.0",
    "30,1,3,2,50.00000,-19.90400,90.00000,0.0,0.0,0.0,1.2,0.0,0.0,1.2,0.0,0.0,0.0",
]


def write_hand(d, *, meta=RECORDING_META, tracks_meta=TRACKS_META, rows=None, tracks=None):
    d.mkdir(parents=True, exist_ok=True)
    (d / "30_recordingMeta.csv").write_text(meta)
    (d / "30_tracksMeta.csv").write_text(tracks_meta)
    body = tracks if tracks is not None else _H + "\n".join(rows or TRACKS_ROWS) + "\n"
    (d / "30_tracks.csv").write_text(body)
    return d


def read(d):
    return read_recording(d, 30, cache=False)


def test_hand_written_recording_reads_cleanly(tmp_path):
    rec = read(write_hand(tmp_path))
    # Only the missing background image is reported; nothing about the real layout.
    assert rec.warnings == ("no background image (30_background.png)",)
    assert rec.recording_meta["exportVersion"] == "1.1"
    assert rec.recording_meta["numVRUs"] == 1 and rec.location_id == 3
    assert rec.n_tracks == 2 and rec.n_rows == 6
    assert rec.track_offsets.tolist() == [0, 3, 6]
    assert rec.column("xCenter")[1] == pytest.approx(40.32345)


def _rows_with(i, col, value):
    rows = list(TRACKS_ROWS)
    fields = rows[i].split(",")
    fields[_H.strip().split(",").index(col)] = value
    rows[i] = ",".join(fields)
    return rows


def test_empty_file(tmp_path):
    d = write_hand(tmp_path, tracks="")
    with pytest.raises(EmptyFileError, match="30_tracks.csv.*empty"):
        read(d)
    d = write_hand(tmp_path / "b", meta=RECORDING_META.splitlines()[0] + "\n")
    with pytest.raises(EmptyFileError, match="30_recordingMeta.csv"):
        read(d)


def test_truncated_last_line(tmp_path):
    body = _H + "\n".join(TRACKS_ROWS)
    d = write_hand(tmp_path, tracks=body[: len(body) - 40])  # cut inside the last row
    with pytest.raises(TruncatedFileError, match=r"30_tracks.csv: line 7 \(the last\)"):
        read(d)
    # Cut right after a comma: the field count is right but the last value is empty.
    d = write_hand(tmp_path / "b", tracks=body[: body.rfind(",") + 1])
    with pytest.raises(TruncatedFileError, match="latAcceleration"):
        read(d)


def test_malformed_row_inside(tmp_path):
    rows = list(TRACKS_ROWS)
    rows[2] = rows[2].rsplit(",", 3)[0]
    with pytest.raises(MalformedRowError, match=r"line 4 \(14 fields\)"):
        read(write_hand(tmp_path, rows=rows))


def test_missing_column(tmp_path):
    tm = TRACKS_META.replace(",class", "").replace(",car", "").replace(",pedestrian", "")
    with pytest.raises(MissingColumnError, match="30_tracksMeta.csv: missing column.*class") as exc:
        read(write_hand(tmp_path, tracks_meta=tm))
    assert exc.value.column == "class"
    meta = RECORDING_META.replace("frameRate,", "").replace(",25,", ",", 1)
    with pytest.raises(MissingColumnError, match="frameRate"):
        read(write_hand(tmp_path / "b", meta=meta))


def test_non_numeric_value_names_line_and_column(tmp_path):
    rows = _rows_with(1, "yVelocity", "abc")
    rows = [*rows[:4], *_rows_with(4, "yVelocity", "1.2.3")[4:]]
    with pytest.raises(NonNumericValueError) as exc:
        read(write_hand(tmp_path, rows=rows))
    msg = str(exc.value)
    assert "30_tracks.csv: column yVelocity: 2 value(s)" in msg
    assert "line 3 ('abc')" in msg and "line 6 ('1.2.3')" in msg
    assert exc.value.count == 2
    with pytest.raises(NonNumericValueError, match="column frame"):
        read(write_hand(tmp_path / "b", rows=_rows_with(0, "frame", "0.5")))
    with pytest.raises(NonNumericValueError, match=r"column width: 1 empty value\(s\) at line 2"):
        read(write_hand(tmp_path / "c", rows=_rows_with(0, "width", "")))
    bad_meta = RECORDING_META.replace(",Tuesday,8,", ",Tuesday,eight,")
    with pytest.raises(NonNumericValueError, match="startTime='eight'"):
        read(write_hand(tmp_path / "d", meta=bad_meta))


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "NaN"])
def test_non_finite_position_or_velocity(tmp_path, value):
    with pytest.raises(
        NonFiniteValueError, match=r"column xVelocity: 1 NaN/inf.*line 5 \(trackId 1\)"
    ):
        read(write_hand(tmp_path, rows=_rows_with(3, "xVelocity", value)))


def test_nan_allowed_outside_positions_and_velocities(tmp_path):
    rec = read(write_hand(tmp_path, rows=_rows_with(0, "xAcceleration", "nan")))
    assert np.isnan(rec.column("xAcceleration")[0])


def test_tracks_and_meta_not_one_to_one(tmp_path):
    tm = TRACKS_META + "30,5,0,0,1,1.0,1.0,car\n"
    with pytest.raises(TrackMismatchError, match="only in 30_tracksMeta.csv: 5"):
        read(write_hand(tmp_path, tracks_meta=tm))
    tm = TRACKS_META.splitlines(keepends=True)
    with pytest.raises(TrackMismatchError, match="only in 30_tracks.csv: 1"):
        read(write_hand(tmp_path / "b", tracks_meta="".join(tm[:2])))
    with pytest.raises(TrackMismatchError, match="trackId repeated"):
        read(write_hand(tmp_path / "c", tracks_meta="".join([*tm, tm[2]])))


def test_frames_not_contiguous(tmp_path):
    rows = _rows_with(5, "frame", "4")  # track 1: 1, 2, 4
    with pytest.raises(NonContiguousFramesError, match=r"line 7 \(trackId 1, frame 4 after 2\)"):
        read(write_hand(tmp_path, rows=rows))
    rows = _rows_with(1, "frame", "0")  # track 0: 0, 0, 2 (a repeat)
    with pytest.raises(NonContiguousFramesError, match="trackId 0"):
        read(write_hand(tmp_path / "b", rows=rows))


@pytest.mark.parametrize(
    ("line", "column"),
    [
        ("30,0,1,2,3,1.84117,4.51282,car", "initialFrame"),
        ("30,0,0,3,3,1.84117,4.51282,car", "finalFrame"),
        ("30,0,0,2,4,1.84117,4.51282,car", "numFrames"),
    ],
)
def test_meta_frames_inconsistent(tmp_path, line, column):
    tm = TRACKS_META.replace("30,0,0,2,3,1.84117,4.51282,car", line)
    with pytest.raises(TrackMetaInconsistentError, match=f"column {column}.*trackId 0"):
        read(write_hand(tmp_path, tracks_meta=tm))


def test_recording_id_differs(tmp_path):
    rows = [r.replace("30,", "31,", 1) if i == 4 else r for i, r in enumerate(TRACKS_ROWS)]
    with pytest.raises(
        RecordingIdMismatchError, match=r"30_tracks.csv: column recordingId.*31 at line 6"
    ):
        read(write_hand(tmp_path, rows=rows))
    tm = TRACKS_META.replace("30,1,", "29,1,")
    with pytest.raises(RecordingIdMismatchError, match="30_tracksMeta.csv"):
        read(write_hand(tmp_path / "b", tracks_meta=tm))
    meta = RECORDING_META.replace("\n30,3,", "\n31,3,")
    with pytest.raises(RecordingIdMismatchError, match="file name"):
        read(write_hand(tmp_path / "c", meta=meta))


def test_errors_are_input_errors_and_missing_files(tmp_path):
    assert issubclass(RecordingFormatError, InputError)
    assert issubclass(TruncatedFileError, ValueError)
    d = write_hand(tmp_path)
    (d / "30_tracksMeta.csv").unlink()
    with pytest.raises(MissingInputError, match="30_tracksMeta.csv"):
        read(d)
    with pytest.raises(MissingInputError):
        read_recording(tmp_path / "nope", 1)


def test_extra_columns_kept_and_round_trip(tmp_path):
    header = _H.strip() + ",laneletId,leadId\n"
    rows = [r + f",{i};{i + 1},{i}" for i, r in enumerate(TRACKS_ROWS)]
    d = write_hand(tmp_path, tracks=header + "\n".join(rows) + "\n")
    rec = read(d)
    assert rec.tracks.column_names[-2:] == ["laneletId", "leadId"]
    assert rec.column("laneletId")[1] == "1;2"  # semicolon lists stay text
    assert rec.column("leadId").dtype == np.int64
    from isgmt_data.ingest import write_recording

    # The hand-written file has 5 decimals: the exact writer mode keeps every digit.
    write_recording(tmp_path / "w", rec, decimals=None)
    assert read_recording(tmp_path / "w", 30, cache=False).equals(rec)
    # The default (published 4 decimals) rounds, then stays fixed on the next round trip.
    write_recording(tmp_path / "w4", rec)
    rec4 = read_recording(tmp_path / "w4", 30, cache=False)
    assert np.abs(rec4.column("xCenter") - rec.column("xCenter")).max() <= 5e-5 + 1e-12
    write_recording(tmp_path / "w4b", rec4)
    assert read_recording(tmp_path / "w4b", 30, cache=False).equals(rec4)


def test_unsorted_rows_are_grouped_with_warning(tmp_path):
    rows = [TRACKS_ROWS[i] for i in (3, 0, 4, 1, 5, 2)]
    rec = read(write_hand(tmp_path, rows=rows))
    assert rec.column("trackId").tolist() == [0, 0, 0, 1, 1, 1]
    assert any("not grouped" in w for w in rec.warnings)


def test_from_columns_validates_with_row_names(small_recording):
    cols = {n: small_recording.column(n).copy() for n in small_recording.tracks.column_names}
    meta = {n: small_recording.meta_column(n) for n in small_recording.tracks_meta.column_names}
    cols["yCenter"][5] = np.nan
    with pytest.raises(NonFiniteValueError, match=r"tracks: column yCenter.*row 5"):
        Recording.from_columns(small_recording.recording_meta, meta, cols)
    cols["yCenter"][5] = 0.0
    meta["numFrames"] = meta["numFrames"] + 1
    with pytest.raises(TrackMetaInconsistentError, match="tracksMeta: column numFrames"):
        Recording.from_columns(small_recording.recording_meta, meta, cols)
