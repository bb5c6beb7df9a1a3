"""Parquet cache: transparent, invalidated by source changes, safe with concurrent writers."""

from __future__ import annotations

import multiprocessing as mp
import os

import numpy as np
import pytest

from isgmt_data.ingest import cache as C
from isgmt_data.ingest import load, read_recording, write_recording
from isgmt_data.synth.random_tracks import random_recording


@pytest.fixture
def count_parses(monkeypatch):
    calls = []
    real = load.parse_recording

    def counting(*a, **k):
        calls.append(a)
        return real(*a, **k)

    monkeypatch.setattr(load, "parse_recording", counting)
    return calls


def _entries(data_dir, rid=7):
    parent, _ = C.entry_paths(data_dir, rid)
    return sorted(p.name for p in parent.iterdir()) if parent.exists() else []


def test_warm_read_equals_cold_and_skips_parsing(data_dir, count_parses):
    cold = read_recording(data_dir, 7, cache=False)
    first = read_recording(data_dir, 7)
    second = read_recording(data_dir, 7)
    assert len(count_parses) == 2  # cache=False and the first cached read
    assert second.equals(cold) and first.equals(cold)
    assert second.warnings == cold.warnings
    assert not second.column("xCenter").flags.writeable
    assert len(_entries(data_dir)) == 1


def test_cache_false_leaves_cache_alone(data_dir):
    read_recording(data_dir, 7, cache=False)
    assert not (C.cache_root() / "recordings").exists()


def test_cache_root_env(monkeypatch, tmp_path):
    monkeypatch.setenv("ISGMT_CACHE_DIR", str(tmp_path / "a"))
    assert C.cache_root() == tmp_path / "a"
    monkeypatch.delenv("ISGMT_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert C.cache_root() == tmp_path / "xdg" / "isgmt"


def test_touch_invalidates(data_dir, count_parses):
    read_recording(data_dir, 7)
    p = data_dir / "07_tracksMeta.csv"
    st = p.stat()
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    read_recording(data_dir, 7)
    assert len(count_parses) == 2
    assert len(_entries(data_dir)) == 1  # the stale entry was removed


def test_modified_source_is_reparsed(tmp_path, data_dir):
    before = read_recording(data_dir, 7)
    other = random_recording(5, 40, recording_id=7, seed=99)
    write_recording(data_dir, other)
    after = read_recording(data_dir, 7)
    assert after.n_tracks == 5 and not after.equals(before)
    assert after.equals(read_recording(data_dir, 7, cache=False))


def test_partial_or_corrupt_entry_is_ignored(data_dir, count_parses):
    read_recording(data_dir, 7)
    parent, key = C.entry_paths(data_dir, 7)
    (parent / key / "tracks.parquet").write_bytes(b"PAR1 garbage")
    rec = read_recording(data_dir, 7)  # falls back to parsing, does not fail
    assert rec.equals(read_recording(data_dir, 7, cache=False))
    assert len(count_parses) == 3


def test_losing_writer_keeps_winner(data_dir, small_recording):
    parent, key = C.entry_paths(data_dir, 7)
    assert C.store_entry(parent, key, small_recording)
    assert not C.store_entry(parent, key, random_recording(3, 10, recording_id=7))
    assert C.load_entry(parent / key).equals(small_recording, compare_background=False)
    assert [p.name for p in parent.iterdir()] == [key]  # no temporary folder left


def _read_in_child(args):
    data_dir, cache_dir = args
    os.environ["ISGMT_CACHE_DIR"] = cache_dir
    rec = read_recording(data_dir, 7)
    return rec.n_rows, float(np.sum(rec.column("xCenter")))


def test_concurrent_first_reads(data_dir):
    cache_dir = os.environ["ISGMT_CACHE_DIR"]
    # forkserver, not fork: a child forked from a pytest worker that has run threaded
    # libraries (torch) can hang on a lock taken at the fork
    ctx = mp.get_context("spawn" if os.name == "nt" else "forkserver")
    with ctx.Pool(4) as pool:
        results = pool.map(_read_in_child, [(str(data_dir), cache_dir)] * 8)
    ref = read_recording(data_dir, 7, cache=False)
    assert set(results) == {(ref.n_rows, float(np.sum(ref.column("xCenter"))))}
    assert len(_entries(data_dir)) == 1
    assert read_recording(data_dir, 7).equals(ref)
