"""Write a :class:`Recording` in the exact published levelX layout.

``XX_recordingMeta.csv``, ``XX_tracksMeta.csv``, ``XX_tracks.csv`` (two-digit ids,
published header order, ids and frames as integers, declared float columns with a fixed
number of decimals, 4 by default) and ``XX_background.png`` when the recording has one.
Numbers are formatted column-wise with Arrow kernels, never row by row. Every file is
written atomically.

Round trip: reading what this wrote and writing it again gives the same bytes, and
read → write → read gives an equal :class:`Recording` for values with at most
``decimals`` decimals (everything this writer produced; ``decimals=None`` writes the
shortest exact representation, so the round trip holds for any values).
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from isgmt_data._atomic import atomic_path
from isgmt_data.ingest.recording import Recording
from isgmt_data.ingest.schema import TRACKS_COLUMNS, TRACKS_META_COLUMNS, recording_file, to_numpy


def format_float(value: float) -> str:
    """Shortest exact text of a metadata float; integral values without ``.0`` (``25``)."""
    if math.isfinite(value) and value.is_integer() and abs(value) < 1e16:
        return f"{value:.0f}"  # keeps the sign of -0.0 ("-0"), which reads back exactly
    return repr(float(value))


def _fixed_decimals(values: np.ndarray, decimals: int) -> pa.Array:
    """Text of ``values`` with exactly ``decimals`` decimals (``-1.2300``), vectorised."""
    scale = 10**decimals
    q = np.rint(values * scale)
    finite = np.isfinite(q) & (np.abs(q) < 2**62)
    qi = np.where(finite, q, 0).astype(np.int64)
    a = np.abs(qi)
    text = pa.array(a // scale).cast(pa.string())
    if decimals > 0:
        frac = pc.utf8_lpad(pa.array(a % scale).cast(pa.string()), decimals, "0")
        text = pc.binary_join_element_wise(text, frac, ".")
    sign = pc.if_else(pa.array(qi < 0), "-", "")
    text = pc.binary_join_element_wise(sign, text, "")
    if not finite.all():
        # NaN / inf (only possible outside the finite-checked columns), or huge values.
        other = pa.array(values).cast(pa.string())
        text = pc.if_else(pa.array(finite), text, other)
    return text


def _text_column(col: pa.ChunkedArray, declared: bool, decimals: int | None) -> pa.Array:
    arr = col.combine_chunks() if isinstance(col, pa.ChunkedArray) else col
    if pa.types.is_floating(arr.type):
        if declared and decimals is not None:
            return _fixed_decimals(to_numpy(arr).astype(np.float64, copy=False), decimals)
        return arr.cast(pa.float64()).cast(pa.string())
    if pa.types.is_string(arr.type) or pa.types.is_large_string(arr.type):
        return arr.cast(pa.string())
    return arr.cast(pa.string())


def _write_table(
    path: Path, table: pa.Table, schema: dict[str, pa.DataType], decimals: int | None
) -> None:
    names = table.column_names
    text = pa.table({n: _text_column(table.column(n), n in schema, decimals) for n in names})
    with atomic_path(path) as tmp:
        with pa.OSFile(str(tmp), "wb") as out:
            out.write((",".join(names) + "\n").encode())
            if text.num_rows:
                pacsv.write_csv(
                    text,
                    out,
                    write_options=pacsv.WriteOptions(
                        include_header=False, quoting_style="none", batch_size=1 << 16
                    ),
                )


def _write_recording_meta(path: Path, meta: dict) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(meta))
    w.writerow([format_float(v) if isinstance(v, float) else str(v) for v in meta.values()])
    with atomic_path(path) as tmp:
        tmp.write_text(buf.getvalue(), encoding="utf-8")


def write_recording(
    data_dir: str | os.PathLike[str], recording: Recording, *, decimals: int | None = 4
) -> None:
    """Write ``recording`` as ``XX_recordingMeta.csv``, ``XX_tracksMeta.csv``,
    ``XX_tracks.csv`` (and ``XX_background.png`` when present) into ``data_dir``.

    Parameters
    ----------
    data_dir : path-like
        Target folder (created when missing); existing files of the same recording are
        replaced atomically.
    recording : Recording
        What to write.
    decimals : int or None
        Decimals of the published float columns of tracks / tracksMeta (4 as in the
        levelX files); ``None`` writes the shortest text that reads back exactly.
        Metadata floats and extra float columns always use the shortest exact text.
    """
    data_dir = Path(data_dir)
    data_dir.mkdir(parents=True, exist_ok=True)
    rid = recording.recording_id
    _write_recording_meta(recording_file(data_dir, rid, "recording_meta"), recording.recording_meta)
    _write_table(
        recording_file(data_dir, rid, "tracks_meta"),
        recording.tracks_meta,
        TRACKS_META_COLUMNS,
        decimals,
    )
    _write_table(
        recording_file(data_dir, rid, "tracks"), recording.tracks, TRACKS_COLUMNS, decimals
    )
    if recording.background is not None:
        from PIL import Image

        with atomic_path(recording_file(data_dir, rid, "background")) as tmp:
            Image.fromarray(np.ascontiguousarray(recording.background)).save(tmp, format="PNG")
