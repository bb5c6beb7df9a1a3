"""The boundary type of the ingest stage: one levelX recording as columns plus offsets.

A :class:`Recording` holds the three CSV files of a recording as typed tables. Rows of
``tracks`` are grouped by track in ascending trackId order, so track ``i`` is the slice
``tracks[track_offsets[i]:track_offsets[i + 1]]`` (a view, never a copy). Every
``Recording`` has passed the strict validation of :func:`build_recording`, whether it
was read from files or assembled from arrays by :meth:`Recording.from_columns`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa

from isgmt_data.errors import InputError
from isgmt_data.ingest.errors import (
    MissingColumnError,
    NonContiguousFramesError,
    NonFiniteValueError,
    NonNumericValueError,
    RecordingIdMismatchError,
    TrackMetaInconsistentError,
    TrackMismatchError,
    listing,
)
from isgmt_data.ingest.schema import (
    FINITE_COLUMNS,
    OPTIONAL_RECORDING_META,
    RECORDING_META_ALIASES,
    RECORDING_META_COLUMNS,
    TRACKS_COLUMNS,
    TRACKS_META_COLUMNS,
    VEHICLE_CLASSES,
    VRU_CLASSES,
)

#: Metadata :meth:`Recording.from_columns` derives from the rows when the caller omits it.
DERIVED_META = ("numTracks", "numVehicles", "numVRUs", "duration")


@dataclass(frozen=True)
class Source:
    """How validation messages name a table and its rows.

    Attributes
    ----------
    label : str
        File name (``07_tracks.csv``) or table name (``tracks``).
    first_line : int or None
        Line number of the first data row in a file (2: the header is line 1), or
        ``None`` for in-memory tables, whose rows are named ``row i`` (0-based).
    """

    label: str
    first_line: int | None = None

    def rows(self, idx: np.ndarray) -> list[str]:
        """Human names of the given 0-based row indices."""
        idx = np.asarray(idx, dtype=np.int64)[:3]
        if self.first_line is None:
            return [f"row {i}" for i in idx]
        return [f"line {i + self.first_line}" for i in idx]


def _np(col: pa.ChunkedArray | pa.Array) -> np.ndarray:
    """Column as numpy, zero-copy for single-chunk numeric columns without nulls."""
    if isinstance(col, pa.ChunkedArray):
        col = col.chunk(0) if col.num_chunks == 1 else col.combine_chunks()
    return col.to_numpy(zero_copy_only=False)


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
            tid = _np(tr.column("trackId")).astype(np.int64)
            mt = _np(tm.column("trackId")).astype(np.int64)
            order = np.argsort(mt, kind="stable")
            pos = np.clip(np.searchsorted(mt[order], tid), 0, max(len(mt) - 1, 0))
            init = _np(tm.column("initialFrame")).astype(np.int64)[order]
            life = _np(tr.column("frame")).astype(np.int64) - (init[pos] if len(mt) else 0)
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
            arr = _np(table.column(name))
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


def coerce_recording_meta(
    raw: Mapping[str, Any], source: Source, *, required: bool = True
) -> dict[str, Any]:
    """Type the recordingMeta values by :data:`RECORDING_META_COLUMNS`.

    Parameters
    ----------
    raw : mapping
        Column → value (strings from a file, or Python numbers).
    source : Source
        For messages.
    required : bool
        Raise :class:`MissingColumnError` for absent published columns.

    Returns
    -------
    dict
        Published columns in header order (present ones), then extra columns as str.
    """
    raw = {RECORDING_META_ALIASES.get(k, k): v for k, v in raw.items()}
    missing = [
        c for c in RECORDING_META_COLUMNS if c not in raw and c not in OPTIONAL_RECORDING_META
    ]
    if missing and required:
        raise MissingColumnError(
            f"{source.label}: missing column(s) {', '.join(missing)}; a levelX recordingMeta "
            f"header has {','.join(c for c in RECORDING_META_COLUMNS if c != 'exportVersion')}",
            file=source.label,
            column=missing[0],
            count=len(missing),
        )
    out: dict[str, Any] = {}
    bad = []
    for name, typ in RECORDING_META_COLUMNS.items():
        if name not in raw:
            continue
        v = raw[name]
        try:
            if typ is int:
                if isinstance(v, str):
                    f = float(v.strip())
                    if not f.is_integer():
                        raise ValueError
                    out[name] = int(f)
                elif isinstance(v, float | np.floating) and not float(v).is_integer():
                    raise ValueError
                else:
                    out[name] = int(v)
            elif typ is float:
                out[name] = float(v.strip() if isinstance(v, str) else v)
            else:
                out[name] = str(v)
        except (TypeError, ValueError):
            bad.append(f"{name}={v!r}")
    if bad:
        where = source.rows(np.array([0]))[0]
        raise NonNumericValueError(
            f"{source.label}: {where}: non-numeric value(s) {listing(bad)}; "
            "ids and counts must be integers, other numbers decimal",
            file=source.label,
            column=bad[0].split("=")[0],
            count=len(bad),
        )
    for k, v in raw.items():
        if k not in RECORDING_META_COLUMNS:
            out[k] = str(v)
    return out


def _typed_table(table: pa.Table, schema: dict[str, pa.DataType], source: Source) -> pa.Table:
    """Published columns first with declared types, then extras; refuse missing/null."""
    names = table.column_names
    MissingColumnError.check(names, schema, source.label)
    cols, fields = [], []
    for name, typ in schema.items():
        col = table.column(name)
        if col.null_count:
            rows = np.flatnonzero(_np(col.is_null()))
            raise NonNumericValueError(
                f"{source.label}: column {name}: {len(rows)} empty value(s) at "
                f"{listing(source.rows(rows), len(rows))}; every row needs a number",
                file=source.label,
                column=name,
                count=len(rows),
            )
        if col.type != typ:
            try:
                col = col.cast(typ)
            except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as exc:
                raise NonNumericValueError(
                    f"{source.label}: column {name}: cannot be read as {typ} ({exc})",
                    file=source.label,
                    column=name,
                ) from None
        cols.append(col)
        fields.append(pa.field(name, typ, nullable=False))
    for name in names:
        if name not in schema:
            col = table.column(name)
            cols.append(col)
            fields.append(pa.field(name, col.type))
    return pa.Table.from_arrays(cols, schema=pa.schema(fields))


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

    Checks, in order (each failure its own :class:`RecordingFormatError` subclass, listing
    the first few places and the count): missing columns and empty values, non-finite
    positions/heading/velocities, recordingId agreement, tracksMeta duplicates, 1:1
    trackIds between tracks and tracksMeta, contiguous frames, numFrames / initialFrame /
    finalFrame against the rows. Rows not grouped by trackId are stably sorted (a
    warning). All checks are vectorised.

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
    """
    src_rm, src_tm, src_tr = sources
    warn = list(warnings)
    meta = coerce_recording_meta(
        {k: v for k, v in recording_meta.items()}, src_rm, required=not derive_meta
    )
    for must in ("recordingId", "locationId", "frameRate"):
        if must not in meta:
            raise MissingColumnError(
                f"{src_rm.label}: missing {must}", file=src_rm.label, column=must
            )
    tm = _typed_table(tracks_meta, TRACKS_META_COLUMNS, src_tm)
    tr = _typed_table(tracks, TRACKS_COLUMNS, src_tr)

    # Non-finite positions / velocities.
    for name in FINITE_COLUMNS:
        v = _np(tr.column(name))
        if not np.isfinite(v).all():
            rows = np.flatnonzero(~np.isfinite(v))
            tid = _np(tr.column("trackId"))[rows[:3]]
            places = [f"{p} (trackId {t})" for p, t in zip(src_tr.rows(rows), tid, strict=False)]
            raise NonFiniteValueError(
                f"{src_tr.label}: column {name}: {len(rows)} NaN/inf value(s) at "
                f"{listing(places, len(rows))}; positions, heading and velocities must be finite",
                file=src_tr.label,
                column=name,
                count=len(rows),
            )

    # recordingId agreement between the three files (and the file name).
    rid = meta["recordingId"]
    if file_recording_id is not None and file_recording_id != rid:
        raise RecordingIdMismatchError(
            f"{src_rm.label}: recordingId {rid} differs from the file name's {file_recording_id:02d}; "
            "rename the files or fix recordingId",
            file=src_rm.label,
            column="recordingId",
        )
    for src, table in ((src_tm, tm), (src_tr, tr)):
        ids = _np(table.column("recordingId"))
        bad = np.flatnonzero(ids != rid)
        if len(bad):
            raise RecordingIdMismatchError(
                f"{src.label}: column recordingId: {len(bad)} row(s) with recordingId "
                f"{ids[bad[0]]} at {listing(src.rows(bad), len(bad))}, but {src_rm.label} says "
                f"{rid}; the three files must belong to one recording",
                file=src.label,
                column="recordingId",
                count=len(bad),
            )

    # tracksMeta: ascending, unique trackIds.
    mt = _np(tm.column("trackId")).astype(np.int64)
    if len(mt) > 1 and np.any(np.diff(mt) <= 0):
        order = np.argsort(mt, kind="stable")
        sorted_ids = mt[order]
        dup = np.flatnonzero(np.diff(sorted_ids) == 0)
        if len(dup):
            rows = order[dup + 1]
            raise TrackMismatchError(
                f"{src_tm.label}: trackId repeated: "
                f"{listing([f'trackId {mt[r]} at {p}' for r, p in zip(rows, src_tm.rows(rows), strict=False)], len(dup))}; "
                "tracksMeta needs one row per track",
                file=src_tm.label,
                column="trackId",
                count=len(dup),
            )
        tm = tm.take(pa.array(order))
        mt = sorted_ids
        warn.append(f"{src_tm.label}: rows not in ascending trackId order; sorted")

    # tracks: grouped by trackId (sort stably by trackId then frame when not).
    # int32 views of the Arrow buffers: no copies of the two largest int columns.
    tid = _np(tr.column("trackId"))
    frame = _np(tr.column("frame"))
    perm = None
    if len(tid) > 1 and np.any(np.diff(tid) < 0):
        perm = np.lexsort((frame, tid))
        tr = tr.take(pa.array(perm))
        tid, frame = tid[perm], frame[perm]
        warn.append(f"{src_tr.label}: rows not grouped by trackId; sorted by trackId and frame")

    def orig(rows: np.ndarray) -> np.ndarray:
        return rows if perm is None else perm[rows]

    starts = np.r_[0, np.flatnonzero(np.diff(tid)) + 1] if len(tid) else np.zeros(0, np.int64)
    offsets = np.r_[starts, len(tid)].astype(np.int64)
    row_ids = tid[starts]

    # 1:1 by trackId.
    if len(row_ids) != len(mt) or not np.array_equal(row_ids, mt):
        only_rows = np.setdiff1d(row_ids, mt)
        only_meta = np.setdiff1d(mt, row_ids)
        parts = []
        if len(only_rows):
            parts.append(
                f"{len(only_rows)} trackId(s) only in {src_tr.label}: "
                f"{listing([str(t) for t in only_rows[:3]], len(only_rows))}"
            )
        if len(only_meta):
            parts.append(
                f"{len(only_meta)} trackId(s) only in {src_tm.label}: "
                f"{listing([str(t) for t in only_meta[:3]], len(only_meta))}"
            )
        raise TrackMismatchError(
            f"{src_tr.label} and {src_tm.label} do not match 1:1 by trackId: "
            f"{'; '.join(parts)}; each track needs its rows and one meta row",
            file=src_tr.label,
            column="trackId",
            count=len(only_rows) + len(only_meta),
        )

    # Frames contiguous within each track.
    if len(frame) > 1:
        step = np.diff(frame)
        within = np.ones(len(step), bool)
        within[offsets[1:-1] - 1] = False
        bad = np.flatnonzero(within & (step != 1)) + 1
        if len(bad):
            rows = orig(bad)
            places = [
                f"{p} (trackId {t}, frame {f0} after {f1})"
                for p, t, f0, f1 in zip(
                    src_tr.rows(rows), tid[bad], frame[bad], frame[bad - 1], strict=False
                )
            ]
            n_tracks_bad = len(np.unique(tid[bad]))
            raise NonContiguousFramesError(
                f"{src_tr.label}: column frame: {len(bad)} gap(s) or repeat(s) in "
                f"{n_tracks_bad} track(s), at {listing(places, len(bad))}; frames of a track "
                "must increase by 1",
                file=src_tr.label,
                column="frame",
                count=len(bad),
            )

    # numFrames / initialFrame / finalFrame against the rows.
    if len(mt):
        first = frame[offsets[:-1]]
        last = frame[offsets[1:] - 1]
        count = np.diff(offsets)
        for name, expected in (
            ("initialFrame", first),
            ("finalFrame", last),
            ("numFrames", count),
        ):
            got = _np(tm.column(name)).astype(np.int64)
            bad = np.flatnonzero(got != expected)
            if len(bad):
                places = [f"trackId {mt[i]}: {got[i]} vs {expected[i]}" for i in bad[:3]]
                raise TrackMetaInconsistentError(
                    f"{src_tm.label}: column {name} disagrees with the rows of {src_tr.label} "
                    f"for {len(bad)} track(s): {listing(places, len(bad))}; numFrames must be "
                    "finalFrame - initialFrame + 1 and match the track's frames",
                    file=src_tm.label,
                    column=name,
                    count=len(bad),
                )

        life = _np(tr.column("trackLifetime"))
        exp_life = frame - np.repeat(first, count)
        n_bad = int(np.count_nonzero(life != exp_life))
        if n_bad:
            warn.append(f"{src_tr.label}: trackLifetime != frame - initialFrame in {n_bad} row(s)")

    heading = _np(tr.column("heading"))
    n_out = int(np.count_nonzero((heading < 0) | (heading >= 360)))
    if n_out:
        warn.append(f"{src_tr.label}: heading outside [0, 360) deg in {n_out} row(s)")

    # Metadata counts.
    cls = _np(tm.column("class")).astype(str) if len(mt) else np.zeros(0, str)
    derived = {
        "numTracks": len(mt),
        "numVehicles": int(np.isin(cls, list(VEHICLE_CLASSES)).sum()),
        "numVRUs": int(np.isin(cls, list(VRU_CLASSES)).sum()),
        "duration": (float(frame.max()) + 1) / meta["frameRate"] if len(frame) else 0.0,
    }
    if derive_meta:
        for k in DERIVED_META:
            meta.setdefault(k, derived[k])
        meta = coerce_recording_meta(meta, src_rm, required=True)
    if meta["numTracks"] != len(mt):
        warn.append(
            f"{src_rm.label}: numTracks is {meta['numTracks']} but {src_tm.label} has {len(mt)} tracks"
        )

    return Recording(
        recording_meta=meta,
        tracks_meta=_single_chunks(tm),
        tracks=_single_chunks(tr),
        track_offsets=offsets,
        background=background,
        warnings=tuple(warn),
        source=source_dir,
    )
