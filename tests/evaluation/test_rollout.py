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


def test_criticality_puts_the_target_outcome_on_top():
    from isgmt_train.evaluation.rollout import FAILURE_LEVEL, EpisodeRecords, criticality

    rec = EpisodeRecords(reward=np.zeros(4), outcome=np.array([1, 2, 3, 1], np.int8),
                         min_gap=np.array([0.5, 0.0, 20.0, 40.0]),
                         min_ttc=np.array([0.15, 0.0, 6.0, np.inf]),
                         duration=np.array([5.0, 3.0, 10.0, 9.99]), time_limit=10.0)
    fail = criticality(rec)
    assert fail[1] == fail[2] == FAILURE_LEVEL and (fail[[0, 3]] < FAILURE_LEVEL).all()
    # a near miss (TTC 0.15 s) scores high; a success just inside the limit is close too
    assert fail[0] == pytest.approx(np.exp(-0.15 / 1.5))
    assert fail[3] == pytest.approx(0.999)
    col = criticality(rec, "collision")
    assert col[1] == FAILURE_LEVEL and col[2] == pytest.approx(np.exp(-4.0))  # a timeout is no event
    assert col[3] == 0.0  # no vehicle ever closed in
    tim = criticality(rec, "timeout")
    assert tim[2] == FAILURE_LEVEL and tim[1] == pytest.approx(0.3)
    with pytest.raises(InputError, match="event"):
        criticality(rec, "crash")


def test_episode_records_and_the_ce_runner_agree_with_run_episodes():
    from isgmt_train.evaluation.rollout import criticality, run_episode_records

    b = np.linspace(-1, 3, 30)
    opts = {"time_limit": 8.0}
    rec = run_episode_records(fast, "t-intersection", b, seed=3, sim_options=opts)
    r, o = run_episodes(fast, "t-intersection", b, seed=3, sim_options=opts)
    np.testing.assert_array_equal(rec.outcome, o)
    np.testing.assert_allclose(rec.reward, r)
    assert rec.time_limit == 8.0 and (rec.duration <= 8.0 + 1e-9).all() and (rec.duration > 0).all()
    assert (rec.min_gap >= 0).all() and (rec.min_ttc >= 0).all()
    # the always-fast ego closes in on someone in most episodes
    assert np.isfinite(rec.min_ttc).mean() > 0.5
    score, outcome, reward = episode_runner(fast, "t-intersection", seed=3, sim_options=opts)(b)
    np.testing.assert_array_equal(outcome, o)
    np.testing.assert_allclose(score, criticality(rec))
    np.testing.assert_allclose(reward, r)


# --- a trained ego's actions: sampled from seeded streams by default, argmax on request ---

def _sb3_policy(action_bias=None):
    """An untrained SB3 ActorCriticPolicy for the T-intersection's ego (CPU, seeded)."""
    import gymnasium as gym
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    from isgmt_train.sim.config import SimConfig
    from isgmt_train.sim.sb3 import observation_space

    torch.manual_seed(0)
    cfg = SimConfig.from_kwargs(scenario="t-intersection")
    pol = ActorCriticPolicy(observation_space(cfg), gym.spaces.Discrete(len(cfg.ego_speeds)),
                            lr_schedule=lambda _: 3e-4, net_arch=[16])
    if action_bias is not None:
        with torch.no_grad():
            pol.action_net.weight.zero_()
            pol.action_net.bias.copy_(torch.as_tensor(action_bias, dtype=torch.float32))
    return pol


def test_sampled_actions_are_seeded_per_episode_not_per_batch():
    pol = _sb3_policy()
    b = np.linspace(-1, 3, 24)
    opts = {"time_limit": 6.0}
    r1, o1 = run_episodes(pol, "t-intersection", b, seed=3, sim_options=opts)
    r2, o2 = run_episodes(pol, "t-intersection", b, seed=3, sim_options=opts, max_batch=5)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_allclose(r1, r2, rtol=1e-6)
    r3, _ = run_episodes(pol, "t-intersection", b[12:], seed=3, world_offset=12, sim_options=opts)
    np.testing.assert_allclose(r3, r1[12:], rtol=1e-6)
    rd, _ = run_episodes(pol, "t-intersection", b, seed=3, sim_options=opts, deterministic=True)
    assert not np.allclose(rd, r1)  # an untrained policy's argmax is not its samples


def test_sampled_actions_follow_the_policy_distribution():
    from types import SimpleNamespace

    import torch

    pol = _sb3_policy()
    n = 40_000
    obs = np.tile(np.linspace(-0.5, 0.5, pol.observation_space.shape[0], dtype=np.float32), (n, 1))
    with torch.no_grad():
        probs = pol.get_distribution(torch.as_tensor(obs[:1])).distribution.probs.numpy()[0]
    state = SimpleNamespace(key=np.arange(n, dtype=np.uint64) * np.uint64(7919), episode=np.zeros(n, np.int64),
                            t=np.full(n, 5, np.int64))
    acts = rollout.policy_actor(pol)(obs, state)
    freq = np.bincount(acts, minlength=probs.size) / n
    se = np.sqrt(probs * (1 - probs) / n)
    assert np.all(np.abs(freq - probs) < 4 * se), (freq, probs)
    det = rollout.policy_actor(pol, deterministic=True)(obs, state)
    np.testing.assert_array_equal(det, np.full(n, probs.argmax()))


def test_sampling_never_shifts_the_traffic_draws():
    # a policy that puts all its mass on the top speed acts exactly as the callable `fast`:
    # the ego's draws come from their own salted stream, not the simulator's counter
    pol = _sb3_policy(action_bias=[-60.0, -60.0, 60.0])
    b = np.linspace(-1, 3, 16)
    r1, o1 = run_episodes(pol, "roundabout", b, seed=11, sim_options={"time_limit": 6.0})
    r2, o2 = run_episodes(fast, "roundabout", b, seed=11, sim_options={"time_limit": 6.0})
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_allclose(r1, r2, rtol=1e-6)
