"""CEIS's ``ce_sigma``: a number, or ``"natural"`` = sd of the evaluation density."""

from __future__ import annotations

import json

import pytest

from isgmt_data.errors import InputError
from isgmt_train.cli import run
from isgmt_train.ego.ceis import train_ceis
from isgmt_train.ego.config import EgoTrainConfig


@pytest.mark.parametrize("bad", ["wide", "", 0.0, -0.5, float("nan")])
def test_ce_sigma_is_a_positive_number_or_natural(bad):
    with pytest.raises(InputError, match="ce_sigma"):
        EgoTrainConfig(scheme="ceis", ce_sigma=bad)
    assert EgoTrainConfig(scheme="ceis", ce_sigma=" Natural ").ce_sigma == "natural"
    assert EgoTrainConfig(scheme="ceis", ce_sigma=0.7).ce_sigma == 0.7


def test_natural_ce_sigma_is_the_sd_of_the_eval_density(tiny_config):
    # p_eval = N(1.6, 0.8²) differs from --natural (σ 0.5) and --natural-train (σ 0.3):
    # every CE Gaussian and every trained-on CE component has σ = 0.8
    cfg = tiny_config(scheme="ceis", iterations=2, timesteps=512, pretrain_timesteps=256,
                      ce_max_iter=1, min_success=0.0, ce_sigma="natural",
                      natural_train="normal:1.4,0.3", natural_eval="normal:1.6,0.8")
    path = train_ceis(cfg)
    doc = json.loads((path.parent / "ceis.json").read_text())
    assert doc["ce_sigma"] == {"setting": "natural", "value": pytest.approx(0.8),
                               "source": "sd of p_eval (the CE searches' density)"}
    assert doc["config"]["ce_sigma"] == "natural"
    for h in doc["iterations"]:
        assert h["ce"]["settings"]["sigma"] == pytest.approx(0.8)
        assert h["ce"]["sigma"] == pytest.approx(0.8)
        ce_parts = [c for c in h["trained_on"]["components"] if c.get("role") != "defensive"]
        assert ce_parts and all(c["sigma"] == pytest.approx(0.8) for c in ce_parts)


def test_a_given_ce_sigma_is_used_as_given(tiny_config):
    cfg = tiny_config(scheme="ceis", iterations=1, timesteps=512, ce_max_iter=1, ce_sigma=0.3)
    path = train_ceis(cfg, p0="normal:1.5,0.5")
    doc = json.loads((path.parent / "ceis.json").read_text())
    assert doc["ce_sigma"] == {"setting": 0.3, "value": 0.3, "source": "given"}
    assert doc["iterations"][0]["ce"]["settings"]["sigma"] == 0.3


def test_cli_ce_sigma_natural_and_a_bad_value(tmp_path, capsys):
    out = tmp_path / "ceis"
    argv = ["ceis", "--natural", "normal:1.5,0.25", "--timesteps", "256", "--n-envs", "8",
            "--iterations", "1", "--p0", "normal:1.5,0.5", "--ce-episodes", "20",
            "--ce-final-episodes", "30", "--ce-max-iter", "1", "--check-episodes", "10",
            "--ce-sigma", "natural", "--out", str(out)]
    assert run(argv) == 0
    assert "CE sigma = 0.25 (sd of p_eval" in capsys.readouterr().out
    doc = json.loads((out / "ceis.json").read_text())
    assert doc["ce_sigma"]["value"] == pytest.approx(0.25)
    assert doc["iterations"][0]["ce"]["settings"]["sigma"] == pytest.approx(0.25)
    assert run(["ceis", "--natural", "normal:1.5,0.25", "--ce-sigma", "wide",
                "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "--ce-sigma must be a positive number or 'natural'" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()
