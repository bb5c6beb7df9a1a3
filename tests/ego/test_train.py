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


def _params(policy):
    return np.concatenate([p.detach().numpy().ravel() for p in policy.parameters()])


def test_gis_train_saves_policy_and_sidecar(tiny_config):
    cfg = tiny_config(scheme="gis")
    path = train_ego(cfg)
    assert path.name == "ego.pt" and path.is_file()
    meta = json.loads(path.with_suffix(".json").read_text())
    assert SIDECAR_FIELDS <= set(meta)
    assert meta["scenario"] == "t-intersection" and meta["seed"] == 3
    assert meta["steps"] >= cfg.timesteps
    td = meta["training_distribution"]
    assert td["scheme"] == "gis" and td["weighted"] and td["p_nat"] == "normal:1.5,0.5"
    assert meta["sim_options"]["time_limit"] == 5.0
    assert meta["steps_per_s"] > 0
    assert meta["natural_source"] == {"spec": "normal:1.5,0.5"}  # a spec: as written
    policy, meta2 = load_policy(path.parent)  # a folder works too
    assert meta2 == meta and meta["kind"] == "ego" and meta["network"]["activation"] == "tanh"
    assert len(_params(policy)) > 0
    # no temporaries left behind; the learning curve beside the policy
    assert sorted(p.name for p in path.parent.iterdir()) == ["ego.json", "ego.pt", "training.png"]
    assert (path.parent / "training.png").read_bytes()[:4] == b"\x89PNG"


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
    assert sorted(p.name for p in path.parent.iterdir()) == ["ego.json", "ego.pt", "training.png"]


@pytest.mark.parametrize("kw, match", [
    ({"scheme": "xyz"}, "scheme"), ({"timesteps": 0}, "timesteps"), ({"gamma": 1.5}, "gamma"),
    ({"seed": -1}, "seed"), ({"defensive": 1.0}, "defensive"), ({"drop_after": 0}, "drop_after"),
    ({"timesteps": 100, "pretrain_timesteps": 100}, "pretrain_timesteps"),
])
def test_config_validation(kw, match):
    with pytest.raises(InputError, match=match):
        EgoTrainConfig(**kw)


def test_paper_defaults():
    cfg = EgoTrainConfig()
    assert (cfg.timesteps, cfg.iterations, cfg.ce_episodes, cfg.ce_final_episodes) == (
        10_000_000, 3, 1000, 5000)
    assert (cfg.defensive, cfg.drop_after, cfg.pretrain_steps) == (0.1, 2, 1_000_000)


def test_ceis_p0_from_a_nep_pretraining(tiny_config):
    cfg = tiny_config(scheme="ceis", iterations=2, min_success=0.0, timesteps=512,
                      pretrain_timesteps=256)
    stages = []
    path = train_ceis(cfg, on_event=lambda s, k, K: stages.append((s, k)))
    assert stages == [("pretrain", 0), ("ce", 0), ("train", 1), ("ce", 1), ("check", 1),
                      ("train", 2), ("ce", 2), ("check", 2)]
    out = path.parent
    assert (out / "iter_1" / "ego.pt").is_file() and (out / "iter_2" / "ego.json").is_file()
    for f in ("ceis.png", "training.png"):
        assert (out / f).read_bytes()[:4] == b"\x89PNG"
    doc = json.loads((out / "ceis.json").read_text())
    p0, it = doc["p0"], doc["iterations"]
    assert [h["k"] for h in it] == [1, 2]
    # p_0 = N(μ*_0, σ²) of the pre-trained policy, plus the defensive α·p_nat
    assert p0["pretrain_steps"] == 256 and p0["in_later_mixtures"] is False
    comps = it[0]["trained_on"]["components"]
    assert comps[0]["mu"] == pytest.approx(p0["mu_star_0"]) and comps[0]["sigma"] == 0.5
    assert comps[1]["role"] == "defensive" and comps[1]["weight"] == pytest.approx(0.1)
    assert it[0]["ce"]["mu_path"][0] == pytest.approx(p0["mu_star_0"])  # μ_0 = μ*_0
    # the pre-training is part of round 1's budget: K · timesteps in all
    assert p0["pretrain_steps"] + it[0]["train_steps"] == 512
    meta = json.loads((out / "ego.json").read_text())
    assert meta["steps"] == doc["steps_total"] == 2 * 512
    mu1 = it[0]["mu_star"]
    assert it[1]["trained_on"]["components"][0]["mu"] == pytest.approx(mu1)
    assert it[1]["ce"]["mu_path"][0] == pytest.approx(mu1)  # CE starts from μ_{k-1}
    # p_2 = q_1, q_2 and the defensive part; p_0 is not in it
    nxt = it[1]["next_training_distribution"]["components"]
    assert len(nxt) == 3 and nxt[-1]["role"] == "defensive"
    assert doc["densities"]["shared"] is True and "drives" in doc["densities"]["note"]
    for h in it:
        assert set(h["estimate"]) >= {"success", "collision", "timeout", "rates"}
        lo, hi = h["estimate"]["rates"]["CR"]["ci90"]
        assert lo <= h["estimate"]["collision"] <= hi
    assert meta["scheme"] == "ceis" and meta["ceis_iterations"] == 2
    assert len(meta["ceis_history"]) == 2


