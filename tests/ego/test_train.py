"""PPO training: sidecar fields, atomic save, seeding, config validation, CEIS rounds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from isgmt_data.errors import InputError
from isgmt_train.ego import ceis as ceis_mod
from isgmt_train.ego.ceis import train_ceis
from isgmt_train.ego.config import EgoTrainConfig
from isgmt_train.ego.train import train_ego
from isgmt_train.evaluation.policy_files import load_policy

SIDECAR_FIELDS = {"scenario", "training_distribution", "seed", "steps", "package_version",
                  "wall_time_s", "scheme", "natural", "sim_options", "steps_per_s", "config"}


def _params(model):
    return np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])


def test_gis_train_saves_policy_and_sidecar(tiny_config):
    cfg = tiny_config(scheme="gis")
    path = train_ego(cfg)
    assert path.name == "ego.zip" and path.is_file()
    meta = json.loads(path.with_suffix(".json").read_text())
    assert SIDECAR_FIELDS <= set(meta)
    assert meta["scenario"] == "t-intersection" and meta["seed"] == 3
    assert meta["steps"] >= cfg.timesteps
    td = meta["training_distribution"]
    assert td["scheme"] == "gis" and td["weighted"] and td["p_nat"] == "normal:1.5,0.5"
    assert meta["sim_options"]["time_limit"] == 5.0
    assert meta["steps_per_s"] > 0
    model, meta2 = load_policy(path.parent)  # a folder works too
    assert meta2 == meta
    assert model.num_timesteps == meta["steps"]
    # no temporaries left behind
    assert sorted(p.name for p in path.parent.iterdir()) == ["ego.json", "ego.zip"]


def test_same_seed_same_policy_other_seed_differs(tiny_config, tmp_path):
    a = load_policy(train_ego(tiny_config(out_dir=str(tmp_path / "a"))))[0]
    b = load_policy(train_ego(tiny_config(out_dir=str(tmp_path / "b"))))[0]
    c = load_policy(train_ego(tiny_config(out_dir=str(tmp_path / "c"), seed=4)))[0]
    np.testing.assert_array_equal(_params(a), _params(b))
    assert not np.array_equal(_params(a), _params(c))


def test_interrupted_save_keeps_previous_policy(tiny_config, monkeypatch):
    cfg = tiny_config()
    path = train_ego(cfg)
    before = path.read_bytes(), path.with_suffix(".json").read_bytes()

    def boom(*a, **k):
        raise KeyboardInterrupt

    from isgmt_train.ego import train as train_mod

    monkeypatch.setattr(train_mod, "sidecar_fields", boom)
    with pytest.raises(KeyboardInterrupt):
        train_ego(EgoTrainConfig(**{**cfg.to_dict(), "seed": 9}))
    assert (path.read_bytes(), path.with_suffix(".json").read_bytes()) == before
    assert sorted(p.name for p in path.parent.iterdir()) == ["ego.json", "ego.zip"]


@pytest.mark.parametrize("kw, match", [
    ({"scheme": "xyz"}, "scheme"), ({"timesteps": 0}, "timesteps"), ({"gamma": 1.5}, "gamma"),
    ({"seed": -1}, "seed"), ({"defensive": 1.0}, "defensive"),
])
def test_config_validation(kw, match):
    with pytest.raises(InputError, match=match):
        EgoTrainConfig(**kw)


def test_ceis_two_rounds(tiny_config):
    cfg = tiny_config(scheme="ceis", iterations=2, min_success=0.0)  # keep every proposal
    stages = []
    path = train_ceis(cfg, on_event=lambda s, k, K: stages.append((s, k)))
    assert stages == [("train", 1), ("ce", 1), ("check", 1), ("train", 2), ("ce", 2), ("check", 2)]
    out = path.parent
    assert (out / "iter_1" / "ego.zip").is_file() and (out / "iter_2" / "ego.json").is_file()
    doc = json.loads((out / "ceis.json").read_text())
    it = doc["iterations"]
    assert [h["k"] for h in it] == [1, 2]
    # round 1 trains on p_0 = p_nat (weights 1), round 2 on N(μ*_1, 0.5²)
    assert it[0]["trained_on"]["components"][0]["spec"] == "normal:1.5,0.5"
    assert it[0]["trained_on"]["weight_max"] == pytest.approx(1.0)
    mu1 = it[0]["mu_star"]
    assert it[1]["trained_on"]["components"][0]["mu"] == pytest.approx(mu1)
    assert it[1]["ce"]["mu_path"][0] == pytest.approx(mu1)  # CE starts from μ_{k-1}
    assert len(it[1]["next_training_distribution"]["components"]) == 2
    for h in it:
        assert set(h["estimate"]) >= {"success", "collision", "timeout"}
    meta = json.loads((out / "ego.json").read_text())
    assert meta["scheme"] == "ceis" and meta["ceis_iterations"] == 2
    assert meta["steps"] >= 2 * cfg.timesteps
    assert len(meta["ceis_history"]) == 2


def test_ceis_drops_unlearned_proposals(tiny_config, monkeypatch):
    monkeypatch.setattr(ceis_mod, "_learned", lambda *a, **k: 0.0)  # the ego never learns
    cfg = tiny_config(scheme="ceis", iterations=3, timesteps=256, ce_max_iter=1)
    train_ceis(cfg)
    it = json.loads((Path(cfg.out_dir) / "ceis.json").read_text())["iterations"]
    assert [h["learnable"] for h in it] == [[True], [False, True], [False, False, True]]
    last = it[-1]["next_training_distribution"]
    assert last["dropped"] == [0, 1] and len(last["components"]) == 1
