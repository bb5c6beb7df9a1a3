"""The boundary type of the ingest stage: one levelX recording as columns plus offsets.

A :class:`Recording` holds the three CSV files of a recording as typed tables. Rows of
``tracks`` are grouped by track in ascending trackId order, so track ``i`` is the slice
``tracks[track_offsets[i]:track_offsets[i + 1]]`` (a view, never a copy). Every
``Recording`` has passed the strict validation of
:func:`~isgmt_data.ingest.validation.validate_tables` (through :func:`build_recording`), whether it
was read from files or assembled from arrays by :meth:`Recording.from_columns`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa

from isgmt_data.errors import InputError
from isgmt_data.ingest.schema import to_numpy
from isgmt_data.ingest.validation import Source, validate_tables


def _single_chunks(table: pa.Table) -> pa.Table:
    """Each column in one contiguous chunk, so columns convert to numpy without copies."""
    if all(c.num_chunks == 1 for c in table.columns):
        return table
    return table.combine_chunks()


@dataclass(frozen=True, eq=False)
class Recording:
    """One levelX recording: metadata, per-track metadata and per-frame rows.

    Attributes
    ----------
    recording_meta : dict
        The row of ``XX_recordingMeta.csv`` with declared Python types
        (:data:`~isgmt_data.ingest.schema.RECORDING_META_COLUMNS`): ids as int, frameRate
        [Hz], speedLimit [m/s], duration [s], orthoPxToMeter [m/px], weekday as str;
        unknown extra columns as str.
    tracks_meta : pyarrow.Table
        ``XX_tracksMeta.csv``, shape (n_tracks, ≥8), one row per track, ascending trackId.
    tracks : pyarrow.Table
        ``XX_tracks.csv``, shape (n_rows, ≥17): published columns first with declared
        types (int32 ids/frames, float64 values), extra columns after them. Rows grouped
        by track in trackId order, frames ascending and contiguous within a track.
    track_offsets : ndarray of shape (n_tracks + 1,), int64
        Track ``i`` is rows ``track_offsets[i]:track_offsets[i + 1]`` of ``tracks``.
    background : ndarray of shape (H, W, 3), uint8, or None
        The background image, when present and loaded.
    warnings : tuple of str
        Non-fatal findings (``"no background image"``, …).
    source : str or None
        Folder the recording was read from.
    """

    recording_meta: dict[str, Any]
    tracks_meta: pa.Table
    tracks: pa.Table
    track_offsets: np.ndarray
    background: np.ndarray | None = None
    warnings: tuple[str, ...] = ()
    source: str | None = None
    _cols: dict[str, np.ndarray] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        off = np.asarray(self.track_offsets, dtype=np.int64)
        if (
            off.ndim != 1
            or len(off) != self.tracks_meta.num_rows + 1
            or off[0] != 0
            or off[-1] != self.tracks.num_rows
            or np.any(np.diff(off) < 0)
        ):
            raise ValueError(
                "track_offsets must be non-decreasing of shape (n_tracks + 1,) from 0 to "
                "n_rows; build recordings with Recording.from_columns or read_recording"
            )
        off.setflags(write=False)
        object.__setattr__(self, "track_offsets", off)

    # --- construction -------------------------------------------------------------
    @classmethod
    def from_columns(
        cls,
        recording_meta: Mapping[str, Any],
        tracks_meta: Mapping[str, np.ndarray] | pa.Table,
        tracks: Mapping[str, np.ndarray] | pa.Table,
        background: np.ndarray | None = None,
    ) -> Recording:
        """Validate in-memory columns and compute the track offsets.

        Parameters
        ----------
        recording_meta : mapping
            Recording metadata (keys of ``RECORDING_META_COLUMNS``). ``numTracks``,
            ``numVehicles``, ``numVRUs`` and ``duration`` [s] are derived from the rows
            when omitted.
        tracks_meta : mapping of str to array of shape (n_tracks,), or pyarrow.Table
            Per-track columns of ``TRACKS_META_COLUMNS``; ``recordingId`` may be omitted.
        tracks : mapping of str to array of shape (n_rows,), or pyarrow.Table
            Per-frame columns of ``TRACKS_COLUMNS``; ``recordingId`` and
            ``trackLifetime`` may be omitted (filled from the metadata). Rows need not be
            sorted; they are grouped by trackId (stable) when they are not.
        background : ndarray of shape (H, W, 3), uint8, optional
            Background image.

        Returns
        -------
        Recording

        Raises
        ------
        RecordingFormatError
            The same validation errors as :func:`read_recording`, naming ``tracks`` /
            ``tracksMeta`` and 0-based rows.
        """
        meta = dict(recording_meta)
        tm = _as_table(tracks_meta)
        tr = _as_table(tracks)
        rid = meta.get("recordingId")
        if rid is not None:
            if "recordingId" not in tm.column_names:
                tm = tm.append_column("recordingId", pa.array(np.full(tm.num_rows, rid, np.int32)))
            if "recordingId" not in tr.column_names:
                tr = tr.append_column("recordingId", pa.array(np.full(tr.num_rows, rid, np.int32)))
        if (
            "trackLifetime" not in tr.column_names
            and {"trackId", "frame"} <= set(tr.column_names)
            and {"trackId", "initialFrame"} <= set(tm.column_names)
        ):
            tid = to_numpy(tr.column("trackId")).astype(np.int64)
            mt = to_numpy(tm.column("trackId")).astype(np.int64)
            order = np.argsort(mt, kind="stable")
            pos = np.clip(np.searchsorted(mt[order], tid), 0, max(len(mt) - 1, 0))
            init = to_numpy(tm.column("initialFrame")).astype(np.int64)[order]
            life = to_numpy(tr.column("frame")).astype(np.int64) - (init[pos] if len(mt) else 0)
            tr = tr.append_column("trackLifetime", pa.array(life.astype(np.int32)))
        if background is not None:
            background = _check_background(background)
        return build_recording(
            meta,
            tm,
            tr,
            background=background,
            derive_meta=True,
            sources=(Source("recordingMeta"), Source("tracksMeta"), Source("tracks")),
        )

    # --- accessors ----------------------------------------------------------------
    @property
    def recording_id(self) -> int:
        """``recordingId``."""
        return int(self.recording_meta["recordingId"])

    @property
    def location_id(self) -> int:
        """``locationId``."""
        return int(self.recording_meta["locationId"])

    @property
    def frame_rate(self) -> float:
        """Frame rate [Hz] (25 in the levelX datasets)."""
        return float(self.recording_meta["frameRate"])

    @property
    def n_tracks(self) -> int:
        """Number of tracks."""
        return self.tracks_meta.num_rows

    @property
    def n_rows(self) -> int:
        """Number of per-frame rows."""
        return self.tracks.num_rows

    @property
    def track_ids(self) -> np.ndarray:
        """trackId of each track, shape (n_tracks,), ascending."""
        return self.meta_column("trackId")

    def column(self, name: str) -> np.ndarray:
        """A column of ``tracks`` as numpy, shape (n_rows,); zero-copy for numeric columns.

        The array is read-only (it shares memory with the Arrow table).
        """
        return self._cached_column(self.tracks, "tracks", name)

    def meta_column(self, name: str) -> np.ndarray:
        """A column of ``tracks_meta`` as numpy, shape (n_tracks,)."""
        return self._cached_column(self.tracks_meta, "tracksMeta", name)

    def _cached_column(self, table: pa.Table, label: str, name: str) -> np.ndarray:
        # converted once per recording: the IRL and the filters ask for the same columns
        key = f"{label}:{name}"
        arr = self._cols.get(key)
        if arr is None:
            if name not in table.column_names:
                raise InputError(
                    f"{label} has no column {name!r}; columns: {', '.join(table.column_names)}"
                )
            arr = to_numpy(table.column(name))
            self._cols[key] = arr
        return arr

    def track_index(self, track_id: int) -> int:
        """Position of ``track_id`` in the track order (row of ``tracks_meta``)."""
        ids = self.track_ids
        i = int(np.searchsorted(ids, track_id))
        if i >= len(ids) or ids[i] != track_id:
            raise InputError(
                f"recording {self.recording_id:02d} has no trackId {track_id} "
                f"(trackIds {ids[0] if len(ids) else '-'}..{ids[-1] if len(ids) else '-'})"
            )
        return i

    def track(self, i: int) -> dict[str, np.ndarray]:
        """Rows of track ``i`` (a position, see :meth:`track_index`) as views per column."""
        if not 0 <= i < self.n_tracks:
            raise IndexError(f"track index {i} out of range [0, {self.n_tracks})")
        a, b = int(self.track_offsets[i]), int(self.track_offsets[i + 1])
        return {name: self.column(name)[a:b] for name in self.tracks.column_names}

    def track_slice(self, i: int) -> pa.Table:
        """Rows of track ``i`` as a zero-copy slice of ``tracks``."""
        a, b = int(self.track_offsets[i]), int(self.track_offsets[i + 1])
        return self.tracks.slice(a, b - a)

    # --- comparison ---------------------------------------------------------------
    def equals(self, other: object, *, compare_background: bool = True) -> bool:
        """Whether both recordings hold the same metadata, tables and offsets."""
        if not isinstance(other, Recording):
            return False
        if _meta_key(self.recording_meta) != _meta_key(other.recording_meta):
            return False
        if not (
            self.tracks_meta.equals(other.tracks_meta)
            and self.tracks.equals(other.tracks)
            and np.array_equal(self.track_offsets, other.track_offsets)
        ):
            return False
        if compare_background:
            a, b = self.background, other.background
            if (a is None) != (b is None) or (a is not None and not np.array_equal(a, b)):
                return False
        return True

    def __eq__(self, other: object) -> bool:
        return self.equals(other)

    __hash__ = None  # type: ignore[assignment]


def _meta_key(meta: Mapping[str, Any]) -> dict[str, Any]:
    # NaN != NaN; compare floats by their bit pattern instead.
    return {k: (repr(v) if isinstance(v, float) else v) for k, v in meta.items()}


def _as_table(data: Mapping[str, Any] | pa.Table) -> pa.Table:
    if isinstance(data, pa.Table):
        return data
    if not isinstance(data, Mapping):
        raise InputError(
            f"expected a dict of columns or a pyarrow.Table, got {type(data).__name__}"
        )
    cols = {}
    for k, v in data.items():
        if isinstance(v, pa.Array | pa.ChunkedArray):
            cols[k] = v
            continue
        arr = np.asarray(v)
        # Text columns stay text even when empty (an empty object array has no type).
        if arr.dtype.kind in "OUS":
            cols[k] = pa.array(
                arr.astype(object) if arr.dtype.kind != "O" else arr, type=pa.string()
            )
        else:
            cols[k] = pa.array(arr)
    return pa.table(cols)


def _check_background(img: np.ndarray) -> np.ndarray:
    img = np.asarray(img)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise InputError(
            f"background must be an (H, W, 3) uint8 image, got shape {img.shape} dtype {img.dtype}"
        )
    return img


def build_recording(
    recording_meta: Mapping[str, Any],
    tracks_meta: pa.Table,
    tracks: pa.Table,
    *,
    background: np.ndarray | None = None,
    sources: tuple[Source, Source, Source] = (
        Source("recordingMeta"),
        Source("tracksMeta"),
        Source("tracks"),
    ),
    warnings: tuple[str, ...] = (),
    derive_meta: bool = False,
    file_recording_id: int | None = None,
    source_dir: str | None = None,
) -> Recording:
    """Validate the three tables of a recording and assemble a :class:`Recording`.

    The checks are :func:`~isgmt_data.ingest.validation.validate_tables` (every failure
    its own :class:`~isgmt_data.ingest.errors.RecordingFormatError` subclass); the
    validated tables are then stored with each column in one chunk, so columns convert
    to numpy without copies.

    Parameters
    ----------
    recording_meta : mapping
        Raw or typed recordingMeta row.
    tracks_meta, tracks : pyarrow.Table
        Parsed tables (types are cast to the declared ones).
    background : ndarray of shape (H, W, 3), uint8, optional
    sources : (Source, Source, Source)
        Names of recordingMeta, tracksMeta and tracks for messages.
    warnings : tuple of str
        Findings of the caller (e.g. the reader) to keep.
    derive_meta : bool
        Fill missing ``numTracks``, ``numVehicles``, ``numVRUs``, ``duration`` from rows.
    file_recording_id : int, optional
        Recording id in the file names, checked against the contents.
    source_dir : str, optional
        Stored as :attr:`Recording.source`.

    Returns
    -------
    Recording

    Raises
    ------
    RecordingFormatError
        The first failing check.
    """
    tables = validate_tables(
        recording_meta,
        tracks_meta,
        tracks,
        sources=sources,
        warnings=warnings,
        derive_meta=derive_meta,
        file_recording_id=file_recording_id,
    )
    return Recording(
        recording_meta=tables.recording_meta,
        tracks_meta=_single_chunks(tables.tracks_meta),
        tracks=_single_chunks(tables.tracks),
        track_offsets=tables.track_offsets,
        background=background,
        warnings=tables.warnings,
        source=source_dir,
    )
