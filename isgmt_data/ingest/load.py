"""The front door of the ingest stage: :func:`read_recording`, through the Parquet cache.

A recording is parsed and validated by :mod:`isgmt_data.ingest.reader` the first time,
stored by :mod:`isgmt_data.ingest.cache`, and loaded from there while its source files
keep their size and mtime.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from pathlib import Path

from isgmt_data.ingest.cache import entry_paths, load_entry, remove_stale_entries, store_entry
from isgmt_data.ingest.reader import parse_recording, read_background, resolve_recording
from isgmt_data.ingest.recording import Recording
from isgmt_data.ingest.schema import recording_file

__all__ = ["read_recording"]


def _cached_read(data_dir: Path, recording_id: int, *, background: bool) -> Recording:
    """Read a recording through the cache (parse and store on a miss)."""
    parent, key = entry_paths(data_dir, recording_id)
    rec = load_entry(parent / key)
    if rec is None:
        rec = parse_recording(data_dir, recording_id, background=background)
        # A file changed while it was being parsed: the result matches neither version.
        if entry_paths(data_dir, recording_id)[1] == key:
            with contextlib.suppress(OSError):
                store_entry(parent, key, rec)
                remove_stale_entries(parent, key)
        return rec
    # The cache stores no image; the PNG is read from the source folder each time.
    bg_path = recording_file(data_dir, recording_id, "background")
    if background and bg_path.is_file():
        rec = dataclasses.replace(rec, background=read_background(bg_path))
    return rec


def read_recording(
    data_dir: str | os.PathLike[str],
    recording_id: int | None = None,
    *,
    cache: bool = True,
    background: bool = True,
) -> Recording:
    """Read, validate and return one recording.

    Parameters
    ----------
    data_dir : path-like
        The dataset's ``data/`` folder, or a path to any file of the recording.
    recording_id : int, optional
        Recording id (``7`` for ``07_tracks.csv``); inferred from a file path, or when
        the folder holds one recording.
    cache : bool
        Use the Parquet cache (:mod:`isgmt_data.ingest.cache`): load from it when the
        source files are unchanged (size and mtime), else parse and store. ``False``
        always parses the CSV files and leaves the cache alone.
    background : bool
        Load the background PNG (its absence is a warning either way).

    Returns
    -------
    Recording

    Raises
    ------
    MissingInputError
        Folder or a required file absent.
    RecordingFormatError
        Any validation failure (see :mod:`isgmt_data.ingest.errors`).
    """
    folder, rid = resolve_recording(data_dir, recording_id)
    if not cache:
        return parse_recording(folder, rid, background=background)
    return _cached_read(folder, rid, background=background)
