"""Validation of a recording's three raw tables, before the ``Recording`` is assembled.

:func:`validate_tables` runs the checks in a fixed order; the first failing check raises
its own :class:`~isgmt_data.ingest.errors.RecordingFormatError` subclass naming the file
(or table), the column, the first few offending places and how many there are. Rows out
of trackId order are sorted (stably, with a warning) rather than refused. Every check is
vectorised.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa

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
    to_numpy,
)

__all__ = [
    "DERIVED_META",
    "Source",
    "ValidTables",
    "coerce_recording_meta",
    "typed_table",
    "validate_tables",
]

#: Metadata :func:`validate_tables` derives from the rows when asked (``derive_meta``).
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


def typed_table(table: pa.Table, schema: dict[str, pa.DataType], source: Source) -> pa.Table:
    """Published columns first with declared types, then extras; refuse missing/null.

    Parameters
    ----------
    table : pyarrow.Table
        A parsed or in-memory table.
    schema : dict of str to pyarrow.DataType
        Its published columns (:data:`~isgmt_data.ingest.schema.TRACKS_COLUMNS` or
        :data:`~isgmt_data.ingest.schema.TRACKS_META_COLUMNS`).
    source : Source
        For messages.

    Returns
    -------
    pyarrow.Table
        The published columns cast to their declared types, then the extra columns.

    Raises
    ------
    MissingColumnError, NonNumericValueError
    """
    names = table.column_names
    MissingColumnError.check(names, schema, source.label)
    cols, fields = [], []
    for name, typ in schema.items():
        col = table.column(name)
        if col.null_count:
            rows = np.flatnonzero(to_numpy(col.is_null()))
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


@dataclass(frozen=True)
class ValidTables:
    """A recording's tables after :func:`validate_tables`: typed, ordered and consistent.

    Attributes
    ----------
    recording_meta : dict
        Typed recordingMeta (:func:`coerce_recording_meta`).
    tracks_meta : pyarrow.Table
        Declared types, one row per track, ascending trackId.
    tracks : pyarrow.Table
        Declared types, rows grouped by trackId, frames contiguous within a track.
    track_offsets : ndarray of shape (n_tracks + 1,), int64
        Track ``i`` is rows ``track_offsets[i]:track_offsets[i + 1]`` of ``tracks``.
    warnings : tuple of str
        The caller's findings, then this validation's (sorted rows, trackLifetime and
        heading anomalies, a numTracks that disagrees with the rows).
    """

    recording_meta: dict[str, Any]
    tracks_meta: pa.Table
    tracks: pa.Table
    track_offsets: np.ndarray
    warnings: tuple[str, ...]


def _check_identity_meta(meta: Mapping[str, Any], src_rm: Source) -> None:
    """The recordingMeta values every later check needs."""
    for must in ("recordingId", "locationId", "frameRate"):
        if must not in meta:
            raise MissingColumnError(
                f"{src_rm.label}: missing {must}", file=src_rm.label, column=must
            )


def _check_finite(tr: pa.Table, src_tr: Source) -> None:
    """Positions, heading and velocities are finite."""
    for name in FINITE_COLUMNS:
        v = to_numpy(tr.column(name))
        if not np.isfinite(v).all():
            rows = np.flatnonzero(~np.isfinite(v))
            tid = to_numpy(tr.column("trackId"))[rows[:3]]
            places = [f"{p} (trackId {t})" for p, t in zip(src_tr.rows(rows), tid, strict=False)]
            raise NonFiniteValueError(
                f"{src_tr.label}: column {name}: {len(rows)} NaN/inf value(s) at "
                f"{listing(places, len(rows))}; positions, heading and velocities must be finite",
                file=src_tr.label,
                column=name,
                count=len(rows),
            )


def _check_recording_ids(
    rid: int,
    file_recording_id: int | None,
    tables: tuple[tuple[Source, pa.Table], ...],
    src_rm: Source,
) -> None:
    """recordingId agrees between the three files (and the file name)."""
    if file_recording_id is not None and file_recording_id != rid:
        raise RecordingIdMismatchError(
            f"{src_rm.label}: recordingId {rid} differs from the file name's {file_recording_id:02d}; "
            "rename the files or fix recordingId",
            file=src_rm.label,
            column="recordingId",
        )
    for src, table in tables:
        ids = to_numpy(table.column("recordingId"))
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


def _sorted_tracks_meta(tm: pa.Table, src_tm: Source, warn: list[str]) -> tuple[pa.Table, np.ndarray]:
    """tracksMeta in ascending trackId order (sorted with a warning), refusing repeats.

    Returns the table and its trackIds as int64.
    """
    mt = to_numpy(tm.column("trackId")).astype(np.int64)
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
    return tm, mt


def _grouped_tracks(
    tr: pa.Table, src_tr: Source, warn: list[str]
) -> tuple[pa.Table, np.ndarray, np.ndarray, np.ndarray | None]:
    """tracks grouped by trackId (sorted stably by trackId then frame when not, with a warning).

    Returns the table, its trackId and frame columns in the new order, and the
    permutation applied (None when the rows were grouped already), which maps rows back
    to their place in the input for messages.
    """
    # int32 views of the Arrow buffers: no copies of the two largest int columns.
    tid = to_numpy(tr.column("trackId"))
    frame = to_numpy(tr.column("frame"))
    perm = None
    if len(tid) > 1 and np.any(np.diff(tid) < 0):
        perm = np.lexsort((frame, tid))
        tr = tr.take(pa.array(perm))
        tid, frame = tid[perm], frame[perm]
        warn.append(f"{src_tr.label}: rows not grouped by trackId; sorted by trackId and frame")
    return tr, tid, frame, perm


def _check_one_to_one(row_ids: np.ndarray, mt: np.ndarray, src_tr: Source, src_tm: Source) -> None:
    """Every track has rows and exactly one meta row, matched by trackId."""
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


def _check_contiguous_frames(
    tid: np.ndarray, frame: np.ndarray, offsets: np.ndarray, perm: np.ndarray | None, src_tr: Source
) -> None:
    """Frames increase by exactly 1 within each track."""
    if len(frame) > 1:
        step = np.diff(frame)
        within = np.ones(len(step), bool)
        within[offsets[1:-1] - 1] = False
        bad = np.flatnonzero(within & (step != 1)) + 1
        if len(bad):
            rows = bad if perm is None else perm[bad]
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


def _check_track_meta(
    tm: pa.Table,
    tr: pa.Table,
    mt: np.ndarray,
    frame: np.ndarray,
    offsets: np.ndarray,
    src_tm: Source,
    src_tr: Source,
    warn: list[str],
) -> None:
    """numFrames / initialFrame / finalFrame against the rows; trackLifetime (a warning)."""
    if not len(mt):
        return
    first = frame[offsets[:-1]]
    last = frame[offsets[1:] - 1]
    count = np.diff(offsets)
    for name, expected in (
        ("initialFrame", first),
        ("finalFrame", last),
        ("numFrames", count),
    ):
        got = to_numpy(tm.column(name)).astype(np.int64)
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

    life = to_numpy(tr.column("trackLifetime"))
    exp_life = frame - np.repeat(first, count)
    n_bad = int(np.count_nonzero(life != exp_life))
    if n_bad:
        warn.append(f"{src_tr.label}: trackLifetime != frame - initialFrame in {n_bad} row(s)")


def _derived_meta(tm: pa.Table, mt: np.ndarray, frame: np.ndarray, frame_rate: float) -> dict[str, Any]:
    """The :data:`DERIVED_META` values the rows imply (duration [s] at ``frame_rate`` [Hz])."""
    cls = to_numpy(tm.column("class")).astype(str) if len(mt) else np.zeros(0, str)
    return {
        "numTracks": len(mt),
        "numVehicles": int(np.isin(cls, list(VEHICLE_CLASSES)).sum()),
        "numVRUs": int(np.isin(cls, list(VRU_CLASSES)).sum()),
        "duration": (float(frame.max()) + 1) / frame_rate if len(frame) else 0.0,
    }


def validate_tables(
    recording_meta: Mapping[str, Any],
    tracks_meta: pa.Table,
    tracks: pa.Table,
    *,
    sources: tuple[Source, Source, Source] = (
        Source("recordingMeta"),
        Source("tracksMeta"),
        Source("tracks"),
    ),
    warnings: tuple[str, ...] = (),
    derive_meta: bool = False,
    file_recording_id: int | None = None,
) -> ValidTables:
    """Check the three tables of a recording against the levelX format and each other.

    Checks, in order (each failure its own :class:`RecordingFormatError` subclass, listing
    the first few places and the count): missing columns and empty values, non-finite
    positions/heading/velocities, recordingId agreement, tracksMeta duplicates, 1:1
    trackIds between tracks and tracksMeta, contiguous frames, numFrames / initialFrame /
    finalFrame against the rows. Rows not grouped by trackId are stably sorted (a
    warning).

    Parameters
    ----------
    recording_meta : mapping
        Raw or typed recordingMeta row.
    tracks_meta, tracks : pyarrow.Table
        Parsed tables (types are cast to the declared ones).
    sources : (Source, Source, Source)
        Names of recordingMeta, tracksMeta and tracks for messages.
    warnings : tuple of str
        Findings of the caller (e.g. the reader) to keep.
    derive_meta : bool
        Fill missing ``numTracks``, ``numVehicles``, ``numVRUs``, ``duration`` from rows.
    file_recording_id : int, optional
        Recording id in the file names, checked against the contents.

    Returns
    -------
    ValidTables

    Raises
    ------
    RecordingFormatError
        The first failing check (see :mod:`isgmt_data.ingest.errors`).
    """
    src_rm, src_tm, src_tr = sources
    warn = list(warnings)
    meta = coerce_recording_meta(
        {k: v for k, v in recording_meta.items()}, src_rm, required=not derive_meta
    )
    _check_identity_meta(meta, src_rm)
    tm = typed_table(tracks_meta, TRACKS_META_COLUMNS, src_tm)
    tr = typed_table(tracks, TRACKS_COLUMNS, src_tr)
    _check_finite(tr, src_tr)
    rid = meta["recordingId"]
    _check_recording_ids(rid, file_recording_id, ((src_tm, tm), (src_tr, tr)), src_rm)
    tm, mt = _sorted_tracks_meta(tm, src_tm, warn)
    tr, tid, frame, perm = _grouped_tracks(tr, src_tr, warn)

    starts = np.r_[0, np.flatnonzero(np.diff(tid)) + 1] if len(tid) else np.zeros(0, np.int64)
    offsets = np.r_[starts, len(tid)].astype(np.int64)
    _check_one_to_one(tid[starts], mt, src_tr, src_tm)
    _check_contiguous_frames(tid, frame, offsets, perm, src_tr)
    _check_track_meta(tm, tr, mt, frame, offsets, src_tm, src_tr, warn)

    heading = to_numpy(tr.column("heading"))
    n_out = int(np.count_nonzero((heading < 0) | (heading >= 360)))
    if n_out:
        warn.append(f"{src_tr.label}: heading outside [0, 360) deg in {n_out} row(s)")

    derived = _derived_meta(tm, mt, frame, meta["frameRate"])
    if derive_meta:
        for k in DERIVED_META:
            meta.setdefault(k, derived[k])
        meta = coerce_recording_meta(meta, src_rm, required=True)
    if meta["numTracks"] != len(mt):
        warn.append(
            f"{src_rm.label}: numTracks is {meta['numTracks']} but {src_tm.label} has {len(mt)} tracks"
        )
    return ValidTables(
        recording_meta=meta, tracks_meta=tm, tracks=tr, track_offsets=offsets, warnings=tuple(warn)
    )
