"""Parse a levelX recording (three CSV files and the background PNG) fast and strictly.

Parsing uses ``pyarrow.csv`` with the declared column types (multi-threaded, no type
inference for published columns, no per-row Python). When pyarrow refuses a file, a
slower diagnosis pass (only on the error path) finds every offending line so the error
names the file, column, line and trackId. No cache here: the front door
:func:`isgmt_data.ingest.load.read_recording` keeps parsed recordings as Parquet
(:mod:`isgmt_data.ingest.cache`) and parses through this module on a miss.
"""

from __future__ import annotations

import csv
import io
import os
import re
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from isgmt_data.errors import InputError, MissingInputError
from isgmt_data.ingest.errors import (
    EmptyFileError,
    MalformedRowError,
    MissingColumnError,
    NonNumericValueError,
    RecordingFormatError,
    TruncatedFileError,
    listing,
)
from isgmt_data.ingest.recording import Recording, build_recording
from isgmt_data.ingest.schema import (
    FILE_SUFFIXES,
    TRACKS_COLUMNS,
    TRACKS_META_COLUMNS,
    recording_file,
)
from isgmt_data.ingest.validation import Source

_FILE_RE = re.compile(r"^(\d+)_(tracks|tracksMeta|recordingMeta|background)\.(csv|png)$")

#: pyarrow block size: large blocks parse faster on big files (fewer chunks to combine).
_BLOCK_SIZE = 1 << 24


def _read_header(path: Path) -> tuple[list[str], int]:
    """Column names of a CSV file and its size [bytes]; refuse empty files."""
    size = path.stat().st_size
    if size == 0:
        raise EmptyFileError(f"{path.name}: the file is empty; download it again", file=path.name)
    with path.open("rb") as fh:
        first = fh.readline(1 << 20)
    text = first.decode("utf-8-sig", errors="replace").strip("\r\n")
    if not text.strip():
        raise EmptyFileError(
            f"{path.name}: no header line; the file should start with the column names",
            file=path.name,
        )
    return [n.strip().strip('"') for n in text.split(",")], size


def _line_table(data: bytes) -> tuple[np.ndarray, np.ndarray, bool]:
    """Start offsets of the lines in ``data``, fields per line, and a trailing newline flag."""
    buf = np.frombuffer(data, dtype=np.uint8)
    nl = np.flatnonzero(buf == 10)
    ends_nl = bool(len(buf) and buf[-1] == 10)
    starts = np.r_[0, nl + 1]
    ends = np.r_[nl, len(buf)]
    if ends_nl:  # the empty piece after the final newline is not a line
        starts, ends = starts[:-1], ends[:-1]
    commas = np.r_[0, np.cumsum(buf == 44)]
    fields = commas[ends] - commas[starts] + 1
    blank = (ends - starts) <= 1  # "" or "\r"
    fields[blank] = 0
    return starts, fields, ends_nl


def _diagnose(path: Path, names: list[str], schema: dict[str, pa.DataType], exc: Exception):
    """Find why pyarrow refused ``path`` and raise the matching RecordingFormatError."""
    data = path.read_bytes()
    _, fields, ends_nl = _line_table(data)
    n = len(names)
    data_fields = fields[1:]
    # Trailing blank lines are harmless; blank lines inside the file are not.
    nonblank = np.flatnonzero(data_fields > 0)
    last = int(nonblank[-1]) if len(nonblank) else -1
    bad = np.flatnonzero((data_fields != n) & (np.arange(len(data_fields)) <= last))
    if len(bad):
        lines = bad + 2
        if len(bad) == 1 and bad[0] == last and not ends_nl:
            raise TruncatedFileError(
                f"{path.name}: line {lines[0]} (the last) has {data_fields[bad[0]]} of {n} "
                "fields; the file is truncated, download or copy it again",
                file=path.name,
            )
        raise MalformedRowError(
            f"{path.name}: {len(bad)} line(s) without {n} fields: "
            f"{listing([f'line {ln} ({data_fields[b]} fields)' for ln, b in zip(lines, bad, strict=False)], len(bad))}",
            file=path.name,
            count=len(bad),
        )
    # Field counts are right, so a value did not convert: find every one of them.
    import pandas as pd

    raw = pacsv.read_csv(
        io.BytesIO(data),
        convert_options=pacsv.ConvertOptions(
            column_types={c: pa.string() for c in names}, strings_can_be_null=False
        ),
    )
    for name in names:
        typ = schema.get(name)
        if typ is None or not (pa.types.is_integer(typ) or pa.types.is_floating(typ)):
            continue
        s = pd.Series(raw.column(name).to_numpy(zero_copy_only=False))
        num = pd.to_numeric(s, errors="coerce").to_numpy(dtype=np.float64)
        if pa.types.is_integer(typ):
            badm = ~np.isfinite(num) | (num != np.round(num))
        else:
            badm = (
                np.isnan(num) & ~s.str.strip().str.lower().isin(["nan", "-nan", "+nan"]).to_numpy()
            )
        rows = np.flatnonzero(badm)
        if len(rows):
            vals = s.to_numpy()[rows[:3]]
            places = [f"line {r + 2} ({v!r})" for r, v in zip(rows, vals, strict=False)]
            if rows[-1] == last and not ends_nl and len(rows) == 1:
                raise TruncatedFileError(
                    f"{path.name}: line {rows[0] + 2} (the last) ends in {vals[0]!r} in column "
                    f"{name}; the file is truncated, download or copy it again",
                    file=path.name,
                    column=name,
                )
            kind = "integer" if pa.types.is_integer(typ) else "number"
            raise NonNumericValueError(
                f"{path.name}: column {name}: {len(rows)} value(s) not a {kind}: "
                f"{listing(places, len(rows))}; fix or remove those lines",
                file=path.name,
                column=name,
                count=len(rows),
            )
    raise RecordingFormatError(f"{path.name}: cannot be parsed ({exc})", file=path.name) from None


