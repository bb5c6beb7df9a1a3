"""Policy files: weights-only round trip, refusals, the SB3 import, --social, and evaluating a file = its model."""

from __future__ import annotations

import base64
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from isgmt_data.errors import InputError, MissingInputError
from isgmt_train.evaluation import evaluate_policy
from isgmt_train.evaluation.policy_files import (
    build_policy,
    import_sb3,
    load_policy,
    policy_network,
    resolve_social,
    save_policy,
)

SIM = {"time_limit": 4.0}  # [s]


@pytest.fixture(scope="module")
def untrained_model():
    """A PPO model as built for training (never trained: saving and loading is what counts)."""
    import torch
    from stable_baselines3 import PPO

    from isgmt_train.sim.sb3 import make_sb3_env

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    env = make_sb3_env("t-intersection", num_envs=2, seed=0, beta=1.0, **SIM)
    yield PPO("MlpPolicy", env, n_steps=8, batch_size=16, seed=0, device="cpu")
    torch.set_num_threads(n)


def _params(policy):
    return np.concatenate([p.detach().numpy().ravel() for p in policy.parameters()])


SIDE = {"scenario": "t-intersection", "social": "scripted", "sim_options": SIM, "scheme": "gep"}


def test_save_then_load_round_trip(untrained_model, tmp_path):
    path = save_policy(untrained_model, tmp_path / "pol" / "ego.zip", SIDE)
    assert path == tmp_path / "pol" / "ego.pt"  # the suffix is always .pt
    assert sorted(p.name for p in path.parent.iterdir()) == ["ego.json", "ego.pt"]
    policy, meta = load_policy(path.parent)  # a folder means its ego.pt
    assert {k: meta[k] for k in SIDE} == SIDE
    assert meta["kind"] == "ego" and meta["network"] == policy_network(untrained_model)
    assert meta["network"]["net_arch"] == {"pi": [64, 64], "vf": [64, 64]} and meta["network"]["activation"] == "tanh"
    np.testing.assert_array_equal(_params(policy), _params(untrained_model.policy))
    obs = np.random.default_rng(0).uniform(-1, 1, (32, untrained_model.observation_space.shape[0]))
    np.testing.assert_array_equal(policy.predict(obs.astype(np.float32), deterministic=True)[0],
                                  untrained_model.predict(obs.astype(np.float32), deterministic=True)[0])


def test_a_file_evaluates_like_its_model(untrained_model, tmp_path):
    path = save_policy(untrained_model, tmp_path / "ego.pt", SIDE)
    budget = dict(episodes=20, ce_episodes=20, max_iter=1, seed=2)
    from_file, ce_file = evaluate_policy(path, "normal:1.5,0.5", **budget)
    from_model, ce_model = evaluate_policy(untrained_model, "normal:1.5,0.5", scenario="t-intersection",
                                           sim_options=SIM, **budget)
    assert from_file["policy"]["scheme"] == "gep" and from_file["ego"] == str(path)
    assert from_file["estimate"] == from_model["estimate"]
    np.testing.assert_array_equal(ce_file.outcomes, ce_model.outcomes)


def test_resolve_social(tmp_path):
    assert resolve_social("scripted") == "scripted"
    assert resolve_social(None) == "scripted"
    with pytest.raises(MissingInputError):
        resolve_social(tmp_path / "none.zip")
    f = tmp_path / "social.zip"
    f.write_bytes(b"x")
    with pytest.raises(MissingInputError, match="sidecar"):  # not a social policy file
        resolve_social(f)


def test_load_policy_errors(untrained_model, tmp_path):
    with pytest.raises(MissingInputError, match="not found"):
        load_policy(tmp_path / "ego.pt")
    with pytest.raises(InputError, match="import-sb3"):
        load_policy(tmp_path / "whatever.zip")  # refused by its kind, before it is opened
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "ego.zip").write_bytes(b"PK")
    with pytest.raises(InputError, match="import-sb3"):
        load_policy(tmp_path / "old")  # a folder of the old layout says how to convert it
    path = save_policy(untrained_model, tmp_path / "ego.pt", SIDE)
    meta = json.loads(path.with_suffix(".json").read_text())
    meta["network"]["net_arch"] = [32]
    path.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match="do not fit the network"):
        load_policy(path)
    meta["network"]["activation"] = "sigmoid-ish"
    path.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match="activation"):
        load_policy(path)


def test_build_policy_refuses_other_networks():
    with pytest.raises(InputError, match="not an SB3 ActorCriticPolicy"):
        build_policy({"library": "keras"})