def test_ceis_training_weights_bounded_by_the_defensive_part(tiny_config):
    cfg = tiny_config(scheme="ceis", iterations=1, timesteps=512, ce_max_iter=1)
    path = train_ceis(cfg, p0="normal:-0.8,0.3")  # far from p_nat = N(1.5, 0.5²)
    h = json.loads((path.parent / "ceis.json").read_text())["iterations"][0]
    td, tw = h["trained_on"], h["train_weights"]
    assert td["weight_bound"] == pytest.approx(10.0)
    assert td["weight_max"] <= 10.0 + 1e-9
    assert tw["n"] > 0 and tw["max"] <= 10.0 + 1e-9 and 0 < tw["ess_fraction"] <= 1
    # without the defensive part the same p_0 gives weights beyond 1e4
    from isgmt_data.density import load_density
    from isgmt_train.ego.schemes import TrainingDistribution

    bare = TrainingDistribution.ceis(load_density(cfg.natural), [load_density("normal:-0.8,0.3")])
    assert bare.weight_range()[1] > 1e4
    # ESS/n under p_0 draws: about α with the defensive part, far below without it
    assert 0.05 < h["trained_on_ess_fraction"] <= 1 and bare.ess_fraction() < 0.01


def test_each_round_restarts_the_learning_rate(tiny_config):
    lr = 1e-3
    cfg = tiny_config(scheme="ceis", iterations=3, timesteps=512, n_steps=16, ce_max_iter=1,
                      learning_rate=lr, min_success=0.0)
    path = train_ceis(cfg, p0=cfg.natural)
    it = json.loads((path.parent / "ceis.json").read_text())["iterations"]
    # the optimizer's rate at the first update of rounds 1-3: one rollout into each round
    first = [h["learning_rate_first_update"] for h in it]
    expected = lr * (1 - cfg.rollout_size / cfg.timesteps)
    assert first == pytest.approx([expected] * 3)  # not lr/k
    assert all(h["learning_rate_last_update"] < 0.3 * lr for h in it)  # decayed within the round


def test_ceis_drops_a_proposal_after_m_unlearnable_rounds(tiny_config, monkeypatch):
    monkeypatch.setattr(ceis_mod, "_learned", lambda *a, **k: 0.0)  # the ego never learns
    cfg = tiny_config(scheme="ceis", iterations=3, timesteps=256, ce_max_iter=1)
    train_ceis(cfg, p0=cfg.natural)
    it = json.loads((Path(cfg.out_dir) / "ceis.json").read_text())["iterations"]
    # m = 2: q_1 is unlearnable in rounds 2 and 3, dropped after round 3
    assert [h["learnable"] for h in it] == [[True], [True, True], [False, True, True]]
    assert it[1]["learnability"][0]["unlearnable_rounds"] == 1 and it[1]["learnability"][0]["kept"]
    why = it[2]["learnability"][0]
    assert not why["kept"] and "2 rounds in a row" in why["reason"]
    last = it[-1]["next_training_distribution"]
    assert last["dropped"] == [0] and len(last["components"]) == 3  # q_2, q_3, defensive


def test_a_learnable_round_resets_the_count(tiny_config, monkeypatch):
    # round 2: q_1; round 3: q_1, q_2; round 4: q_1, q_2, q_3
    rates = iter([0.0, 0.5, 0.0, 0.0, 0.0, 0.5])
    monkeypatch.setattr(ceis_mod, "_learned", lambda *a, **k: next(rates))
    cfg = tiny_config(scheme="ceis", iterations=4, timesteps=256, ce_max_iter=1)
    train_ceis(cfg, p0=cfg.natural)
    it = json.loads((Path(cfg.out_dir) / "ceis.json").read_text())["iterations"]
    assert [[c["unlearnable_rounds"] for c in h["learnability"]] for h in it] == [
        [], [1], [0, 1], [1, 2, 0]]
    assert it[-1]["learnable"] == [True, False, True, True]


def test_drop_after_one_is_the_old_filter(tiny_config, monkeypatch):
    monkeypatch.setattr(ceis_mod, "_learned", lambda *a, **k: 0.0)
    cfg = tiny_config(scheme="ceis", iterations=3, timesteps=256, ce_max_iter=1, drop_after=1)
    train_ceis(cfg, p0=cfg.natural)
    it = json.loads((Path(cfg.out_dir) / "ceis.json").read_text())["iterations"]
    assert [h["learnable"] for h in it] == [[True], [False, True], [False, False, True]]


