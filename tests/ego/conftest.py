"""Shared tiny settings: a few thousand steps, few worlds, short episodes."""

from __future__ import annotations

import pytest

from isgmt_train.ego.config import EgoTrainConfig

NAT = "normal:1.5,0.5"


def _tiny_config(tmp_path, **kw) -> EgoTrainConfig:
    """A training run of ~512 env steps on 8 worlds with 5 s episodes."""
    base = dict(scheme="gep", natural=NAT, timesteps=512, n_envs=8, n_steps=32, batch_size=128,
                n_epochs=2, time_limit=5.0, out_dir=str(tmp_path / "run"), seed=3,
                ce_episodes=24, ce_final_episodes=24, ce_max_iter=2, check_episodes=12)
    base.update(kw)
    return EgoTrainConfig(**base)


@pytest.fixture(autouse=True)
def _one_torch_thread(one_torch_thread):
    """Every test here runs torch on one thread (fixture in tests/conftest.py)."""


@pytest.fixture
def tiny_config(tmp_path):
    """Factory of tiny configs writing under ``tmp_path``."""
    return lambda **kw: _tiny_config(tmp_path, **kw)
