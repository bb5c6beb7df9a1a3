"""``isgmt-train gep|gis|nep|ceis`` and ``evaluate``: error paths and a tiny end-to-end run."""

from __future__ import annotations

import csv
import json

import pytest

from isgmt_train.cli import run

NAT = "normal:1.5,0.5"
RATE_FIELDS = {"p", "se", "sd", "ci90", "ci95", "rel_half_width90", "raw", "raw_ci95", "n_events"}


@pytest.fixture(autouse=True)
def _one_torch_thread(one_torch_thread):
    """Every test here runs torch on one thread (fixture in tests/conftest.py)."""


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    errors = [ln for ln in err if ln.startswith("isgmt-train: error:")]
    assert len(errors) == 1, err
    assert "Traceback" not in "\n".join(err)
    return errors[0]


@pytest.mark.parametrize("argv, match", [
    (["gep"], "--natural"),
    (["gis", "--natural", "gauss:1,2"], "not a density spec"),
    (["nep", "--natural", "missing/kde.pkl"], "not found"),
    (["ceis", "--natural", NAT, "--scenario", "highway"], "unknown scenario"),
    (["ceis", "--natural", NAT, "--natural-eval", "gauss:1,2"], "not a density spec"),
    (["ceis", "--natural", NAT, "--natural-train", "missing/kde-train.pkl"], "not found"),
    (["ceis", "--natural", NAT, "--drop-after", "0"], "drop_after"),
    (["ceis", "--natural", NAT, "--family", "gmm"], "--family"),
    (["ceis", "--natural", NAT, "--family", "mixture", "--components", "0"], "--components"),
    (["gep", "--natural", NAT, "--checkpoint-every", "-1"], "--checkpoint-every"),
    (["gep", "--natural", NAT, "--social", "no/such/social.zip"], "no such file"),
    (["evaluate", "--natural", NAT], "--ego"),
    (["evaluate", "--ego", "no/such/ego.pt", "--natural", NAT], "not found"),
    (["evaluate", "--ego", "made-elsewhere.zip", "--natural", NAT], "import-sb3"),
    (["import-sb3", "no/such.zip", "--scenario", "t-intersection", "--out", "x"], "no such file"),
    (["evaluate", "--ego", "x.zip", "--natural", NAT, "--episodes", "1"], "--episodes"),
    (["evaluate", "--ego", "x.zip", "--natural", NAT, "--family", "gmm"], "--family"),
    (["evaluate", "--ego", "x.zip", "--natural", NAT, "--alpha", "1"], "--alpha"),
    (["evaluate", "--ego", "x.zip", "--natural", NAT, "--rule", "lowest"], "--rule"),
    (["evaluate", "--ego", "always-fast", "--natural", NAT, "--sigma", "wide"], "--sigma must be a positive number or 'natural'"),
])
def test_bad_input_exits_2_with_one_line(argv, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run(argv) == 2
    assert match in _one_error_line(capsys)
    assert not (tmp_path / "runs").exists()


def test_a_file_that_is_not_a_social_policy_is_refused_clearly(tmp_path, capsys):
    f = tmp_path / "social.zip"
    f.write_bytes(b"")
    assert run(["gep", "--natural", NAT, "--social", str(f)]) == 2
    assert "sidecar" in _one_error_line(capsys)


def test_gep_train_then_evaluate(tmp_path, capsys):
    pol = tmp_path / "gep"
    assert run(["gep", "--natural", NAT, "--timesteps", "512", "--n-envs", "8",
                "--seed", "1", "--out", str(pol)]) == 0
    assert "env steps/s" in capsys.readouterr().out
    side = json.loads((pol / "ego.json").read_text())
    assert side["scheme"] == "gep" and side["training_distribution"]["weighted"] is False
    assert {"scenario", "training_distribution", "seed", "steps", "package_version"} <= set(side)

    def evaluate(out):
        code = run(["evaluate", "--ego", str(pol / "ego.pt"), "--natural", NAT, "--episodes", "60",
                    "--ce-episodes", "30", "--max-iter", "2", "--seed", "5", "--out", str(out)])
        assert code == 0
        return json.loads((out / "report.json").read_text())

    rep = evaluate(tmp_path / "ev")
    printed = capsys.readouterr().out
    assert "SR" in printed and "CR" in printed and "TR" in printed and "ESS" in printed
    est = rep["estimate"]
    # SPEC §4: rates with se, 90/95 % CIs, relative half-width, raw rates; ESS, max share, counts
    for name in ("success", "collision", "timeout", "success_complement"):
        assert RATE_FIELDS <= set(est[name])
    assert {"ess", "max_weight_share", "n_episodes", "n_episodes_total"} <= set(est)
    n_ce = rep["ce"]["n_adaptation"]
    assert est["n_episodes"] == 60 and est["n_episodes_total"] == 60 + n_ce and n_ce in (30, 60)
    assert len(rep["ce"]["mu_path"]) == rep["ce"]["n_iter"] + 1
    assert rep["scenario"] == "t-intersection" and rep["policy"]["scheme"] == "gep"
    total = sum(est[k]["n_events"] for k in ("success", "collision", "timeout"))
    assert total == 60
    for f in ("metrics.csv", "ce_mu.png", "weights.png", "estimates.png"):
        assert (tmp_path / "ev" / f).stat().st_size > 0
    rows = list(csv.DictReader((tmp_path / "ev" / "metrics.csv").open()))
    assert [r["rate"] for r in rows] == ["SR", "CR", "TR", "SR_direct"]
    assert [r["outcome"] for r in rows] == ["success_complement", "collision", "timeout", "success"]
    assert float(rows[1]["p"]) == pytest.approx(est["collision"]["p"])
    # the console's SR is metrics.csv's SR, labelled as the complement
    assert f"{float(rows[0]['p']):.4g}" in printed and "SR (compl.)" in printed
    assert "CE stopped" in printed or "CE hit the iteration cap" in printed
    assert (tmp_path / "ev" / "ce_mu.png").read_bytes()[:4] == b"\x89PNG"

    # same seed → same β draws and the same estimates
    rep2 = evaluate(tmp_path / "ev2")
    assert rep2["estimate"] == rep["estimate"] and rep2["ce"]["mu_path"] == rep["ce"]["mu_path"]


def test_ceis_with_a_data_split(tmp_path, capsys):
    out = tmp_path / "ceis"
    argv = ["ceis", "--natural", NAT, "--natural-train", "normal:1.4,0.5",
            "--natural-eval", "normal:1.6,0.5", "--timesteps", "512", "--n-envs", "8",
            "--iterations", "2", "--pretrain-timesteps", "256", "--ce-episodes", "20",
            "--ce-final-episodes", "30", "--ce-max-iter", "1", "--check-episodes", "10",
            "--seed", "2", "--out", str(out)]
    assert run(argv) == 0
    printed = capsys.readouterr().out
    assert "p_0 = truncnormal:" in printed and "k=2:" in printed and "90% CI" in printed
    assert "drives all three" not in printed
    doc = json.loads((out / "ceis.json").read_text())
    assert doc["densities"] == {"train": "normal:1.4,0.5", "eval": "normal:1.6,0.5", "test": NAT,
                                "shared": False, "note": doc["densities"]["note"]}
    h = doc["iterations"][0]
    # training weights use p_train, the CE searches p_eval, the reported estimates p_test
    assert h["trained_on"]["p_nat"] == "normal:1.4,0.5"
    assert h["ce"]["settings"]["alpha"] == 0.1
    assert h["estimate"] != h["estimate_eval"]
    for f in ("ego.pt", "ego.json", "ceis.png", "training.png"):
        assert (out / f).stat().st_size > 0


def test_ceis_defaults_are_the_papers():
    import typer.main

    from isgmt_train.cli._app import app

    cmd = typer.main.get_command(app).commands["ceis"]
    defaults = {p.name: p.default for p in cmd.params}
    assert defaults["timesteps"] == 10_000_000 and defaults["iterations"] == 3
    assert defaults["ce_episodes"] == 1000 and defaults["ce_final_episodes"] == 5000
    assert defaults["defensive"] == 0.1 and defaults["drop_after"] == 2


def test_evaluate_a_scripted_ego(tmp_path, capsys):
    out = tmp_path / "ev"
    assert run(["evaluate", "--ego", "scripted-careful", "--natural", NAT, "--episodes", "30",
                "--ce-episodes", "20", "--max-iter", "1", "--time-limit", "6", "--out", str(out)]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["ego"] == "scripted-careful" and rep["ego_kind"] == "scripted"
    assert rep["settings"]["ego_actions"] == "scripted" and rep["settings"]["collision_measure"] == "ttc"
    assert "scripted-careful policy" in capsys.readouterr().out
    # its default social traffic is the shipped meta-policy, in the dynamics it was trained in
    assert rep["policy"]["social"] == "default" and rep["sim_options"]["diverge_leaders"] is True
    assert run(["evaluate", "--ego", "scripted-careful", "--natural", NAT, "--episodes", "30", "--ce-episodes",
                "20", "--max-iter", "1", "--time-limit", "6", "--social", "scripted", "--out", str(tmp_path / "evs")]) == 0
    reps = json.loads((tmp_path / "evs" / "report.json").read_text())
    assert reps["policy"]["social"] == "scripted" and "diverge_leaders" not in reps["sim_options"]
    capsys.readouterr()
    assert run(["evaluate", "--ego", "scripted-careful", "--natural", NAT, "--social", str(tmp_path / "no.pt"),
                "--out", str(tmp_path / "evx")]) == 2
    assert "pass 'default', 'scripted'" in _one_error_line(capsys)
    # the path-conflict closeness is an option of the criticality, recorded in the report
    assert run(["evaluate", "--ego", "always-fast", "--natural", NAT, "--episodes", "20",
                "--ce-episodes", "20", "--max-iter", "1", "--time-limit", "6", "--collision-measure",
                "conflict-ttc", "--out", str(tmp_path / "ev2")]) == 0
    rep2 = json.loads((tmp_path / "ev2" / "report.json").read_text())
    assert rep2["settings"]["collision_measure"] == "conflict-ttc"
    capsys.readouterr()
    assert run(["evaluate", "--ego", "always-fast", "--natural", NAT, "--collision-measure", "gap",
                "--out", str(tmp_path / "ev3")]) == 2
    assert "--collision-measure must be one of ttc, conflict-ttc" in _one_error_line(capsys)
    # a file brings its own scenario: --scenario with a file is refused
    assert run(["evaluate", "--ego", str(tmp_path / "ego.pt"), "--natural", NAT, "--scenario",
                "roundabout"]) == 2
    assert "scripted --ego only" in _one_error_line(capsys)
