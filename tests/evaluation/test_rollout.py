"""Batched rollouts: one world per β, deterministic, independent of batching."""

from __future__ import annotations

import numpy as np
import pytest

from isgmt_data.errors import InputError
from isgmt_train.evaluation import rollout
from isgmt_train.evaluation.rollout import episode_runner, run_episodes
from isgmt_train.sim import core


def fast(obs):
    return np.full(len(obs), 2)


def test_deterministic_and_independent_of_batching():
    b = np.linspace(-1, 3, 40)
    r1, o1 = run_episodes(fast, "t-intersection", b, seed=7, sim_options={"time_limit": 8.0})
    r2, o2 = run_episodes(fast, "t-intersection", b, seed=7, sim_options={"time_limit": 8.0}, max_batch=7)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_allclose(r1, r2, rtol=1e-6)
    # the second half alone, at its global offset, is the same episodes
    r3, o3 = run_episodes(fast, "t-intersection", b[20:], seed=7, world_offset=20,
                          sim_options={"time_limit": 8.0})
    np.testing.assert_array_equal(o3, o1[20:])
    assert set(np.unique(o1)) <= {1, 2, 3}
    r4, _ = run_episodes(fast, "t-intersection", b, seed=8, sim_options={"time_limit": 8.0})
    assert not np.allclose(r4, r1)  # another seed is other traffic


def test_each_world_gets_its_beta(monkeypatch):
    seen = []
    real = core.step

    def spy(state, action, social=None):
        if not seen:
            seen.append((state.world_beta.copy(), state.beta.copy(), state.valid.copy()))
        return real(state, action, social)

    monkeypatch.setattr(rollout.core, "step", spy)
    b = np.array([-1.0, 0.25, 2.5, 3.0])
    run_episodes(fast, "roundabout", b, seed=0, sim_options={"time_limit": 1.0})
    wb, vb, valid = seen[0]
    np.testing.assert_array_equal(wb, b)
    soc = valid[:, 1:]
    assert soc.any()
    np.testing.assert_array_equal(vb[:, 1:][soc], np.broadcast_to(b[:, None], soc.shape)[soc])
    assert np.isnan(vb[:, 0]).all()


def test_time_limit_gives_timeouts_for_a_standing_ego():
    r, o = run_episodes(lambda obs: np.zeros(len(obs), int), "t-intersection", np.ones(6), seed=0,
                        sim_options={"time_limit": 2.0})
    # standing still outside any conflict zone: no goal, no collision within 2 s
    np.testing.assert_array_equal(o, 3)
    np.testing.assert_allclose(r, 0.0, atol=1e-6)


def test_runner_uses_fresh_worlds_each_call():
    calls = []
    run = episode_runner(fast, "t-intersection", seed=1, sim_options={"time_limit": 6.0},
                         on_batch=calls.append)
    b = np.full(10, 1.0)
    a = run(b)
    c = run(b)
    assert calls == [10, 10]
    whole = run_episodes(fast, "t-intersection", np.full(20, 1.0), seed=1, sim_options={"time_limit": 6.0})
    np.testing.assert_array_equal(np.concatenate([a[1], c[1]]), whole[1])


@pytest.mark.parametrize("bad", [[], [[1.0]], [np.nan]])
def test_bad_betas(bad):
    with pytest.raises(InputError):
        run_episodes(fast, "t-intersection", bad, seed=0)