def test_source_record_names_a_file_by_name_and_hash(tmp_path):
    """ego.json records --natural kde.pkl by name + sha256 (not a bare relative path), None as null."""
    import hashlib

    from isgmt_data.provenance import source_record

    (tmp_path / "kde.pkl").write_bytes(b"density bytes")
    rec = source_record(tmp_path / "kde.pkl")
    assert rec == {"name": "kde.pkl", "sha256": hashlib.sha256(b"density bytes").hexdigest()}
    assert source_record("uniform:-1,3") == {"spec": "uniform:-1,3"}
    assert source_record(None) is None
    assert json.dumps({"p0": source_record(None)}) == '{"p0": null}'


class _Stop(Exception):
    """Stands in for a kill right after a checkpoint was written."""


def _stop_after_saves(monkeypatch, n):
    """Make the n-th checkpoint save raise once it has written its file."""
    from isgmt_train.ego import checkpoint as ck_mod

    real = ck_mod.Checkpoint.save
    count = {"n": 0}

    def save(self, model, state):
        real(self, model, state)
        count["n"] += 1
        if count["n"] == n:
            raise _Stop

    monkeypatch.setattr(ck_mod.Checkpoint, "save", save)
    return lambda: monkeypatch.setattr(ck_mod.Checkpoint, "save", real)


@pytest.mark.parametrize("scheme", ["gep", "gis"])
def test_resume_gives_the_uninterrupted_policy(tiny_config, tmp_path, monkeypatch, scheme):
    """Stopped after its second checkpoint and resumed: the same weights as a run never stopped."""
    whole = train_ego(tiny_config(scheme=scheme, out_dir=str(tmp_path / "whole"), timesteps=1024),
                      checkpoint_every=1)
    cfg = tiny_config(scheme=scheme, out_dir=str(tmp_path / "cut"), timesteps=1024)
    undo = _stop_after_saves(monkeypatch, 2)
    with pytest.raises(_Stop):
        train_ego(cfg, checkpoint_every=1)
    undo()
    assert not (tmp_path / "cut" / "ego.pt").exists() and (tmp_path / "cut" / "checkpoint.pt").exists()
    undo = _stop_after_saves(monkeypatch, 99)  # counts the saves of the resumed run
    from isgmt_train.ego import checkpoint as ck_mod

    saves = []
    counted = ck_mod.Checkpoint.save
    monkeypatch.setattr(ck_mod.Checkpoint, "save", lambda self, m, st: (saves.append(st), counted(self, m, st)))
    cut = train_ego(cfg, checkpoint_every=1, resume=True)
    undo()
    # 4 rollouts: checkpoints before chunks 1, 2, 3 and the finished mark; resumed after the
    # one before chunk 2, the run learned chunks 2 and 3 only
    assert [st.get("partial", {}).get("chunk") for st in saves] == [3, None] and saves[-1]["done"]
    assert cut.read_bytes() == whole.read_bytes()
    a, b = (json.loads(p.with_suffix(".json").read_text()) for p in (whole, cut))
    assert a["content_sha256"] == b["content_sha256"]
    assert a["train_outcomes"] == b["train_outcomes"] and a["train_mean_return"] == b["train_mean_return"]
    # chunking is a setting of the run: without chunks the policy differs (episodes are cut)
    plain = train_ego(tiny_config(scheme=scheme, out_dir=str(tmp_path / "plain"), timesteps=1024))
    assert plain.read_bytes() != whole.read_bytes()


def test_resume_carries_the_wall_time(tiny_config, tmp_path, monkeypatch):
    """A resumed run's wall time includes the time before the stop (it spans sessions)."""
    from isgmt_train.ego.checkpoint import Checkpoint

    def cut(name):  # a run stopped after its second checkpoint
        cfg = tiny_config(out_dir=str(tmp_path / name), timesteps=1024)
        undo = _stop_after_saves(monkeypatch, 2)
        with pytest.raises(_Stop):
            train_ego(cfg, checkpoint_every=1)
        undo()
        return cfg, Checkpoint(tmp_path / name)

    cfg, ck = cut("cut")
    before = ck.load()["state"]["partial"]["wall_s"]
    assert before > 0
    side = json.loads(train_ego(cfg, checkpoint_every=1, resume=True).with_suffix(".json").read_text())
    assert side["wall_time_s"] > before and side["wall_time_complete"] is True
    # a checkpoint written before the wall time was carried: the sidecar says it is partial
    cfg2, ck2 = cut("old")
    blob = ck2.load()
    del blob["state"]["partial"]["wall_s"]
    ck2.write({k: v for k, v in blob.items() if k != "state"}, blob["state"])
    side2 = json.loads(train_ego(cfg2, checkpoint_every=1, resume=True).with_suffix(".json").read_text())
    assert side2["wall_time_complete"] is False


