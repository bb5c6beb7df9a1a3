"""Parquet cache of parsed, validated recordings: where entries live, storing and loading them.

:func:`isgmt_data.ingest.load.read_recording` reads through it; this module knows
nothing of parsing.

Layout: ``<cache root>/recordings/<source hash>/<key>/`` holding ``tracks.parquet``,
``tracks_meta.parquet`` and ``meta.json``. The source hash names the recording (absolute
folder + id); the key hashes the size and ``mtime_ns`` of each source file plus
:data:`CACHE_FORMAT`, so touching or editing a source file selects a new, empty key and
the recording is parsed again (the stale entry is then removed).

Concurrency: an entry is written into a temporary folder beside it and renamed into place
in one ``os.rename``; a second writer that loses the race discards its copy. Readers only
ever see complete entries, and a reader whose entry vanishes (cleaned by another process)
falls back to parsing. Cache failures (read-only disk, ...) never fail a read.

The cache root is ``$ISGMT_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/isgmt`` or
``~/.cache/isgmt``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from isgmt_data.ingest.recording import Recording
from isgmt_data.ingest.schema import FILE_SUFFIXES, recording_file

#: Bumped whenever the parsed representation changes, so old entries are never used.
CACHE_FORMAT = 1

#: Temporary folders older than this are leftovers of killed processes [s].
_STALE_TMP_S = 3600.0


def cache_root() -> Path:
    """Root folder of isgmt's caches (see the module docstring)."""
    env = os.environ.get("ISGMT_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "isgmt"


def _source_stats(data_dir: Path, recording_id: int) -> list[tuple[str, int, int]]:
    stats = []
    for kind in FILE_SUFFIXES:
        p = recording_file(data_dir, recording_id, kind)
        try:
            st = p.stat()
            stats.append((p.name, st.st_size, st.st_mtime_ns))
        except FileNotFoundError:
            stats.append((p.name, -1, -1))
    return stats


def entry_paths(data_dir: Path, recording_id: int) -> tuple[Path, str]:
    """Folder of the recording's entries and the key of the current source files."""
    src = f"{Path(data_dir).resolve()}::{int(recording_id)}"
    src_hash = hashlib.sha1(src.encode()).hexdigest()[:16]
    stats = _source_stats(data_dir, recording_id)
    key = hashlib.sha1(json.dumps([CACHE_FORMAT, stats]).encode()).hexdigest()[:16]
    return cache_root() / "recordings" / f"{int(recording_id):02d}-{src_hash}", key


def _read_contiguous(path: Path) -> pa.Table:
    """A Parquet table with every column in one chunk, read one column at a time.

    Parquet decodes into many chunks; combining the whole table at once would hold two
    copies. Column by column the peak is the table plus one column, and a single thread
    per column is as fast as the thread pool here (the work is a memory copy).
    """
    pf = pq.ParquetFile(path, memory_map=False, pre_buffer=False)
    schema = pf.schema_arrow
    cols = []
    for name in schema.names:
        col = pf.read(columns=[name], use_threads=False).column(0)
        if col.num_chunks != 1:  # combine_chunks copies even a single chunk: only when needed
            col = pa.chunked_array([col.combine_chunks()], type=col.type)
        cols.append(col)
        del col
    return pa.Table.from_arrays(cols, schema=schema)


def load_entry(entry: Path) -> Recording | None:
    """The recording stored in ``entry``, or None when it is absent or unreadable."""
    try:
        meta = json.loads((entry / "meta.json").read_text(encoding="utf-8"))
        if meta.get("format") != CACHE_FORMAT:
            return None
        tracks = _read_contiguous(entry / "tracks.parquet")
        tracks_meta = _read_contiguous(entry / "tracks_meta.parquet")
        return Recording(
            recording_meta=meta["recording_meta"],
            tracks_meta=tracks_meta,
            tracks=tracks,
            track_offsets=np.asarray(meta["track_offsets"], dtype=np.int64),
            warnings=tuple(meta["warnings"]),
            source=meta.get("source"),
        )
    except (OSError, ValueError, KeyError):
        return None


def store_entry(parent: Path, key: str, rec: Recording) -> bool:
    """Write ``rec`` as entry ``parent/key`` atomically; False when another writer won."""
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{key}-", dir=parent))
    try:
        # Uncompressed, no dictionaries: the cache trades disk for load speed.
        # One row group per table: each column loads as one chunk, so nothing is copied
        # to make the columns contiguous (numpy views need that).
        opts = {"compression": "none", "use_dictionary": False, "write_statistics": False}
        for name, table in (("tracks", rec.tracks), ("tracks_meta", rec.tracks_meta)):
            pq.write_table(
                table, tmp / f"{name}.parquet", row_group_size=max(table.num_rows, 1), **opts
            )
        meta = {
            "format": CACHE_FORMAT,
            "recording_meta": rec.recording_meta,
            "track_offsets": rec.track_offsets.tolist(),
            "warnings": list(rec.warnings),
            "source": rec.source,
        }
        (tmp / "meta.json").write_text(json.dumps(meta), encoding="utf-8")
        try:
            os.rename(tmp, parent / key)
        except OSError:  # another process stored the same entry first
            return False
        return True
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def remove_stale_entries(parent: Path, keep: str) -> None:
    """Remove the recording's other entries and temporary folders of dead writers (best effort)."""
    now = time.time()
    with contextlib.suppress(OSError):
        for child in parent.iterdir():
            if child.name == keep:
                continue
            if child.name.startswith(".tmp-"):
                with contextlib.suppress(OSError):
                    if now - child.stat().st_mtime < _STALE_TMP_S:
                        continue  # probably a writer at work right now
            shutil.rmtree(child, ignore_errors=True)


def clear_cache() -> None:
    """Remove every cached recording."""
    shutil.rmtree(cache_root() / "recordings", ignore_errors=True)
