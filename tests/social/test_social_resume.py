"""Checkpoints and --resume of social training: a stopped run continues to the same files."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from isgmt_data.errors import InputError  # noqa: E402
from isgmt_train.cli import run  # noqa: E402
from isgmt_train.social.checkpoint import SocialCheckpoint  # noqa: E402
from isgmt_train.social.ppo import PPOConfig  # noqa: E402
from isgmt_train.social.run import train_social  # noqa: E402
from isgmt_train.social.train import SocialTrainConfig  # noqa: E402
from isgmt_train.weights import load_weights  # noqa: E402

# 4 worlds × 64 steps = 256 world steps per rollout: three rollouts per phase
N_ENVS, ROLLOUT = 4, 256
STEPS = 6 * ROLLOUT


@pytest.fixture(autouse=True)
def _one_torch_thread(one_torch_thread):
    """torch on one thread (fixture in tests/conftest.py)."""


class Stop(Exception):
    """Stands in for a kill after the n-th rollout."""


def _cfg(seed=5):
    return SocialTrainConfig(scenario="roundabout", timesteps=STEPS, seed=seed, ppo=PPOConfig(n_envs=N_ENVS))


def _weights(folder):
    out = {}
    for name, kind in (("social.pt", "social"), ("guides.pt", "social-guides")):
        sd, side = load_weights(folder / name, kind=kind)
        out[name] = ({k: v.numpy() for k, v in sd.items()}, side)
    return out


def _assert_same_files(a, b):
    wa, wb = _weights(a), _weights(b)
    for name in wa:
        sa, sb = wa[name][0], wb[name][0]
        assert sa.keys() == sb.keys()
        for k in sa:
            np.testing.assert_array_equal(sa[k], sb[k], err_msg=f"{name}: {k}")
    ha, hb = wa["social.pt"][1]["history"], wb["social.pt"][1]["history"]
    assert json.dumps(ha) == json.dumps(hb)
    ta, tb = wa["social.pt"][1]["behaviour_table"], wb["social.pt"][1]["behaviour_table"]
    assert json.dumps(ta["rows"]) == json.dumps(tb["rows"])


def _stopping_after(n):
    """A progress callback that stops the run after its n-th rollout."""
    calls = []

    def progress(done, total):
        calls.append(done)
        if len(calls) == n:
            raise Stop

    return progress


def _stopping_at(stage_name):
    """An on_stage callback that stops the run when a stage starts."""

    def on_stage(name):
        if name == stage_name:
            raise Stop

    return on_stage


# mid-guides (after its first rollout), between the phases, trained (before the table)
STOPS = {"rollout 1": ((_stopping_after, 1), "guides"), "meta": ((_stopping_at, "meta"), "meta"),
         "table": ((_stopping_at, "behaviour table"), "trained")}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("full")
    train_social(_cfg(), out, n_episodes=2, checkpoint_every=1)
    return out


@pytest.mark.parametrize("stop", list(STOPS))
def test_resume_continues_to_the_uninterrupted_files(uninterrupted, tmp_path, stop):
    (make, arg), phase = STOPS[stop]
    cb = make(arg)
    kw = {"progress": cb} if make is _stopping_after else {"on_stage": cb}
    with pytest.raises(Stop):
        train_social(_cfg(), tmp_path, n_episodes=2, checkpoint_every=1, **kw)
    ck = SocialCheckpoint(tmp_path)
    assert ck.exists() and not (tmp_path / "social.pt").exists()
    assert ck.load()["state"]["phase"] == phase
    train_social(_cfg(), tmp_path, n_episodes=2, checkpoint_every=1, resume=True)
    assert not ck.exists()  # a finished run keeps only its outputs
    _assert_same_files(uninterrupted, tmp_path)


def test_checkpoints_do_not_change_the_run(uninterrupted, tmp_path):
    train_social(_cfg(), tmp_path, n_episodes=2, checkpoint_every=None)
    _assert_same_files(uninterrupted, tmp_path)


def test_resume_with_other_settings_is_refused(tmp_path):
    with pytest.raises(Stop):
        train_social(_cfg(), tmp_path, _stopping_after(1), n_episodes=2, checkpoint_every=1)
    with pytest.raises(InputError, match="other settings.*seed"):
        train_social(_cfg(seed=6), tmp_path, n_episodes=2, checkpoint_every=1, resume=True)


def test_a_foreign_checkpoint_is_refused(tmp_path):
    (tmp_path / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="unreadable"):
        train_social(_cfg(), tmp_path, n_episodes=2, resume=True)


def _cli(out, *extra):
    return ["social", "--scenario", "roundabout", "--out", str(out), "--timesteps", str(STEPS), "--seed", "5",
            "--n-envs", str(N_ENVS), "--episodes", "2", "--checkpoint-every", "1",
            "--init", "random", "--no-diverge-leaders", *extra]  # _cfg(), not the shipped recipe


def test_cli_resume_and_finished_out(uninterrupted, tmp_path, capsys):
    out = tmp_path / "run"
    partial = tmp_path / "run.partial"
    with pytest.raises(Stop):  # what a killed `isgmt-train social --out run` leaves: one rollout into meta
        train_social(_cfg(), partial, _stopping_after(4), n_episodes=2, checkpoint_every=1)
    saved = SocialCheckpoint(partial).load()
    assert saved["state"]["phase"] == "meta" and "model" in saved
    assert run(_cli(out)) == 2
    assert "--resume" in capsys.readouterr().err
    assert run(_cli(out, "--resume")) == 0
    assert not partial.exists() and sorted(p.name for p in out.iterdir()) == [
        "guides.json", "guides.pt", "social.json", "social.pt"]
    _assert_same_files(uninterrupted, out)
    capsys.readouterr()
    assert run(_cli(out)) == 2  # finished: refused without --overwrite
    assert "--overwrite" in capsys.readouterr().err
    assert run(_cli(out, "--resume")) == 0
    assert "nothing to resume" in capsys.readouterr().out
    assert run(_cli(out, "--resume", "--overwrite")) == 2
