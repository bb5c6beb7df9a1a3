"""Episodes, outcomes, β behaviour, seeding and the gymnasium / SB3 / multi-agent faces."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import isgmt_train  # noqa: F401  (registers the environments)
from isgmt_data import behaviour as bm
from isgmt_data.behaviour import RewardParams, step_reward
from isgmt_data.errors import InputError
from isgmt_train.sim import core, make_vector_env
from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.multiagent import AGENT_OBS_DIM, make_multiagent_env
from isgmt_train.sim.outcomes import COLLISION, SUCCESS, TIMEOUT


def _first_outcomes(cfg, n_worlds, action, seed=0):
    """Outcome code of the first episode of every world under a constant ego action."""
    st = core.reset(cfg, seed, n_worlds)
    out = np.zeros(n_worlds, int)
    for _ in range(cfg.max_steps):
        st, _, te, tr, info = core.step(st, np.full(n_worlds, action))
        new = (out == 0) & (info["outcome"] > 0)
        out[new] = info["outcome"][new]
        if (out > 0).all():
            break
    return out


@pytest.mark.parametrize("scenario", ["t-intersection", "roundabout"])
def test_goal_without_traffic_and_timeout_when_waiting(scenario):
    free = SimConfig(scenario=scenario, n_social=0)
    assert (_first_outcomes(free, 4, action=2) == SUCCESS).all()
    short = SimConfig(scenario=scenario, time_limit=3.0)
    st = core.reset(short, 0, 4)
    for k in range(short.max_steps):
        st, r, te, tr, info = core.step(st, np.zeros(4, int))
        assert not te.any()
        assert tr.all() == (k == short.max_steps - 1)
    assert (info["outcome"] == TIMEOUT).all()


def test_rewards_goal_and_speed_terms():
    cfg = SimConfig(n_social=0)
    st = core.reset(cfg, 0, 1)
    total, steps = 0.0, 0
    while True:
        st, r, te, tr, info = core.step(st, np.array([2]))
        total += float(r[0])
        steps += 1
        if te[0] or tr[0]:
            break
    assert info["outcome"][0] == SUCCESS
    # +3 at the goal and at most 0.05 per step from the speed term
    assert cfg.goal_reward < total <= cfg.goal_reward + cfg.speed_reward * steps + 1e-6


@pytest.mark.parametrize("scenario", ["t-intersection", "roundabout"])
def test_ego_reward_is_the_behaviour_models_r1(scenario):
    default = SimConfig(scenario=scenario)
    assert default.ego_reward_params == RewardParams(v_ref=default.v_max, c_v=bm.C_V,
                                                     c_exit=bm.C_EXIT, c_col=bm.C_COL)
    cfg = SimConfig(scenario=scenario, speed_reward=0.2, goal_reward=5.0, collision_reward=-7.0,
                    beta=-1.0, time_limit=30.0)
    st = core.reset(cfg, 3, 64)
    rng = np.random.default_rng(3)
    seen = set()
    for _ in range(cfg.max_steps):
        st, r, te, tr, info = core.step(st, rng.integers(1, 3, 64))
        code = info["outcome"]
        expect = bm.r1(st.v[:, 0], code == SUCCESS, code == COLLISION,
                       RewardParams(v_ref=cfg.v_max, c_v=0.2, c_exit=5.0, c_col=7.0))
        np.testing.assert_array_equal(r, expect.astype(np.float32))
        seen |= set(code[te].tolist())
        st = core.reset_worlds(st, te | tr)
    assert {SUCCESS, COLLISION} <= seen  # both end terms were exercised


@pytest.mark.parametrize("bad", [{"commit_decel": 0.0}, {"commit_decel_min": -1.0},
                                 {"commit_decel_slope": -0.5}, {"stop_margin": -1.0},
                                 {"collision_reward": 3.0}, {"goal_reward": -1.0},
                                 {"speed_reward": -0.05}])
def test_config_refuses_bad_social_and_reward_constants(bad):
    with pytest.raises(InputError, match=next(iter(bad))):
        SimConfig(**bad)


def test_deadlock_in_conflict_zone_counts_as_collision():
    cfg = SimConfig(n_social=0, deadlock_time=2.0)
    st = core.reset(cfg, 0, 1)
    lay = st.layout
    zone_start = np.nanmin(lay.zone_lo[lay.ego_route])
    outcome, steps_stopped = 0, 0
    for _ in range(cfg.max_steps):
        inside = st.s[0, 0] + cfg.vehicle_length / 2 > zone_start + 1.0
        st, _, te, tr, info = core.step(st, np.array([0 if inside else 2]))
        steps_stopped += int(inside and st.v[0, 0] < core.STANDING_SPEED)
        if te[0] or tr[0]:
            outcome = info["outcome"][0]
            break
    assert outcome == COLLISION and info["deadlock"][0]
    assert steps_stopped == pytest.approx(cfg.deadlock_time / cfg.dt, abs=1)


@pytest.mark.parametrize("scenario", ["t-intersection", "roundabout"])
def test_naive_fast_ego_collides_more_against_aggressive_traffic(scenario):
    n = 512
    rates = []
    for beta in (-1.0, 3.0):
        out = _first_outcomes(SimConfig(scenario=scenario, beta=beta), n, action=2, seed=11)
        rates.append(np.mean(out == COLLISION))
    aggressive, cooperative = rates
    # one-sided two-proportion test: the difference must exceed 3 standard errors
    se = np.sqrt(aggressive * (1 - aggressive) / n + cooperative * (1 - cooperative) / n)
    assert aggressive - cooperative > 3 * se, rates


def test_same_seed_same_rollout_and_num_envs_split():
    def run(num_envs, offset, seed, steps=120):
        env = make_vector_env("t-intersection", num_envs, seed=seed, beta="normal:1,1", world_offset=offset)
        obs, _ = env.reset()
        rng = np.random.default_rng(5)
        hist, rews = [obs], []
        acts = rng.integers(0, 3, size=(steps, 4))
        for k in range(steps):
            obs, r, te, tr, info = env.step(acts[k, offset : offset + num_envs])
            hist.append(obs)
            rews.append(r)
        return np.stack(hist), np.stack(rews)

    o1, r1 = run(4, 0, 123)
    o2, r2 = run(4, 0, 123)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    left, rl = run(2, 0, 123)
    right, rr = run(2, 2, 123)
    np.testing.assert_array_equal(np.concatenate([left, right], axis=1), o1)
    np.testing.assert_array_equal(np.concatenate([rl, rr], axis=1), r1)
    o3, _ = run(4, 0, 124)
    assert not np.array_equal(o1, o3)


def test_vector_env_infos_at_episode_end():
    env = make_vector_env("t-intersection", 6, seed=3, beta="uniform:-1,3", time_limit=4.0)
    assert env.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    obs, _ = env.reset()
    assert obs.shape == (6, env.single_observation_space.shape[0]) and obs.dtype == np.float32
    betas = env.state.world_beta.copy()
    assert np.all((betas >= -1) & (betas <= 3)) and len(np.unique(betas)) == 6
    # β never reaches the ego observation: the same worlds with other βs observe the same
    other = make_vector_env("t-intersection", 6, seed=3, beta=2.0, time_limit=4.0)
    assert np.array_equal(other.reset()[0], obs)
    seen_end = False
    for _ in range(60):
        obs, r, te, tr, infos = env.step(np.full(6, 2))
        done = te | tr
        if done.any():
            seen_end = True
            assert np.array_equal(infos["_outcome"], done)
            assert set(infos["outcome"][done]) <= {"success", "collision", "timeout"}
            np.testing.assert_array_equal(infos["beta"][done], betas[done])
            for w in np.flatnonzero(done):
                assert infos["final_obs"][w].shape == obs[w].shape
                assert infos["outcome"][w] != "timeout" or tr[w]
            betas = env.state.world_beta.copy()
    assert seen_end


def test_per_vehicle_betas_reported():
    env = make_vector_env("roundabout", 4, seed=0, beta="uniform:-1,3", beta_mode="vehicle", time_limit=3.0)
    env.reset()
    st = env.state
    b = st.beta[st.valid]
    assert np.isnan(st.beta[:, 0]).all() and len(np.unique(b[~np.isnan(b)])) > 4
    for _ in range(30):
        _, _, te, tr, infos = env.step(np.ones(4, int))
    assert (te | tr).all() and infos["_vehicle_betas"].all()
    for vb in infos["vehicle_betas"]:
        assert vb.ndim == 1 and len(vb) >= 1 and np.all((vb >= -1) & (vb <= 3))


def test_beta_callable_sampler_and_bad_spec():
    calls = []

    def sampler(rng, n):
        calls.append(n)
        return rng.normal(0.5, 0.1, size=n)

    env = make_vector_env("t-intersection", 3, seed=0, beta=sampler)
    env.reset()
    assert calls == [1, 1, 1] and np.all(np.abs(env.state.world_beta - 0.5) < 0.6)
    with pytest.raises(InputError):
        make_vector_env("t-intersection", 2, beta="gauss:1,2").reset()
    with pytest.raises(InputError):
        make_vector_env("t-intersection", 2, n_socail=3)
    with pytest.raises(InputError):
        SimConfig(ego_speeds=(9.0, 4.5, 0.0))


@pytest.mark.parametrize("env_id", ["isgmt/TIntersection-v0", "isgmt/Roundabout-v0"])
def test_check_env(env_id):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=True)


def test_single_env_matches_world_zero_of_vector_env():
    single = gym.make("isgmt/TIntersection-v0").unwrapped
    vec = make_vector_env("t-intersection", 3, seed=9)
    o1, _ = single.reset(seed=9)
    o3, _ = vec.reset()
    np.testing.assert_array_equal(o1, o3[0])
    for _ in range(20):
        o1, *_ = single.step(2)
        o3, *_ = vec.step(np.full(3, 2))
    np.testing.assert_array_equal(o1, o3[0])


def test_sb3_adapter_and_short_ppo_run():
    from stable_baselines3 import PPO

    from isgmt_train.sim.sb3 import make_sb3_env

    env = make_sb3_env("t-intersection", num_envs=32, seed=0, time_limit=2.0)
    env.seed(0)
    obs = env.reset()
    assert obs.shape == (32, env.observation_space.shape[0])
    truncs = 0
    for _ in range(21):
        env.step_async(np.zeros(32, int))  # standing still: every episode times out
        obs, rew, dones, infos = env.step_wait()
        for d, info in zip(dones, infos, strict=True):
            if d:
                truncs += info["TimeLimit.truncated"]
                assert info["terminal_observation"].shape == obs.shape[1:]
                assert info["outcome"] == "timeout"
    assert truncs == 32
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=512, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=3000)
    assert model.num_timesteps >= 3000
    act, _ = model.predict(obs, deterministic=True)
    assert act.shape == (32,)


def test_multiagent_view_rewards_from_behaviour_model():
    env = make_multiagent_env("roundabout", num_envs=4, seed=1, ego_policy=1)
    obs, present = env.reset()
    assert obs.shape == (4, env.n_agents, AGENT_OBS_DIM)
    np.testing.assert_allclose(obs[..., 1][present], env.state.beta[:, 1:][present], rtol=1e-6)
    assert not obs[~present].any()
    before = env.state
    acts = np.full((4, env.n_agents), 2)
    obs, rew, agent_done, present_step, info = env.step(acts)
    after = env.state
    keep = present_step & ~agent_done & ~info["world_done"][:, None]
    expect = step_reward(after.v[:, 1:], after.v[:, :1], False, False, before.beta[:, 1:],
                         RewardParams(v_ref=env.layout.v_ref))
    np.testing.assert_allclose(rew[keep], expect[keep])
    assert (rew[~present_step] == 0).all()


def test_render_frame_and_gif(tmp_path):
    from isgmt_train.sim.render import render_frame, save_gif

    st = core.reset(SimConfig(), 0, 2)
    frame = render_frame(st, world=1, size=(160, 120))
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 0
    path = save_gif([frame, frame], tmp_path / "a.gif")
    assert path.stat().st_size > 100


def test_learned_social_actions_drive_the_social_slots():
    cfg = SimConfig(scenario="t-intersection")
    st = core.reset(cfg, 2, 8)
    stop = np.zeros((8, cfg.n_social), int)  # every social slot asks for 0 m/s
    for _ in range(80):
        st, *_ = core.step(st, np.zeros(8, int), stop)
    # vehicles present from the start have braked to a standstill (spawns enter moving)
    old = st.valid[:, 1:] & (st.vehicle_id[:, 1:] <= 3)
    assert old.any() and np.all(st.v[:, 1:][old] < 0.5)
    with pytest.raises(InputError):
        core.step(st, np.zeros(8, int), "nonsense")


def test_action_repeat_equals_repeated_steps():
    one = SimConfig(action_repeat=1)
    two = SimConfig(action_repeat=2)
    a, b = core.reset(one, 7, 16), core.reset(two, 7, 16)
    ra = np.zeros(16)
    for _ in range(2):
        a, r, te, tr, _ = core.step(a, np.full(16, 2))
        ra += r
    b, rb, te2, tr2, _ = core.step(b, np.full(16, 2))
    live = ~(te | te2)
    np.testing.assert_allclose(a.s[live], b.s[live])
    np.testing.assert_allclose(ra[live], rb[live], rtol=1e-6)
    assert two.max_steps == one.max_steps  # the time limit is in seconds, not policy steps
