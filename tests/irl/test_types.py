"""``betas.parquet``, the β table: written and read in one place (``irl.types``)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from isgmt_data.errors import InputError, MissingInputError
from isgmt_data.irl.types import (
    BETA_TABLE_COLUMNS,
    BETA_TABLE_ROOT_KEY,
    BETAS_COLUMNS,
    decode_betas_metadata,
    read_betas_file,
    read_betas_metadata,
    write_betas,
)


def _table(n: int = 5) -> pd.DataFrame:
    rng = np.random.default_rng(0)
    return pd.DataFrame(
        {
            "dataset": pd.array(["inD"] * n, dtype="string"),
            "location": pd.array(["heckstrasse"] * n, dtype="string"),
            "recordingId": np.full(n, 30, np.int64),
            "trackId": np.arange(n, dtype=np.int64),
            "class": pd.array(["car"] * n, dtype="string"),
            "beta": rng.uniform(-1, 3, n),
            "beta_se": rng.uniform(0.1, 0.3, n),
            "n_decisions": np.full(n, 12, np.int64),
            "identifiable": np.ones(n, bool),
            "converged": np.ones(n, bool),
            "finite_root": np.ones(n, bool),
            "at_bound": np.zeros(n, bool),
        }
    )


def test_round_trip_keeps_rows_types_and_provenance(tmp_path):
    table = _table()
    prov = {"lambda": np.float64(12.5), "recordings": np.array([30]), "root": tmp_path, "irl": {"k": 9},
            "seconds": {"read": 0.123}}
    path = write_betas(table[list(reversed(BETAS_COLUMNS))], tmp_path / "sub" / "betas.parquet", prov)
    arrow = pq.read_table(path)
    assert tuple(arrow.column_names) == BETAS_COLUMNS  # written in the declared order
    assert arrow.schema.field("recordingId").type == pa.int64()
    assert arrow.schema.field("class").type == pa.string()
    # the root relative to the file's folder, no host path; timings left out of the file
    assert json.loads(arrow.schema.metadata[BETA_TABLE_ROOT_KEY.encode()]) == ".."
    assert str(tmp_path).encode() not in path.read_bytes() and b"seconds" not in path.read_bytes()
    back, meta = read_betas_file(path)
    pd.testing.assert_frame_equal(back[list(BETAS_COLUMNS)], table, check_dtype=False)
    assert meta["isgmt.lambda"] == 12.5 and meta["isgmt.recordings"] == [30]
    assert "pandas" not in meta
    assert read_betas_metadata(path) == {"lambda": 12.5, "recordings": [30], "root": "..", "irl": {"k": 9}}


def test_identical_provenance_writes_identical_bytes(tmp_path):
    """Timings differ between identical runs; they stay out of the file (issue 12)."""
    table = _table()
    a = write_betas(table, tmp_path / "a" / "betas.parquet", {"root": tmp_path, "seconds": {"read": 1.0}})
    b = write_betas(table, tmp_path / "b" / "betas.parquet", {"root": tmp_path, "seconds": {"read": 2.5}})
    assert a.read_bytes() == b.read_bytes()


def test_metadata_decoding_keeps_text_that_is_not_json():
    raw = {b"pandas": b"{}", b"ARROW:schema": b"x", b"isgmt.root": b"/data/inD", b"isgmt.lambda": b"3.5"}
    assert decode_betas_metadata(raw) == {"isgmt.root": "/data/inD", "isgmt.lambda": 3.5}
    assert decode_betas_metadata(None) == {}


def test_missing_columns_are_all_named_with_the_file(tmp_path):
    path = tmp_path / "b.parquet"
    pq.write_table(pa.Table.from_pandas(_table().drop(columns=["beta_se", "converged"])), path)
    with pytest.raises(InputError, match=r"b.parquet: missing column\(s\) beta_se, converged; a β table needs dataset"):
        read_betas_file(path)


def test_columns_of_the_wrong_kind_are_named_with_their_type(tmp_path):
    df = _table()
    df["beta"] = df["beta"].astype(str)
    df["identifiable"] = df["identifiable"].astype(np.int64)
    path = tmp_path / "b.parquet"
    pq.write_table(pa.Table.from_pandas(df), path)
    with pytest.raises(InputError, match=r"b.parquet: column\(s\) of the wrong type: beta \((large_)?string, needs float64\), identifiable \(int64, needs bool\)"):
        read_betas_file(path)


def test_narrower_numbers_and_empty_tables_pass(tmp_path):
    arrow = pa.Table.from_pandas(_table(), preserve_index=False)
    narrow = arrow.set_column(2, "recordingId", arrow.column("recordingId").cast(pa.int32()))
    narrow = narrow.set_column(5, "beta", arrow.column("beta").cast(pa.float32()))
    pq.write_table(narrow, tmp_path / "narrow.parquet")
    assert len(read_betas_file(tmp_path / "narrow.parquet")[0]) == 5
    empty = pa.table({name: pa.nulls(0) for name, _ in BETA_TABLE_COLUMNS})
    pq.write_table(empty, tmp_path / "empty.parquet")
    assert len(read_betas_file(tmp_path / "empty.parquet")[0]) == 0


def test_missing_and_unreadable_files(tmp_path):
    for read in (read_betas_file, read_betas_metadata):
        with pytest.raises(MissingInputError, match="nope.parquet not found; run 'isgmt-data extract'"):
            read(tmp_path / "nope.parquet")
    bad = tmp_path / "bad.parquet"
    bad.write_text("beta\n1.0\n")
    for read in (read_betas_file, read_betas_metadata):
        with pytest.raises(InputError, match="bad.parquet: not a readable parquet"):
            read(bad)