def _convert_extras(table: pa.Table, schema: dict[str, pa.DataType]) -> pa.Table:
    """Extra columns (read as text) become int64 or float64 when every value allows it."""
    for i, name in enumerate(table.column_names):
        if name in schema or table.num_rows == 0:  # nothing to tell the type from
            continue
        col = table.column(i)
        for typ in (pa.int64(), pa.float64()):
            try:
                # Only plain decimal text converts; anything else (lists "1;2", "") stays text.
                col2 = pc.cast(col, typ)
            except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
                continue
            table = table.set_column(i, pa.field(name, typ), col2)
            break
    return table


def read_csv_table(path: Path, schema: dict[str, pa.DataType]) -> pa.Table:
    """Parse one levelX CSV file with declared types.

    Parameters
    ----------
    path : Path
        The CSV file.
    schema : dict of str to pyarrow.DataType
        Published columns (all required) and their types; other columns are kept, as
        int64/float64 when all their values are numbers, else as strings.

    Returns
    -------
    pyarrow.Table
        Columns in file order; nulls only where a numeric field is empty.

    Raises
    ------
    MissingInputError, EmptyFileError, MissingColumnError, TruncatedFileError,
    MalformedRowError, NonNumericValueError
    """
    if not path.is_file():
        raise MissingInputError(f"{path}: file not found")
    names, _ = _read_header(path)
    MissingColumnError.check(names, schema, path.name)
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise RecordingFormatError(
            f"{path.name}: column(s) {', '.join(dup)} appear more than once in the header",
            file=path.name,
            column=dup[0],
        )
    types = {n: schema.get(n, pa.string()) for n in names}
    try:
        table = pacsv.read_csv(
            path,
            read_options=pacsv.ReadOptions(block_size=_BLOCK_SIZE, use_threads=True),
            convert_options=pacsv.ConvertOptions(
                column_types=types,
                null_values=[""],
                strings_can_be_null=False,
                quoted_strings_can_be_null=False,
            ),
        )
    except pa.ArrowInvalid as exc:
        _diagnose(path, names, schema, exc)
        raise  # _diagnose always raises; keeps type checkers calm
    # A cut last line can still parse (e.g. "…,0.1" from "…,0.1234" or a missing final
    # field read as empty): an empty field on the last line of a file without a final
    # newline is reported as truncation.
    if table.num_rows:
        with path.open("rb") as fh:
            fh.seek(-1, os.SEEK_END)
            ends_nl = fh.read(1) == b"\n"
        if not ends_nl:
            for name in schema:
                col = table.column(name)
                if col.null_count and col.slice(table.num_rows - 1).null_count:
                    raise TruncatedFileError(
                        f"{path.name}: line {table.num_rows + 1} (the last) has an empty "
                        f"{name}; the file is truncated, download or copy it again",
                        file=path.name,
                        column=name,
                    )
    # Hand over the only reference, so _contiguous can free chunks as it goes.
    holder = [table]
    del table
    return _convert_extras(_contiguous(holder), schema)


def _contiguous(holder: list[pa.Table]) -> pa.Table:
    """The table in ``holder`` (taken out of it) with every column in one chunk.

    Columns are combined one at a time and each chunked original is dropped as soon as
    its copy exists, so the peak is the table plus one column, not twice the table. The
    table comes in a list so that the caller keeps no reference to the chunks.
    """
    table = holder.pop()
    if all(c.num_chunks <= 1 for c in table.columns):
        return table
    schema = table.schema
    columns = list(table.columns)
    del table  # now ``columns`` owns the chunks
    for i in range(len(columns)):
        col = columns[i]
        columns[i] = None  # type: ignore[call-overload]
        columns[i] = pa.chunked_array([col.combine_chunks()], type=col.type)
        del col
    return pa.Table.from_arrays(columns, schema=schema)


