"""β tables → density: reading, filtering, split by recording, SE weights, provenance."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

# Test helpers live beside this file (pytest runs in importlib mode: no rootdir on sys.path).
sys.path.insert(0, str(Path(__file__).parent))
from betas_factory import make_betas_table, write_betas, write_truth  # noqa: E402

from isgmt_data.density import fit as fitlib  # noqa: E402
from isgmt_data.density.kde import se_weights  # noqa: E402
from isgmt_data.errors import InputError, MissingInputError  # noqa: E402


def test_read_pools_tables_with_hash_and_metadata(tmp_path):
    a = write_betas(tmp_path / "a.parquet", make_betas_table(50, seed=1), root=tmp_path)
    b = write_betas(
        tmp_path / "b.parquet", make_betas_table(70, recordings=(0, 1), seed=2, location="aseag")
    )
    table, inputs = fitlib.read_betas([a, b])
    assert len(table) == 120 and sorted(table["source"].unique()) == [0, 1]
    assert inputs[0]["metadata"]["isgmt.lambda"] == 12.5
    assert inputs[0]["metadata"]["isgmt.irl"]["max_iter"] == 50
    assert inputs[0]["metadata"]["isgmt.root"] == str(tmp_path)
    assert "pandas" not in inputs[0]["metadata"]
    import hashlib

    assert inputs[1]["sha256"] == hashlib.sha256(b.read_bytes()).hexdigest()


def test_missing_columns_are_named_with_the_file(tmp_path):
    df = make_betas_table(20).drop(columns=["beta_se", "converged"])
    path = write_betas(tmp_path / "betas.parquet", df)
    with pytest.raises(InputError, match=r"betas.parquet: missing column\(s\) beta_se, converged"):
        fitlib.read_betas([path])


def test_missing_and_non_parquet_files(tmp_path):
    with pytest.raises(MissingInputError, match="extract"):
        fitlib.read_betas([tmp_path / "nope.parquet"])
    bad = tmp_path / "bad.parquet"
    bad.write_text("beta\n1.0\n")
    with pytest.raises(InputError, match="not a readable parquet"):
        fitlib.read_betas([bad])


def test_selection_counts_each_reason():
    df = make_betas_table(200, seed=3)
    df.loc[10, "beta"] = 3.5  # outside the support
    sel = fitlib.select_betas(df, support=(-1, 3))
    finite = df["beta"].notna()
    ident, conv = df["identifiable"], df["converged"]
    assert sel.left_out["nan_beta"] == 4
    assert sel.left_out["not_identifiable"] == int((finite & ~ident).sum())
    assert sel.left_out["not_converged"] == int((finite & ident & ~conv).sum())
    assert sel.left_out["outside_support"] == int(ident[10] and conv[10])
    assert sel.n_used + sel.n_left_out == 200
    assert sel.table["identifiable"].all() and sel.table["converged"].all()
    keep = fitlib.select_betas(df, keep_all=True)
    assert keep.n_used == 196 and set(keep.left_out) == {"nan_beta"}


@pytest.mark.parametrize("kind", ["empty", "all_nan", "all_filtered"])
def test_empty_or_all_nan_input(kind):
    df = make_betas_table(30)
    if kind == "empty":
        df = df.iloc[:0]
        match = "empty"
    elif kind == "all_nan":
        df["beta"] = np.nan
        match = "nan beta: 30"
    else:
        df["identifiable"] = False
        match = "keep-all"
    with pytest.raises(InputError, match=match):
        fitlib.select_betas(df)


def test_split_by_named_recordings_keeps_whole_recordings():
    df = make_betas_table(300, seed=4)
    train, test, info = fitlib.split_by_recording(df, holdout_recordings=[31, 32])
    assert set(test["recordingId"]) == {31, 32} and set(train["recordingId"]) == {30}
    assert len(train) + len(test) == 300
    assert info["test_recordings"] == ["inD/heckstrasse/31", "inD/heckstrasse/32"]
    with pytest.raises(InputError, match="not in the input; recordings present: 30,31,32"):
        fitlib.split_by_recording(df, holdout_recordings=[7])


def test_split_by_fraction_is_seeded_and_disjoint():
    df = make_betas_table(400, recordings=tuple(range(10)), seed=5)
    a = fitlib.split_by_recording(df, holdout_fraction=0.3, seed=1)
    b = fitlib.split_by_recording(df, holdout_fraction=0.3, seed=1)
    c = fitlib.split_by_recording(df, holdout_fraction=0.3, seed=2)
    assert a[2]["test_recordings"] == b[2]["test_recordings"]
    assert len(a[2]["test_recordings"]) == 3
    assert not set(a[2]["test_recordings"]) & set(a[2]["train_recordings"])
    assert a[2]["test_recordings"] != c[2]["test_recordings"]
    with pytest.raises(InputError, match=r"\(0, 1\)"):
        fitlib.split_by_recording(df, holdout_fraction=1.5)
    with pytest.raises(InputError, match="at least 2 recordings"):
        fitlib.split_by_recording(df[df.recordingId == 0], holdout_fraction=0.5)


def test_split_into_three_parts_is_disjoint_seeded_and_complete():
    df = make_betas_table(500, recordings=tuple(range(10)), seed=6)
    rows, info = fitlib.split_into_parts(df, ["train", "eval", "test"], [0.6, 0.2, 0.2], seed=1)
    recs = {p: set(rows[p]["recordingId"]) for p in ("train", "eval", "test")}
    assert [len(recs[p]) for p in ("train", "eval", "test")] == [6, 2, 2]
    assert not (recs["train"] & recs["eval"] or recs["train"] & recs["test"]
                or recs["eval"] & recs["test"])
    assert sum(len(r) for r in rows.values()) == 500
    assert info["parts"] == ["train", "eval", "test"] and len(info["eval_recordings"]) == 2
    again, _ = fitlib.split_into_parts(df, ["train", "eval", "test"], [0.6, 0.2, 0.2], seed=1)
    assert all(rows[p].equals(again[p]) for p in rows)
    other, _ = fitlib.split_into_parts(df, ["train", "eval", "test"], [0.6, 0.2, 0.2], seed=2)
    assert set(other["test"]["recordingId"]) != recs["test"]
    # equal shares by default; every part gets a recording even when a share rounds to 0
    rows3, _ = fitlib.split_into_parts(df[df.recordingId < 3], ["train", "eval", "test"],
                                       [0.9, 0.05, 0.05])
    assert all(rows3[p]["recordingId"].nunique() == 1 for p in rows3)
    with pytest.raises(InputError, match="at least 3 recordings"):
        fitlib.split_into_parts(df[df.recordingId < 2], ["train", "eval", "test"])
    with pytest.raises(InputError, match="distinct parts"):
        fitlib.split_into_parts(df, ["train", "train"])
    with pytest.raises(InputError, match="positive numbers"):
        fitlib.split_into_parts(df, ["train", "test"], [1.0, 0.0])


def test_split_by_time_cuts_each_recording_into_contiguous_seeded_blocks():
    df = make_betas_table(600, recordings=(0,), seed=7)
    rng = np.random.default_rng(0)
    df["initialFrame"] = np.sort(rng.integers(0, 135_000, len(df)))  # 5400 s at 25 Hz
    rows, info = fitlib.split_into_parts(df, ["train", "eval", "test"], [0.6, 0.2, 0.2], seed=1,
                                         by="time")
    assert sum(len(r) for r in rows.values()) == len(df) and info["by"] == "time"
    spans = {p: (rows[p]["initialFrame"].min(), rows[p]["initialFrame"].max()) for p in rows}
    # contiguous, non-overlapping blocks whose lengths follow the fractions
    lo_sorted = sorted(spans.values())
    assert all(a[1] < b[0] for a, b in zip(lo_sorted, lo_sorted[1:], strict=False))
    width = {p: np.diff(info[f"{p}_frames"]["inD/heckstrasse/0"])[0] for p in rows}
    total = df["initialFrame"].max() + 1 - df["initialFrame"].min()
    assert abs(width["train"] / total - 0.6) < 1e-3 and abs(width["test"] / total - 0.2) < 1e-3
    for p in rows:  # every row lies in its part's recorded frame range
        a, b = info[f"{p}_frames"]["inD/heckstrasse/0"]
        assert ((rows[p]["initialFrame"] >= a) & (rows[p]["initialFrame"] < b)).all()
    again, _ = fitlib.split_into_parts(df, ["train", "eval", "test"], [0.6, 0.2, 0.2], seed=1, by="time")
    assert all(rows[p].equals(again[p]) for p in rows)
    orders = {tuple(sorted(spans, key=lambda p: spans[p][0]))}
    for seed in range(2, 8):  # the seed decides which part gets which block
        r, _ = fitlib.split_into_parts(df, ["train", "eval", "test"], [0.6, 0.2, 0.2], seed=seed, by="time")
        orders.add(tuple(sorted(r, key=lambda p: r[p]["initialFrame"].min())))
    assert len(orders) > 1
    with pytest.raises(InputError, match="re-run 'isgmt-data extract'"):
        fitlib.split_into_parts(df.drop(columns="initialFrame"), ["train", "test"], by="time")
    with pytest.raises(InputError, match="recording or time"):
        fitlib.split_into_parts(df, ["train", "test"], by="vehicle")
    with pytest.raises(InputError, match="--split-by time"):  # the by-recording hint
        fitlib.split_into_parts(df, ["train", "eval", "test"])


def test_se_weights_fit_refits_bandwidth_with_weights():
    df = fitlib.select_betas(make_betas_table(300, seed=6), support=(-1, 3)).table
    plain = fitlib.fit_betas(df, support=(-1, 3))
    weighted = fitlib.fit_betas(df, support=(-1, 3), weights="se")
    expected_w = se_weights(df["beta_se"].to_numpy(), plain.bandwidth_)
    np.testing.assert_allclose(weighted.weights_, expected_w, rtol=1e-12)
    # Scott with the weighted effective n: n_eff < n, so the bandwidth differs.
    assert weighted.n_eff_ < plain.n_eff_
    assert weighted.bandwidth_ != plain.bandwidth_
    with pytest.raises(InputError, match="weights"):
        fitlib.fit_betas(df, weights="inverse")


def test_provenance_is_plain_and_complete(tmp_path):
    path = write_betas(tmp_path / "b.parquet", make_betas_table(100, seed=7))
    table, inputs = fitlib.read_betas([path])
    sel = fitlib.select_betas(table)
    prov = fitlib.build_provenance(sel.table, inputs, sel, {"bandwidth": "scott"})
    assert prov["dataset"] == "inD" and prov["location"] == "heckstrasse"
    assert prov["recordings"] == [30, 31, 32] and prov["n_vehicles"] == sel.n_used
    assert prov["inputs"][0]["sha256"] and prov["left_out"]["nan_beta"] == 4
    import json

    json.dumps(prov)


def test_truth_discovery_and_validation(tmp_path):
    root = tmp_path / "root"
    write_truth(root)
    path = write_betas(tmp_path / "b.parquet", make_betas_table(20), root=root)
    _table, inputs = fitlib.read_betas([path])
    found = fitlib.find_truth(inputs)
    assert found == root / "groundtruth" / "density.json"
    truth = fitlib.load_truth(found)
    assert truth["x"].shape == truth["density"].shape == (401,)
    (tmp_path / "bad.json").write_text('{"x": [0, 1], "density": [1]}')
    with pytest.raises(InputError, match="equal length"):
        fitlib.load_truth(tmp_path / "bad.json")
    no_root = write_betas(tmp_path / "c.parquet", make_betas_table(20))
    assert fitlib.find_truth(fitlib.read_betas([no_root])[1]) is None


@pytest.mark.parametrize(
    ("text", "expected"),
    [("-1,3", (-1.0, 3.0)), (" -0.5 , 2 ", (-0.5, 2.0)), ("none", None)],
)
def test_parse_support(text, expected):
    assert fitlib.parse_support(text) == expected


@pytest.mark.parametrize("bad", ["3,-1", "1", "a,b", "1,2,3"])
def test_parse_support_rejects(bad):
    with pytest.raises(InputError, match="--support"):
        fitlib.parse_support(bad)


def test_parse_bandwidth():
    assert fitlib.parse_bandwidth("CV") == "cv"
    assert fitlib.parse_bandwidth("0.25") == 0.25
    for bad in ("0", "-1", "wide", "nan"):
        with pytest.raises(InputError, match="--bandwidth"):
            fitlib.parse_bandwidth(bad)


def test_pooled_dataset_and_location_lists():
    df = pd.concat([make_betas_table(30, seed=1), make_betas_table(30, seed=2, location="aseag")])
    sel = fitlib.select_betas(df)
    prov = fitlib.build_provenance(sel.table, [], sel, {})
    assert prov["location"] == ["aseag", "heckstrasse"] and prov["dataset"] == "inD"
