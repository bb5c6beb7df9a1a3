"""``isgmt-data fit-kde`` end to end on fake β tables (in a temporary working directory)."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "density"))
from betas_factory import make_betas_table, write_betas, write_truth  # noqa: E402

from isgmt_data.cli import run  # noqa: E402
from isgmt_data.density import load_kde, summarize  # noqa: E402


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_default_is_the_deconvolution_of_every_vehicle(workdir, capsys):
    root = workdir / "inD-dataset-v1.1"
    write_truth(root)
    write_betas(workdir / "betas.parquet", make_betas_table(600, seed=0), root=root)
    assert run(["fit-kde", "--bootstrap", "50", "--plot", "k.png", "--posteriors", "post.parquet"]) == 0
    out = capsys.readouterr().out
    kde = load_kde(workdir / "kde.pkl")
    prov = kde.provenance_
    assert prov["fit"]["method"] == "deconvolve" and prov["n_vehicles"] == 600  # every row
    assert prov["fit"]["smoothing"] in prov["fit"]["smoothing_cv"]["kappa"]
    assert prov["fit"]["smoothing_cv"]["folds"] == "recordings"
    unc = kde.uncertainty_
    assert unc["n_replicates"] == 50 and len(unc["x"]) == len(unc["lower"]) == 201
    assert unc["mean"][1] < kde.mean() < unc["mean"][2]
    assert np.all(np.array(unc["lower"]) <= np.array(unc["upper"]))
    line = next(ln for ln in out.splitlines() if ln.startswith("total-variation"))
    assert 0 < float(line.rsplit(":", 1)[1]) < 0.1
    assert "deconvolved from 600 vehicles" in out and "share β<0" in out
    import pandas as pd

    post = pd.read_parquet("post.parquet")
    assert len(post) == 600
    assert (post["beta_posterior_q05"] <= post["beta_posterior_mean"]).all()
    assert (post["beta_posterior_mean"] <= post["beta_posterior_q95"]).all()
    assert Path("k.png").stat().st_size > 10_000
    capsys.readouterr()
    assert run(["inspect", "kde.pkl"]) == 0
    shown = capsys.readouterr().out
    assert "deconvolution" in shown and "share β<0" in shown and "bootstrap" in shown


def test_kde_method_chain_from_extract_output(workdir, capsys):
    root = workdir / "inD-dataset-v1.1"
    write_truth(root)
    write_betas(workdir / "betas.parquet", make_betas_table(600, seed=0), root=root)
    assert run(["fit-kde", "--method", "kde"]) == 0
    out = capsys.readouterr().out
    kde = load_kde(workdir / "kde.pkl")
    assert kde.support_ == (-1.0, 3.0) and kde.boundary == "reflect" and kde.bandwidth == "scott"
    prov = kde.provenance_
    assert prov["location"] == "heckstrasse" and prov["recordings"] == [30, 31, 32]
    assert prov["n_vehicles"] == kde.samples_.size
    assert prov["n_vehicles"] + prov["n_left_out"] == 600
    assert f"used {kde.samples_.size}" in out and "4 nan beta" in out and "not identifiable" in out
    line = next(ln for ln in out.splitlines() if ln.startswith("total-variation"))
    tv = float(line.rsplit(":", 1)[1])
    assert 0 < tv < 0.1  # 570 samples of a smooth density


def test_plot_grid_pooling_and_options(workdir, capsys):
    from PIL import Image

    a = write_betas(workdir / "a.parquet", make_betas_table(150, seed=1))
    b = write_betas(workdir / "b.parquet", make_betas_table(150, seed=2, recordings=(40, 41)))
    code = run(
        [
            "fit-kde",
            str(a),
            str(b),
            "--out",
            "out/dens.pkl",
            "--bandwidth",
            "0.2",
            "--support",
            "-1,3",
            "--boundary",
            "truncate",
            "--plot",
            "out/kde.png",
            "--grid-json",
            "out/grid.json",
            "--weights",
            "se",
            "--keep-all",
            "--method",
            "kde",
        ]
    )
    assert code == 0, capsys.readouterr().err
    kde = load_kde("out/dens.pkl")
    assert kde.bandwidth_ == 0.2 and kde.boundary == "truncate"
    assert kde.provenance_["recordings"] == [30, 31, 32, 40, 41]
    assert kde.samples_.size == 300 - 2 * 4 and len(kde.provenance_["inputs"]) == 2
    assert not np.allclose(kde.weights_, kde.weights_[0])  # SE weights
    img = Image.open("out/kde.png")
    assert img.format == "PNG" and img.size[0] > 400
    grid = json.loads(Path("out/grid.json").read_text())
    assert len(grid["x"]) == 512 and grid["x"][0] == -1.0
    np.testing.assert_allclose(grid["density"], kde.pdf(grid["x"]), rtol=1e-12)


def test_holdout_recordings_write_train_and_test(workdir, capsys):
    write_betas(workdir / "betas.parquet", make_betas_table(400, seed=3))
    assert run(["fit-kde", "--holdout-recordings", "31,32", "--grid-json", "g.json"]) == 0
    train, test = load_kde("kde.pkl"), load_kde("kde-test.pkl")
    assert train.provenance_["recordings"] == [30] and test.provenance_["recordings"] == [31, 32]
    assert train.provenance_["part"] == "train" and test.provenance_["part"] == "test"
    assert (
        train.provenance_["split"]["test_recordings"]
        == test.provenance_["split"]["test_recordings"]
    )
    assert Path("g.json").exists() and Path("g-test.json").exists()
    out = capsys.readouterr().out
    assert "training density" in out and "test density" in out
    # No ground truth known for this input: no TV line.
    assert "total-variation" not in out


def test_holdout_with_truth_reports_both_distances(workdir, capsys):
    root = workdir / "root"
    write_truth(root)
    write_betas(workdir / "betas.parquet", make_betas_table(400, seed=10), root=root)
    assert run(["fit-kde", "--holdout-recordings", "32"]) == 0
    out = capsys.readouterr().out
    tvs = [float(ln.rsplit(":", 1)[1]) for ln in out.splitlines() if "total-variation" in ln]
    assert len(tvs) == 2 and all(0 < t < 0.2 for t in tvs)


def test_holdout_fraction_is_seeded(workdir):
    write_betas(
        workdir / "betas.parquet", make_betas_table(400, recordings=tuple(range(8)), seed=4)
    )
    args = ["fit-kde", "--holdout-fraction", "0.25", "--seed", "3", "--method", "kde"]
    assert run([*args, "-o", "a.pkl"]) == 0
    assert run([*args, "-o", "b.pkl"]) == 0
    ta, tb = load_kde("a-test.pkl"), load_kde("b-test.pkl")
    assert ta.provenance_["recordings"] == tb.provenance_["recordings"]
    assert len(ta.provenance_["recordings"]) == 2
    np.testing.assert_array_equal(ta.samples_, tb.samples_)


def test_split_train_eval_test_writes_three_disjoint_kdes(workdir, capsys):
    write_betas(
        workdir / "betas.parquet", make_betas_table(500, recordings=tuple(range(10)), seed=7)
    )
    args = ["fit-kde", "--split", "train,eval,test", "--split-fractions", "0.6,0.2,0.2",
            "--bootstrap", "20"]
    assert run([*args, "--grid-json", "kde/g.json"]) == 0  # --out defaults to the folder kde/
    kdes = {p: load_kde(f"kde/kde-{p}.pkl") for p in ("train", "eval", "test")}
    assert not Path("kde.pkl").exists()
    recs = {p: set(k.provenance_["recordings"]) for p, k in kdes.items()}
    assert [len(recs[p]) for p in ("train", "eval", "test")] == [6, 2, 2]
    assert not (recs["train"] & recs["eval"] or recs["train"] & recs["test"]
                or recs["eval"] & recs["test"])
    assert {k.provenance_["part"] for k in kdes.values()} == {"train", "eval", "test"}
    assert kdes["eval"].provenance_["split"]["test_recordings"] == sorted(
        f"inD/heckstrasse/{r}" for r in recs["test"])
    assert all(Path(f"kde/g-{p}.json").exists() for p in ("train", "eval", "test"))
    manifest = json.loads(Path("kde/split.json").read_text())
    assert {p: set(m["recordings"]) for p, m in manifest["parts"].items()} == recs
    assert manifest["parts"]["test"]["file"] == "kde-test.pkl"
    out = capsys.readouterr().out
    assert "training density" in out and "evaluation density" in out and "test density" in out
    # the same seed, the same recordings
    assert run([*args, "-o", "b"]) == 0
    np.testing.assert_array_equal(load_kde("b/kde-eval.pkl").weights_, kdes["eval"].weights_)
    assert json.loads(Path("b/split.json").read_text())["parts"] == manifest["parts"]
    assert sorted(p.name for p in workdir.iterdir()) == ["b", "betas.parquet", "kde"]  # no leftovers


def test_split_by_time_splits_a_single_recording(workdir, capsys):
    table = make_betas_table(600, recordings=(0,), seed=8)
    table["initialFrame"] = np.arange(len(table)) * 200  # one vehicle every 8 s
    write_betas(workdir / "betas.parquet", table)
    args = ["fit-kde", "--split", "train,eval,test", "--method", "kde", "--out", "kde"]
    assert run(args) == 2  # by recording, one recording cannot make three parts
    assert "--split-by time" in capsys.readouterr().err
    assert run([*args, "--split-by", "time"]) == 0
    manifest = json.loads(Path("kde/split.json").read_text())
    assert manifest["split"]["by"] == "time"
    n = {p: m["n_vehicles"] for p, m in manifest["parts"].items()}
    # equal thirds of the span, one vehicle every 8 s: equal thirds of the usable vehicles
    assert sum(n.values()) > 500 and max(n.values()) - min(n.values()) <= 0.1 * sum(n.values()) / 3
    blocks = sorted(tuple(manifest["split"][f"{p}_frames"]["inD/heckstrasse/0"]) for p in n)
    assert blocks[0][0] < blocks[0][1] == blocks[1][0] and blocks[1][1] == blocks[2][0]
    capsys.readouterr()
    for bad, needle in ((["--split-by", "vehicle"], "recording or time"),
                        (["fit-kde", "--split-by", "time", "-o", "k.pkl"], "--split-by needs --split")):
        assert run(bad if bad[0] == "fit-kde" else [*args, "--overwrite", *bad]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and needle in err


SPLIT = ["fit-kde", "--split", "train,eval,test", "--method", "kde", "--out", "parts"]


def _folder_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_split_folder_is_refused_when_finished_unless_overwrite(workdir, capsys):
    write_betas(workdir / "betas.parquet", make_betas_table(300, recordings=tuple(range(6)), seed=3))
    assert run(SPLIT) == 0
    before = _folder_bytes(workdir / "parts")
    capsys.readouterr()
    assert run(SPLIT) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "holds a finished split; pass --overwrite" in err
    assert _folder_bytes(workdir / "parts") == before
    # another seed, replaced as a whole
    assert run([*SPLIT, "--seed", "1", "--overwrite"]) == 0
    after = _folder_bytes(workdir / "parts")
    assert set(after) == set(before) and after["kde-test.pkl"] != before["kde-test.pkl"]
    assert sorted(p.name for p in workdir.iterdir()) == ["betas.parquet", "parts"]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--out", "kde.pkl"], "with --split, --out names the folder"),
        (["--out", "other"], "not a fit-kde --split"),
        (["--out", "parts", "--plot", "k.png"], "give --plot parts/k.png"),
        (["--out", "parts", "--grid-json", "elsewhere/g.json"], "give --grid-json parts/g.json"),
        (["--out", "parts", "--holdout-fraction", "0.3"], "not both"),
        (["--overwrite"], "--overwrite goes with --split"),
    ],
)
def test_split_output_errors_before_any_work(workdir, capsys, monkeypatch, args, needle):
    from isgmt_data.density import fit as fitlib

    write_betas(workdir / "betas.parquet", make_betas_table(60, seed=6))
    (workdir / "other").mkdir()
    (workdir / "other" / "mine.txt").write_text("not a split")
    split = [] if "--overwrite" in args else ["--split", "train,eval,test"]

    def no_work(*a, **k):
        raise AssertionError("the betas were read before the outputs were checked")

    monkeypatch.setattr(fitlib, "read_betas", no_work)
    assert run(["fit-kde", *split, *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err
    assert (workdir / "other" / "mine.txt").read_text() == "not a split"


def test_interrupted_split_leaves_the_old_split_whole(workdir, capsys, monkeypatch):
    """Stopped while writing the second part: the old folder is untouched, nothing is left."""
    from isgmt_data.cli.common import Interrupted
    from isgmt_data.density import artifact

    write_betas(workdir / "betas.parquet", make_betas_table(300, recordings=tuple(range(6)), seed=3))
    assert run(SPLIT) == 0
    before = _folder_bytes(workdir / "parts")
    save = artifact.save_kde
    calls = []

    def save_then_stop(kde, path, *a, **k):
        calls.append(Path(path))
        if len(calls) == 2:
            raise Interrupted(2)  # what the SIGINT handler raises
        return save(kde, path, *a, **k)

    monkeypatch.setattr(artifact, "save_kde", save_then_stop)
    capsys.readouterr()
    assert run([*SPLIT, "--seed", "1", "--overwrite"]) == 130
    err = capsys.readouterr().err
    assert "interrupted (SIGINT); nothing written" in err
    assert calls[0].parent != workdir / "parts"  # the parts were written elsewhere
    assert _folder_bytes(workdir / "parts") == before
    assert sorted(p.name for p in workdir.iterdir()) == ["betas.parquet", "parts"]


def test_a_killed_split_leaves_a_staging_folder_the_next_run_removes(workdir, capsys):
    write_betas(workdir / "betas.parquet", make_betas_table(300, recordings=tuple(range(6)), seed=3))
    stale = workdir / ".parts.abcd1234.partial"  # what a SIGKILL during the writes leaves
    stale.mkdir()
    (stale / "kde-train.pkl").write_bytes(b"half")
    assert run(SPLIT) == 0
    err = capsys.readouterr().err
    assert f"note: removed {stale.name}, left by an interrupted run of --out parts" in err
    assert not stale.exists()
    assert load_kde("parts/kde-train.pkl").provenance_["part"] == "train"


def test_explicit_truth_and_cv(workdir, capsys):
    truth = write_truth(workdir / "gt")
    write_betas(workdir / "betas.parquet", make_betas_table(300, seed=5))
    assert run(["fit-kde", "--truth", str(truth), "--bandwidth", "cv", "--plot", "k.png",
                "--method", "kde"]) == 0
    out = capsys.readouterr().out
    assert "total-variation distance" in out and "(cv)" in out
    assert Path("k.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    ("args", "setup", "needle"),
    [
        ([], None, "betas.parquet not found"),
        (["--bandwidth", "wide"], "ok", "--bandwidth"),
        (["--support", "3,-1"], "ok", "--support"),
        (["--boundary", "mirror"], "ok", "--boundary"),
        (["--weights", "magic"], "ok", "--weights"),
        (["--holdout-recordings", "31", "--holdout-fraction", "0.5"], "ok", "not both"),
        (["--holdout-recordings", "99"], "ok", "not in the input"),
        (["--split", "train,eval,test", "--holdout-fraction", "0.5"], "ok", "not both"),
        (["--split", "train,dev"], "ok", "distinct parts"),
        (["--split-fractions", "0.5,0.5"], "ok", "needs --split"),
        (["--split", "train,eval,test", "--split-fractions", "a,b,c"], "ok", "comma-separated"),
        (["--truth", "missing.json"], "ok", "missing.json"),
        ([], "nocols", "missing column(s) beta_se"),
        (["--method", "kde"], "allnan", "only 0 usable β among 60 rows (nan beta: 60)"),
        (["--method", "kde"], "one", "only 1 usable β among 60 rows"),
        ([], "empty", "empty"),
        (["--method", "npmle"], "ok", "--method must be one of deconvolve, kde, paper"),
        (["--support", "none"], "ok", "--method deconvolve needs a finite --support"),
        (["--method", "kde", "--posteriors", "p.parquet"], "ok", "--posteriors needs --method deconvolve"),
        ([], "nocurves", "no loglik_curve column"),
    ],
)
def test_bad_input_exit_2_one_line(workdir, capsys, args, setup, needle):
    df = make_betas_table(60, seed=6)
    if setup == "nocols":
        df = df.drop(columns=["beta_se"])
    elif setup == "allnan":
        df["beta"] = np.nan
    elif setup == "empty":
        df = df.iloc[:0]
    elif setup == "nocurves":
        df = df.drop(columns=["loglik_curve"])
    elif setup == "one":  # a single identifiable vehicle: say how many and what to do
        df["identifiable"] = False
        df.loc[df.index[0], ["identifiable", "converged"]] = True
        df.loc[df.index[0], "beta"] = 0.5
    if setup is not None:
        write_betas(workdir / "betas.parquet", df)
    assert run(["fit-kde", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("isgmt-data: error:")
    assert needle in err
    if setup in ("allnan", "one"):
        assert "longer or more recordings" in err
    assert "Traceback" not in err
    # Nothing written on failure.
    assert not Path("kde.pkl").exists()


def test_summary_of_the_written_artifact(workdir):
    write_betas(workdir / "betas.parquet", make_betas_table(200, seed=7))
    assert run(["fit-kde", "--method", "kde"]) == 0
    d = summarize("kde.pkl")
    assert d["n"] == d["provenance"]["n_vehicles"] and d["uncertainty"] is None
    assert d["quantiles"]["5"] < d["quantiles"]["50"] < d["quantiles"]["95"]


def test_inspect_delegates_to_summarize(workdir, capsys):
    if importlib.util.find_spec("isgmt_data.cli.inspect") is None:
        pytest.skip("the inspect command (another module) is not in the tree yet")
    write_betas(workdir / "betas.parquet", make_betas_table(200, seed=8))
    assert run(["fit-kde"]) == 0
    capsys.readouterr()
    assert run(["inspect", "kde.pkl", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["n"] == summarize("kde.pkl")["n"]
    assert run(["inspect", "kde.pkl"]) == 0
    assert "heckstrasse" in capsys.readouterr().out


def test_cv_tie_warning_is_one_note_line(workdir, capsys):
    df = make_betas_table(200, seed=9)
    df.loc[df.index[:40], "beta"] = -1.0  # β̂ clipped at the bound
    write_betas(workdir / "betas.parquet", df)
    assert run(["fit-kde", "--bandwidth", "cv", "--method", "kde"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("note (all): bandwidth='cv'")


def test_real_chain_synth_extract_fit_kde(workdir, capsys, monkeypatch):
    """The actual chain on a tiny synthetic recording: metadata → ground truth → TV."""
    monkeypatch.setenv("ISGMT_CACHE_DIR", str(workdir / "cache"))
    from isgmt_data.synth import generate_dataset

    root = generate_dataset(
        workdir / "ds",
        dataset="inD",
        location="heckstrasse",
        n_recordings=1,
        duration_s=120,
        seed=0,
    )
    assert (
        run(["extract", "--dataset", "inD", "--location", "heckstrasse", "--root", str(root)]) == 0
    )
    capsys.readouterr()
    assert run(["fit-kde", "--plot", "kde.png", "--bootstrap", "20"]) == 0
    out = capsys.readouterr().out
    assert "total-variation distance to the ground truth" in out
    assert str(root / "groundtruth" / "density.json") in out
    kde = load_kde("kde.pkl")
    assert kde.provenance_["location"] == "heckstrasse" and kde.provenance_["recordings"] == [30]
    meta = kde.provenance_["inputs"][0]["metadata"]
    # no host path in kde.pkl: the input by name and sha256, the root left out
    assert "isgmt.root" not in meta and meta["isgmt.lambda"] > 0
    assert kde.provenance_["inputs"][0]["name"] == "betas.parquet"
    assert str(workdir).encode() not in Path("kde.pkl").read_bytes()


def test_same_betas_in_two_folders_give_the_same_hash(workdir, capsys):
    """The kde.pkl hash covers the content only: not the time, not the host path (issue 12)."""
    (workdir / "a").mkdir()
    write_betas(workdir / "a" / "betas.parquet", make_betas_table(200, seed=3))
    (workdir / "b").mkdir()
    (workdir / "b" / "betas.parquet").write_bytes((workdir / "a" / "betas.parquet").read_bytes())
    assert run(["fit-kde", "a/betas.parquet", "--out", "a/kde.pkl"]) == 0
    assert run(["fit-kde", str(workdir / "b" / "betas.parquet"), "--out", "b/kde.pkl"]) == 0
    ha, hb = (summarize(workdir / d / "kde.pkl")["content_sha256"] for d in "ab")
    assert ha == hb
    assert str(workdir).encode() not in (workdir / "b" / "kde.pkl").read_bytes()


def test_paper_method_is_the_kde_of_every_finite_beta(workdir, capsys):
    write_betas(workdir / "betas.parquet", make_betas_table(300, seed=11))
    assert run(["fit-kde", "--method", "paper"]) == 0
    kde = load_kde("kde.pkl")
    assert kde.samples_.size == 300 - 4  # only the NaN β̂ left out
    assert kde.provenance_["fit"]["method"] == "paper" and kde.provenance_["fit"]["keep_all"]