def read_recording_meta(path: Path) -> dict[str, str]:
    """The single data row of ``XX_recordingMeta.csv`` as column → text."""
    if not path.is_file():
        raise MissingInputError(f"{path}: file not found")
    names, _ = _read_header(path)
    raw = path.read_bytes()
    text = raw.decode("utf-8-sig")
    rows = [r for r in csv.reader(io.StringIO(text)) if any(f.strip() for f in r)]
    data = rows[1:]
    if not data:
        raise EmptyFileError(
            f"{path.name}: header but no data row; recordingMeta has exactly one row",
            file=path.name,
        )
    if len(data) > 1:
        raise MalformedRowError(
            f"{path.name}: {len(data)} data rows; recordingMeta has exactly one row",
            file=path.name,
            count=len(data),
        )
    row = data[0]
    if len(row) != len(names):
        if not raw.endswith(b"\n") and len(row) < len(names):
            raise TruncatedFileError(
                f"{path.name}: line 2 (the last) has {len(row)} of {len(names)} fields; the "
                "file is truncated, download or copy it again",
                file=path.name,
            )
        raise MalformedRowError(
            f"{path.name}: line 2 has {len(row)} fields but the header {len(names)}",
            file=path.name,
        )
    return {k: v.strip() for k, v in zip(names, row, strict=True)}


def read_background(path: Path) -> np.ndarray:
    """The background PNG as an (H, W, 3) uint8 array."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("RGB"))
    except OSError as exc:
        raise RecordingFormatError(
            f"{path.name}: not a readable image ({exc}); remove or replace it", file=path.name
        ) from None


def resolve_recording(
    data_dir: str | os.PathLike[str], recording_id: int | None
) -> tuple[Path, int]:
    """Folder and id of a recording from a folder + id, or a path to one of its files.

    Parameters
    ----------
    data_dir : path-like
        The ``data/`` folder, or any file of the recording (``07_tracks.csv``, …).
    recording_id : int, optional
        Required when ``data_dir`` is a folder holding several recordings.

    Returns
    -------
    (Path, int)
    """
    p = Path(data_dir)
    if p.is_file() or _FILE_RE.match(p.name):
        m = _FILE_RE.match(p.name)
        if not m:
            raise InputError(
                f"{p}: not a levelX recording file (expected e.g. 07_tracks.csv, "
                "07_tracksMeta.csv, 07_recordingMeta.csv)"
            )
        rid = int(m.group(1))
        if recording_id is not None and int(recording_id) != rid:
            raise InputError(f"{p}: belongs to recording {rid:02d}, not {int(recording_id):02d}")
        return p.parent, rid
    if not p.is_dir():
        raise MissingInputError(f"{p}: no such folder")
    if recording_id is None:
        ids = sorted(
            {
                int(m.group(1))
                for f in os.listdir(p)
                if (m := _FILE_RE.match(f)) and m.group(2) == "tracks"
            }
        )
        if len(ids) != 1:
            raise InputError(
                f"{p}: holds {len(ids)} recordings; pass a recording id "
                f"({', '.join(f'{i:02d}' for i in ids[:10])})"
            )
        return p, ids[0]
    return p, int(recording_id)


def parse_recording(data_dir: Path, recording_id: int, *, background: bool = True) -> Recording:
    """Parse and validate a recording from its CSV files, without the cache."""
    rid = int(recording_id)
    paths = {k: recording_file(data_dir, rid, k) for k in FILE_SUFFIXES}
    missing = [p.name for k, p in paths.items() if k != "background" and not p.is_file()]
    if missing:
        raise MissingInputError(
            f"{data_dir}: recording {rid:02d} lacks {', '.join(missing)}; a recording needs "
            "XX_tracks.csv, XX_tracksMeta.csv and XX_recordingMeta.csv"
        )
    meta = read_recording_meta(paths["recording_meta"])
    tracks_meta = read_csv_table(paths["tracks_meta"], TRACKS_META_COLUMNS)
    tracks = read_csv_table(paths["tracks"], TRACKS_COLUMNS)
    warnings: list[str] = []
    bg = None
    if paths["background"].is_file():
        if background:
            bg = read_background(paths["background"])
    else:
        warnings.append(f"no background image ({paths['background'].name})")
    return build_recording(
        meta,
        tracks_meta,
        tracks,
        background=bg,
        sources=(
            Source(paths["recording_meta"].name, 2),
            Source(paths["tracks_meta"].name, 2),
            Source(paths["tracks"].name, 2),
        ),
        warnings=tuple(warnings),
        file_recording_id=rid,
        source_dir=str(data_dir),
    )
