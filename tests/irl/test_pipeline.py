"""extract_betas / write_betas: discovery → reader → features → estimator → betas.parquet."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from isgmt_data.errors import InputError, MissingInputError
from isgmt_data.ingest import Recording, read_recording, write_recording
from isgmt_data.irl.features import select_vehicles
from isgmt_data.irl.pipeline import extract_betas
from isgmt_data.irl.types import (
    BETAS_COLUMNS,
    CURVE_COLUMN,
    CURVE_GRID,
    INITIAL_FRAME_COLUMN,
    read_betas_metadata,
    read_curves,
    write_betas,
)
from isgmt_data.synth.random_tracks import random_recording


def _only_pedestrians(rec: Recording) -> Recording:
    meta = {c: rec.tracks_meta.column(c).to_numpy(zero_copy_only=False) for c in rec.tracks_meta.column_names}
    meta["class"] = np.array(["pedestrian"] * rec.n_tracks, dtype=object)
    tracks = {c: rec.tracks.column(c).to_numpy() for c in rec.tracks.column_names}
    return Recording.from_columns(rec.recording_meta, meta, tracks)


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    """A small inD root: synthetic heckstrasse (locationId 3) recordings 30, 31 of 60 s,
    and a random bendplatz (locationId 1) recording 00."""
    from isgmt_data.synth import generate_dataset

    root = generate_dataset(
        tmp_path_factory.mktemp("ds") / "inD-dataset-v1.1",
        dataset="inD", location="heckstrasse", n_recordings=2, duration_s=60.0, seed=1,
    )
    write_recording(root / "data", random_recording(n_tracks=4, recording_id=0, location_id=1, seed=5))
    return root


@pytest.fixture(scope="module")
def extracted(root):
    return extract_betas(root, "inD", "heckstrasse")


def test_table_has_one_typed_row_per_selected_vehicle(root, extracted):
    table, prov = extracted
    assert tuple(table.columns) == (*BETAS_COLUMNS, INITIAL_FRAME_COLUMN, CURVE_COLUMN)
    # each row's start frame is its track's tracksMeta initialFrame
    for rid in (30, 31):
        rec = read_recording(root / "data", rid)
        rows = table[table["recordingId"] == rid]
        meta = dict(zip(rec.track_ids.tolist(), rec.meta_column("initialFrame").tolist(), strict=True))
        assert rows[INITIAL_FRAME_COLUMN].tolist() == [meta[t] for t in rows["trackId"]]
    # every vehicle has its log-likelihood curve (maximum 0), identifiable or not
    curves = read_curves(table)
    assert curves.shape == (len(table), CURVE_GRID.size) and np.all(curves.max(axis=1) == 0)
    assert (curves.min(axis=1) < -1)[table["identifiable"].to_numpy()].all()
    n_sel = sum(int(select_vehicles(read_recording(root / "data", r)).sum()) for r in (30, 31))
    assert len(table) == n_sel > 0
    assert set(table["recordingId"]) == {30, 31}
    assert (table["dataset"] == "inD").all() and (table["location"] == "heckstrasse").all()
    types = {c: str(t) for c, t in table.dtypes.items()}
    assert types["recordingId"] == types["trackId"] == types["n_decisions"] == "int64"
    assert types["beta"] == types["beta_se"] == "float64"
    assert types["identifiable"] == types["converged"] == "bool"
    assert types["class"] == types["dataset"] == "string"
    assert not table.duplicated(["recordingId", "trackId"]).any()
    assert prov["recordings"] == [30, 31] and prov["n_vehicles"] == len(table)
    assert prov["lambda"] > 0 and not prov["lambda_given"]
    assert prov["root"] == str(root.resolve())
    ident = table["identifiable"]
    assert np.isfinite(table.loc[ident, "beta"]).all()
    assert table.loc[ident, "beta"].between(-1, 3).all()


def test_written_file_types_and_metadata(tmp_path, root, extracted):
    table, prov = extracted
    path = write_betas(table, tmp_path / "sub" / "betas.parquet", prov)
    arrow = pq.read_table(path)
    assert arrow.schema.field("trackId").type == pa.int64()
    assert arrow.schema.field("beta").type == pa.float64()
    assert arrow.schema.field("identifiable").type == pa.bool_()
    assert arrow.schema.field("class").type == pa.string()
    assert arrow.schema.field(CURVE_COLUMN).type == pa.list_(pa.float32(), CURVE_GRID.size)
    meta = arrow.schema.metadata
    # the root relative to the file (no host path), the recordings' files by name + sha256
    assert (path.parent / json.loads(meta[b"isgmt.root"])).resolve() == root.resolve()
    assert str(tmp_path).encode() not in b"".join(meta.values())
    inputs = json.loads(meta[b"isgmt.inputs"])
    assert {i["name"] for i in inputs} >= {"30_tracks.csv", "31_tracksMeta.csv", "31_recordingMeta.csv"}
    assert all(len(i["sha256"]) == 64 for i in inputs)
    md = read_betas_metadata(path)
    assert md["lambda"] == prov["lambda"] and md["recordings"] == [30, 31]
    assert md["dataset"] == "inD" and md["isgmt_version"]
    assert md["irl"]["estimator"]["estimator"] == "MaxEntBetaEstimator"
    # The consumer (fit-kde) reads it back.
    from isgmt_data.density.fit import read_betas

    back, inputs = read_betas([path])
    assert len(back) == len(table)
    assert (path.parent / inputs[0]["metadata"]["isgmt.root"]).resolve() == root.resolve()
    assert [p.name for p in path.parent.iterdir()] == ["betas.parquet"]  # no temp files left


def test_identical_runs_write_identical_bytes(tmp_path, root, extracted):
    """betas.parquet data and metadata are byte-identical between identical runs (issue 12)."""
    first = write_betas(extracted[0], tmp_path / "betas.parquet", extracted[1])
    table, prov = extract_betas(root, "inD", "heckstrasse")
    assert "seconds" in prov  # timings are returned to the caller, not written
    second = write_betas(table, tmp_path / "betas2.parquet", prov)
    assert first.read_bytes() == second.read_bytes()


def test_a_process_pool_gives_the_same_bytes(tmp_path, root, extracted):
    """Two recordings computed by two worker processes: the same table, byte for byte."""
    first = write_betas(extracted[0], tmp_path / "betas.parquet", extracted[1])
    table, prov = extract_betas(root, "inD", "heckstrasse", workers=2)
    assert first.read_bytes() == write_betas(table, tmp_path / "pooled.parquet", prov).read_bytes()
    with pytest.raises(InputError, match="workers must be an integer >= 1"):
        extract_betas(root, "inD", "heckstrasse", workers=0)


def test_failed_write_keeps_previous_file(tmp_path, extracted, monkeypatch):
    table, prov = extracted
    path = write_betas(table, tmp_path / "betas.parquet", prov)
    before = path.read_bytes()

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(pq, "write_table", boom)
    with pytest.raises(OSError):
        write_betas(table.iloc[:1], path, prov)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["betas.parquet"]


def test_recording_subset_given_lambda_and_determinism(root, extracted):
    table, prov = extract_betas(root, "ind", "3", recordings=[31], lam=2.0)
    assert set(table["recordingId"]) == {31}
    assert prov["lambda"] == 2.0 and prov["lambda_given"] and prov["recordings"] == [31]
    again, prov2 = extract_betas(root, "ind", "3", recordings=[31], lam=2.0)
    assert table.equals(again)
    full, _ = extracted
    assert extract_betas(root, "inD", "Heckstraße")[0].equals(full)


def test_progress_callback_sees_every_stage(root):
    seen = []
    extract_betas(root, "inD", "heckstrasse", recordings=[30], lam=1.0, progress=lambda *a: seen.append(a))
    assert ("read", 1, 1) in seen and ("features", 1, 1) in seen and seen[-1] == ("estimate", 1, 1)


def test_unknown_location(root):
    with pytest.raises(InputError, match="unknown inD location 'nowhere'.*heckstrasse"):
        extract_betas(root, "inD", "nowhere")


def test_location_without_recordings_lists_what_is_there(root):
    with pytest.raises(InputError) as exc:
        extract_betas(root, "inD", "Neuköllner Straße")
    msg = str(exc.value)
    assert "no inD recordings of neukoellner (locationId 4)" in msg
    assert "heckstrasse (3): recordings 30-31" in msg and "bendplatz (1): recordings 00" in msg


def test_unknown_recording_ids(root):
    with pytest.raises(InputError, match="recording.*32.*heckstrasse has 30-31"):
        extract_betas(root, "inD", "heckstrasse", recordings=[30, 32])


def test_wrong_dataset_and_missing_root(root, tmp_path):
    with pytest.raises(InputError, match="holds the inD dataset, not rounD"):
        extract_betas(root, "rounD", "neuweiler")
    with pytest.raises(MissingInputError):
        extract_betas(tmp_path / "nope", "inD", "heckstrasse")
    with pytest.raises(InputError, match="no levelX recordings"):
        extract_betas(tmp_path, "inD", "heckstrasse")


def test_recording_without_vehicles(tmp_path):
    root = tmp_path / "inD-dataset-v1.1"
    rec = random_recording(n_tracks=5, mean_frames=100, recording_id=30, location_id=3, seed=2)
    write_recording(root / "data", _only_pedestrians(rec))
    with pytest.raises(InputError, match="no vehicles to estimate in heckstrasse recording"):
        extract_betas(root, "inD", "heckstrasse")


def test_groundtruth_is_never_read(root, tmp_path):
    import shutil

    copy = tmp_path / "inD-dataset-v1.1"
    shutil.copytree(root / "data", copy / "data")
    assert (root / "groundtruth").is_dir() and not (copy / "groundtruth").exists()
    a, _ = extract_betas(root, "inD", "heckstrasse", lam=5.0)
    b, _ = extract_betas(copy, "inD", "heckstrasse", lam=5.0)
    assert a.equals(b)


def test_empty_recording(tmp_path):
    rec = random_recording(n_tracks=3, recording_id=30, location_id=3, seed=1)
    meta = {c: rec.tracks_meta.column(c).to_numpy(zero_copy_only=False)[:0] for c in rec.tracks_meta.column_names}
    tracks = {c: rec.tracks.column(c).to_numpy()[:0] for c in rec.tracks.column_names}
    root = tmp_path / "inD-dataset-v1.1"
    write_recording(root / "data", Recording.from_columns(rec.recording_meta, meta, tracks))
    with pytest.raises(InputError, match=r"no vehicles to estimate in heckstrasse recording\(s\) 30 \(0 tracks"):
        extract_betas(root, "inD", "heckstrasse")