def test_resume_refuses_other_settings(tiny_config, monkeypatch):
    cfg = tiny_config(timesteps=1024)
    undo = _stop_after_saves(monkeypatch, 1)
    with pytest.raises(_Stop):
        train_ego(cfg, checkpoint_every=1)
    undo()
    with pytest.raises(InputError, match="other settings.*seed"):
        train_ego(EgoTrainConfig(**{**cfg.to_dict(), "seed": 4}), checkpoint_every=1, resume=True)


#: ceis.json entries that measure time, not the result.
TIMING_KEYS = {"wall_time_s", "train_wall_s", "train_steps_per_s"}


def ceis_content(doc):
    """ceis.json without its timings and output folder: what must equal between runs."""
    if isinstance(doc, dict):
        return {k: ceis_content(v) for k, v in doc.items() if k not in TIMING_KEYS and k != "out_dir"}
    if isinstance(doc, list):
        return [ceis_content(v) for v in doc]
    return doc


@pytest.mark.parametrize("stop_at", [2, 3, 5])
def test_ceis_resume_gives_the_uninterrupted_result(tiny_config, tmp_path, monkeypatch, stop_at):
    """Stopped after a checkpoint inside round 1, between rounds, or inside round 2."""
    kw = dict(scheme="ceis", iterations=2, timesteps=768, pretrain_timesteps=256, ce_max_iter=1,
              min_success=0.0)
    whole = train_ceis(tiny_config(out_dir=str(tmp_path / "whole"), **kw), checkpoint_every=1)
    cfg = tiny_config(out_dir=str(tmp_path / "cut"), **kw)
    undo = _stop_after_saves(monkeypatch, stop_at)
    with pytest.raises(_Stop):
        train_ceis(cfg, checkpoint_every=1)
    undo()
    events = []
    cut = train_ceis(cfg, checkpoint_every=1, resume=True, on_event=lambda s, k, K: events.append((s, k)))
    # saves: 1 after the CE search of p_0, 2 inside round 1, 3 after it, 4-5 inside round 2
    assert events[0] == ("train", 1 if stop_at < 3 else 2)  # it continued, it did not start again
    assert cut.read_bytes() == whole.read_bytes()
    for k in (1, 2):
        assert (cut.parent / f"iter_{k}" / "ego.pt").read_bytes() == (whole.parent / f"iter_{k}" / "ego.pt").read_bytes()
    a, b = (json.loads((p.parent / "ceis.json").read_text()) for p in (whole, cut))
    assert ceis_content(a) == ceis_content(b)


def test_ceis_mixture_family_records_components_and_resumes(tiny_config, tmp_path, monkeypatch):
    """--family mixture: each round's proposal is a weighted Gaussian mixture, recorded in
    ceis.json, and a run stopped inside round 2 resumes to the same result."""
    kw = dict(scheme="ceis", iterations=2, timesteps=512, ce_max_iter=2, min_success=0.0,
              ce_episodes=40, ce_final_episodes=40)
    whole = train_ceis(tiny_config(out_dir=str(tmp_path / "whole"), **kw), p0="normal:1.5,0.5",
                       checkpoint_every=1, family="mixture", components=2)
    doc = json.loads((whole.parent / "ceis.json").read_text())
    assert doc["ce_family"] == {"family": "mixture", "components": 2}
    for h in doc["iterations"]:
        assert h["ce"]["settings"]["family"] == "mixture"
        comps = h["proposal_components"]
        assert 1 <= len(comps) <= 2 and sum(c["weight"] for c in comps) == pytest.approx(1.0)
        assert all(c["sigma"] == 0.5 for c in comps)
        mus = h["mu_star"] if isinstance(h["mu_star"], list) else [h["mu_star"]]
        assert sorted(c["mu"] for c in comps) == pytest.approx(sorted(mus))
    cfg = tiny_config(out_dir=str(tmp_path / "cut"), **kw)
    undo = _stop_after_saves(monkeypatch, 3)  # saves: 1 inside round 1, 2 after it, 3 inside round 2
    with pytest.raises(_Stop):
        train_ceis(cfg, p0="normal:1.5,0.5", checkpoint_every=1, family="mixture", components=2)
    undo()
    with pytest.raises(InputError, match="other settings.*family"):
        train_ceis(cfg, p0="normal:1.5,0.5", checkpoint_every=1, resume=True)  # gaussian now
    cut = train_ceis(cfg, p0="normal:1.5,0.5", checkpoint_every=1, resume=True, family="mixture",
                     components=2)
    assert cut.read_bytes() == whole.read_bytes()
    assert ceis_content(json.loads((cut.parent / "ceis.json").read_text())) == ceis_content(doc)