def _evil_sb3_zip(model, tmp_path, marker):
    """A real SB3 zip whose pickled 'data' entry calls os.system when SB3 unpickles it."""
    import cloudpickle

    good = tmp_path / "good.zip"
    model.save(good)

    class Payload:
        def __reduce__(self):
            return (os.system, (f"echo ran > {marker}",))

    with zipfile.ZipFile(good) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    data = json.loads(members["data"])
    blob = base64.b64encode(cloudpickle.dumps(Payload())).decode()
    data["observation_space"] = {":type:": "<class 'object'>", ":serialized:": blob}
    members["data"] = json.dumps(data).encode()
    evil = tmp_path / "evil.zip"
    with zipfile.ZipFile(evil, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)
    return evil


def test_malicious_sb3_zip_never_runs(untrained_model, tmp_path):
    """evaluate --ego refuses the zip; import-sb3 converts it without running its payload."""
    marker = tmp_path / "pwned"
    evil = _evil_sb3_zip(untrained_model, tmp_path, marker)
    # the payload is live: SB3's own loader runs it
    code = "import sys; from stable_baselines3 import PPO; PPO.load(sys.argv[1], device='cpu')"
    subprocess.run([sys.executable, "-c", code, str(evil)], check=False, capture_output=True)
    assert marker.read_text().strip() == "ran"
    marker.unlink()

    with pytest.raises(InputError, match="import-sb3"):
        load_policy(evil)
    assert not marker.exists()
    with pytest.warns(UserWarning, match="activation tanh"):
        path = import_sb3(evil, tmp_path / "imported", scenario="t-intersection", sim_options=SIM)
    assert not marker.exists()
    policy, meta = load_policy(path)
    assert meta["imported_from"]["file"] == "evil.zip" and meta["network"]["net_arch"] == {"pi": [64, 64],
                                                                                             "vf": [64, 64]}
    np.testing.assert_array_equal(_params(policy), _params(untrained_model.policy))


def test_import_refuses_a_pickle_in_policy_pth(untrained_model, tmp_path):
    import io

    import torch

    marker = tmp_path / "pwned"
    good = tmp_path / "good.zip"
    untrained_model.save(good)

    class Payload:
        def __reduce__(self):
            return (os.system, (f"echo ran > {marker}",))

    buf = io.BytesIO()
    torch.save({"w": torch.zeros(2), "x": Payload()}, buf)
    with zipfile.ZipFile(good) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    members["policy.pth"] = buf.getvalue()
    evil = tmp_path / "evil.zip"
    with zipfile.ZipFile(evil, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)
    with pytest.raises(InputError, match="not a weights-only state dict"):
        import_sb3(evil, tmp_path / "out", scenario="t-intersection")
    assert not marker.exists() and not (tmp_path / "out").exists()
    (tmp_path / "junk.zip").write_bytes(b"no zip")
    with pytest.raises(InputError, match="not a zip"):
        import_sb3(tmp_path / "junk.zip", tmp_path / "out", scenario="t-intersection")


def test_social_record_names_the_policy_by_content(tmp_path):
    import shutil

    from isgmt_train.evaluation.policy_files import social_record
    from isgmt_train.weights import read_sidecar

    shipped = Path(__file__).resolve().parents[2] / "isgmt_train" / "social" / "data" / "t-intersection"
    assert social_record("scripted") == social_record(None) == {"kind": "scripted"}
    rec = social_record(shipped / "social.pt")
    assert rec == {"kind": "learned", "file": "social.pt", "actions": "sampled",
                   "content_sha256": read_sidecar(shipped / "social.pt", kind="social")["content_sha256"]}
    assert social_record(f"{shipped / 'social.pt'}:argmax") == {**rec, "actions": "argmax"}
    for f in ("social.pt", "social.json"):  # the same policy elsewhere has the same record
        shutil.copy(shipped / f, tmp_path / f)
    assert social_record(tmp_path / "social.pt") == rec
    assert social_record(tmp_path) == rec  # a folder names its social.pt
    from isgmt_train.evaluation.policy_files import resolve_social

    assert resolve_social(f"{tmp_path}:argmax").deterministic  # the suffix reaches the loader
    assert not resolve_social(tmp_path).deterministic
    # the record reads the sidecar only; the weights are checked where they are loaded
    (tmp_path / "social.pt").write_bytes(b"not weights")
    assert social_record(tmp_path / "social.pt") == rec
