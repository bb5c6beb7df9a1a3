"""The reward wrapper multiplies each world's reward by p_nat(β)/p_train(β) of its episode."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from isgmt_data.density import parse_spec
from isgmt_data.errors import InputError
from isgmt_train.ego.schemes import make_training_distribution
from isgmt_train.ego.weighting import ImportanceWeightedReward
from isgmt_train.sim.sb3 import make_sb3_env

P_NAT = parse_spec("normal:1.5,0.5")


def _pair(training, n=16, seed=5):
    """The same seeded worlds twice: one raw, one wrapped."""
    kw = dict(num_envs=n, seed=seed, beta=training, time_limit=1.5)
    return make_sb3_env("t-intersection", **kw), ImportanceWeightedReward(
        make_sb3_env("t-intersection", **kw), training)


def _expected_log_w(scheme, beta):
    if scheme in ("gep", "nep"):
        return np.zeros_like(beta)
    # closed forms, independent of the evaluation module: N(1.5, 0.5²) over U(-1, 3)
    return stats.norm.logpdf(beta, 1.5, 0.5) - np.log(1.0 / 4.0)


@pytest.mark.parametrize("scheme", ["gis", "gep", "nep"])
def test_reward_times_ratio_per_world_across_episode_ends(scheme):
    training = make_training_distribution(scheme, P_NAT)
    raw, wrapped = _pair(training)
    raw.reset()
    wrapped.reset()
    rng = np.random.default_rng(0)
    n_done = 0
    for _ in range(40):  # 4 s at 0.1 s: every world ends at least twice (1.5 s limit)
        beta_before = raw.state.world_beta.copy()
        np.testing.assert_array_equal(beta_before, wrapped.state.world_beta)
        a = rng.integers(0, 3, raw.num_envs)
        _, r_raw, d_raw, _ = raw.step(a)
        _, r_w, d_w, infos = wrapped.step(a)
        np.testing.assert_array_equal(d_raw, d_w)
        expect = r_raw.astype(np.float64) * np.exp(_expected_log_w(scheme, beta_before))
        np.testing.assert_allclose(r_w, expect, rtol=2e-6, atol=1e-7)
        for w in np.flatnonzero(d_w):
            assert infos[w]["log_weight"] == pytest.approx(_expected_log_w(scheme, beta_before[w]), abs=1e-9)
        n_done += int(d_w.sum())
    assert n_done >= 2 * raw.num_envs
    if scheme == "gis":  # the worlds really have different weights
        assert np.ptp(wrapped.log_w) > 0.5


def test_unweighted_schemes_give_identical_rewards():
    for scheme in ("gep", "nep"):
        training = make_training_distribution(scheme, P_NAT)
        raw, wrapped = _pair(training, n=8, seed=1)
        raw.reset()
        wrapped.reset()
        for _ in range(20):
            a = np.full(8, 2)
            r0 = raw.step(a)[1]
            r1 = wrapped.step(a)[1]
            np.testing.assert_array_equal(r0, r1)
        np.testing.assert_array_equal(wrapped.log_w, 0.0)


def test_ceis_mixture_weights_use_the_whole_mixture_density():
    training = make_training_distribution("ceis", P_NAT, proposals=[0.0, 2.0])
    env = ImportanceWeightedReward(make_sb3_env("t-intersection", num_envs=32, seed=2,
                                                beta=training, time_limit=1.0), training)
    env.reset()
    b = env.state.world_beta
    q = 0.5 * stats.truncnorm.pdf(b, (-1 - 0.0) / 0.5, (3 - 0.0) / 0.5, 0.0, 0.5) + \
        0.5 * stats.truncnorm.pdf(b, (-1 - 2.0) / 0.5, (3 - 2.0) / 0.5, 2.0, 0.5)
    np.testing.assert_allclose(env.log_w, stats.norm.logpdf(b, 1.5, 0.5) - np.log(q), rtol=1e-9)


def test_per_vehicle_beta_is_refused():
    training = make_training_distribution("gis", P_NAT)
    env = make_sb3_env("t-intersection", num_envs=2, seed=0, beta=training, beta_mode="vehicle")
    with pytest.raises(InputError, match="scenario"):
        ImportanceWeightedReward(env, training)
