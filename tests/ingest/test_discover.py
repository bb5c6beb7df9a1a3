"""Dataset discovery from the dataset folder, its data/ folder, or a parent."""

from __future__ import annotations

import pytest

from isgmt_data.errors import InputError, MissingInputError
from isgmt_data.ingest import discover_dataset, write_recording
from isgmt_data.synth.random_tracks import random_recording


@pytest.fixture
def ind_root(tmp_path):
    root = tmp_path / "inD-dataset-v1.1"
    for rid, loc in ((30, 3), (31, 3), (5, 4)):
        write_recording(
            root / "data", random_recording(3, 20, recording_id=rid, location_id=loc, seed=rid)
        )
    (root / "maps" / "lanelets" / "03_heckstrasse").mkdir(parents=True)
    return root


@pytest.mark.parametrize("where", ["root", "data", "parent"])
def test_discover_from_any_level(ind_root, where):
    arg = {"root": ind_root, "data": ind_root / "data", "parent": ind_root.parent}[where]
    info = discover_dataset(arg)
    assert info.dataset == "inD" and info.version == "1.1"
    assert info.root == ind_root and info.data_dir == ind_root / "data"
    assert info.recording_ids == (5, 30, 31)
    assert info.location_ids == {5: 4, 30: 3, 31: 3}
    assert info.recordings_at(3) == (30, 31)
    assert info.map_dir == ind_root / "maps" / "lanelets"


def test_dataset_inferred_from_location_ids(tmp_path):
    # rounD: recording 00 is Kackertstraße (1), 01 Thiergarten (2), 02 Neuweiler (0).
    for rid, loc in ((0, 1), (1, 2), (2, 0)):
        write_recording(
            tmp_path / "mydata", random_recording(2, 10, recording_id=rid, location_id=loc)
        )
    info = discover_dataset(tmp_path / "mydata")
    assert info.dataset == "rounD" and info.version is None and info.map_dir is None


def test_discover_errors(tmp_path):
    with pytest.raises(MissingInputError):
        discover_dataset(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no levelX recordings"):
        discover_dataset(tmp_path / "empty")
    for name in ("inD-dataset-v1.0", "rounD-dataset-v1.0"):
        write_recording(tmp_path / "two" / name / "data", random_recording(2, 10, recording_id=1))
    with pytest.raises(InputError, match="several datasets"):
        discover_dataset(tmp_path / "two")
