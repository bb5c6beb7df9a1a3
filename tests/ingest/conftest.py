"""Fixtures of the ingest tests: an isolated cache and small recordings on disk."""

from __future__ import annotations

import pytest

from isgmt_data.ingest import write_recording
from isgmt_data.synth.random_tracks import random_recording


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch):
    """Every test gets its own cache root, never the user's ~/.cache."""
    monkeypatch.setenv("ISGMT_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))


@pytest.fixture
def small_recording():
    """A random 12-track recording (id 7) with a background image."""
    return random_recording(12, 60, recording_id=7, background=True, seed=3)


@pytest.fixture
def data_dir(tmp_path, small_recording):
    """A ``data/`` folder holding ``small_recording`` as written by the writer."""
    d = tmp_path / "data"
    write_recording(d, small_recording)
    return d
