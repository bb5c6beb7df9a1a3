"""The compiled candidate profiles and twin check against the NumPy versions they replaced.

``candidate_profiles`` and ``distinct_prefixes`` are shared by the synthetic drivers and
the IRL; their kernels (issue 13: extract of one hour < 60 s) must compute what the array
versions computed, bit for bit. The references below are those versions' arithmetic,
verbatim (commit e6efb14; the input normalisation and the committed end are the module's
own, which the kernels do not replace), run on random states with and without leaders, both candidate laws,
standing and fast vehicles, touching leaders and nearly equal candidates.
"""

from __future__ import annotations

import numpy as np
import pytest

from isgmt_data.behaviour import DT
from isgmt_data.idm import idm_acceleration
from isgmt_data.irl.candidates import (
    CandidateConfig,
    Profiles,
    _committed_end,
    _profile_inputs,
    candidate_profiles,
    distinct_prefixes,
)


def _reference_profiles(v0, v_max, leader_gap=None, leader_speed=None, config=None):
    cfg = config or CandidateConfig()
    v0, vmax, gap0, u_lead = _profile_inputs(v0, v_max, leader_gap, leader_speed)  # shared, not under test
    n = len(v0)
    accel = cfg.law == "accel"
    target = None if accel else cfg.targets(v0, vmax)  # (n, K)
    levels = cfg.accelerations()[None, :] if accel else None
    has_leader = np.isfinite(gap0)[:, None]
    gap0f = np.where(np.isfinite(gap0), gap0, 0.0)[:, None]

    H, K = cfg.horizon_steps, cfg.n_candidates
    v = np.empty((n, K, H + 1))
    ds = np.empty((n, K, H + 1))
    v[:, :, 0] = v0[:, None]
    ds[:, :, 0] = 0.0
    vi = np.repeat(v0[:, None], K, axis=1)
    si = np.zeros((n, K))
    for i in range(1, H + 1):
        if accel:
            a = np.where(levels > 0, np.minimum(levels, np.maximum(vmax[:, None] - vi, 0.0) / DT), levels)
        else:
            a = np.clip((target - vi) / (cfg.relax_time or DT), -cfg.a_dec, cfg.a_acc)
        if np.any(has_leader):
            gap = gap0f + u_lead[:, None] * (i - 1) * DT - si
            a_int = idm_acceleration(
                vi, np.inf, gap, u_lead[:, None], accel=cfg.idm_accel, decel=cfg.idm_decel,
                s0=cfg.idm_s0, time_headway=cfg.idm_time_headway,
            )
            a = np.where(has_leader, np.minimum(a, a_int), a)
        a = np.maximum(a, -cfg.b_max)
        v_new = np.maximum(vi + a * DT, 0.0)
        si = si + 0.5 * (vi + v_new) * DT
        vi = v_new
        v[:, :, i] = vi
        ds[:, :, i] = si
    return Profiles(v=v, ds=ds)


def _reference_distinct(profiles, steps, tol):
    end = _committed_end(profiles, steps)  # shared, not under test
    diff = np.abs(end[:, :, None, :] - end[:, None, :, :]).max(axis=-1)  # (n, K, K)
    K = end.shape[1]
    earlier = np.tri(K, K, -1, dtype=bool).T  # [j, k]: j < k
    twin = (diff < tol) & earlier[None]
    return ~twin.any(axis=1)


def _state(rng, n):
    v0 = np.where(rng.random(n) < 0.2, 0.0, rng.uniform(0.0, 16.0, n))  # some standing
    v_max = rng.uniform(5.0, 16.0, n)
    gap = np.where(rng.random(n) < 0.4, np.inf, rng.uniform(-1.0, 60.0, n))  # touching leaders too
    u_lead = np.where(rng.random(n) < 0.1, np.nan, rng.uniform(0.0, 14.0, n))
    return v0, v_max, gap, u_lead


@pytest.mark.parametrize("config", [
    CandidateConfig(),
    CandidateConfig(law="target", n_candidates=9),
    CandidateConfig(law="target", relax_time=0.8, horizon_steps=12, commit_steps=4),
    CandidateConfig(n_candidates=5, a_acc=3.0, b_max=6.0, idm_s0=2.0),
])
def test_profiles_and_twins_equal_the_array_versions(config):
    rng = np.random.default_rng(11)
    twins = 0
    for _ in range(5):
        v0, v_max, gap, u_lead = _state(rng, 300)
        for lead in ((gap, u_lead), (None, None)):
            got = candidate_profiles(v0, v_max, *lead, config=config)
            ref = _reference_profiles(v0, v_max, *lead, config=config)
            np.testing.assert_array_equal(got.v, ref.v)
            np.testing.assert_array_equal(got.ds, ref.ds)
            for tol in (config.prefix_tol, 0.3, 0.0):
                ok = distinct_prefixes(got, config.commit, tol)
                np.testing.assert_array_equal(ok, _reference_distinct(ref, config.commit, tol))
                twins += int((~ok).sum())
    assert twins > 0  # some candidates are twins (the test sees both outcomes)


def test_scalar_speed_limit_and_no_decisions():
    got = candidate_profiles(np.array([3.0, 9.0]), 13.9)
    ref = _reference_profiles(np.array([3.0, 9.0]), 13.9)
    np.testing.assert_array_equal(got.v, ref.v)
    empty = candidate_profiles(np.zeros(0), 13.9)
    assert empty.v.shape == (0, CandidateConfig().n_candidates, CandidateConfig().horizon_steps + 1)
    assert distinct_prefixes(empty, 2, 0.01).shape == (0, CandidateConfig().n_candidates)
