"""Candidate speed profiles: kinematics, limits, leader constraint, observed swap-in."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from isgmt_data.behaviour import DT
from isgmt_data.irl.candidates import CandidateConfig, Profiles, candidate_profiles, replace_nearest


def test_shapes_and_initial_state():
    cfg = CandidateConfig(horizon_steps=20, n_candidates=9)
    v0 = np.array([0.0, 5.0, 13.0])
    p = candidate_profiles(v0, 13.9, config=cfg)
    assert p.v.shape == (3, 9, 21) and p.ds.shape == (3, 9, 21)
    np.testing.assert_allclose(p.v[:, :, 0], np.repeat(v0[:, None], 9, axis=1))
    np.testing.assert_array_equal(p.ds[:, :, 0], 0.0)


@settings(max_examples=60, deadline=None)
@given(
    v0=st.floats(0.0, 20.0),
    v_max=st.floats(2.0, 16.0),
    band=st.floats(0.5, 6.0),
)
def test_kinematics_hold_for_any_state(v0, v_max, band):
    cfg = CandidateConfig(speed_band=band)
    p = candidate_profiles(np.array([v0]), v_max, config=cfg)
    dv = np.diff(p.v, axis=2) / DT
    # acceleration limits and no reversing
    assert dv.max() <= cfg.a_acc + 1e-9
    assert dv.min() >= -cfg.a_dec - 1e-9
    assert p.v.min() >= 0.0
    # displacement is exactly the trapezoid of the step speeds (piecewise-linear speed)
    np.testing.assert_allclose(np.diff(p.ds, axis=2), 0.5 * (p.v[..., 1:] + p.v[..., :-1]) * DT, atol=1e-12)
    # targets within [0, v_max] and ordered: final speeds never decrease with the index
    final = p.v[0, :, -1]
    assert np.all(np.diff(final) >= -1e-9)
    assert final.max() <= max(v_max, v0) + 1e-9


def test_targets_span_the_clipped_band_without_collapsing():
    cfg = CandidateConfig(n_candidates=5, speed_band=4.0)
    t = cfg.targets(np.array([1.0, 13.9, 20.0]), np.array([13.9, 13.9, 13.9]))
    np.testing.assert_allclose(t[0], [0.0, 1.25, 2.5, 3.75, 5.0])
    np.testing.assert_allclose(t[1], [9.9, 10.9, 11.9, 12.9, 13.9])
    # faster than the cap: the band is taken below the cap, still distinct
    np.testing.assert_allclose(t[2], t[1])


def test_leader_constraint_keeps_a_gap():
    cfg = CandidateConfig()
    gap0, u_lead = 8.0, 2.0
    p = candidate_profiles(np.array([12.0]), 13.9, np.array([gap0]), np.array([u_lead]), config=cfg)
    t = np.arange(cfg.horizon_steps + 1) * DT
    gap = gap0 + u_lead * t - p.ds[0]
    assert gap.min() > 0.5  # braking keeps every candidate behind the leader
    free = candidate_profiles(np.array([12.0]), 13.9, config=cfg)
    assert np.all(p.ds[0, :, -1] <= free.ds[0, :, -1] + 1e-9)
    assert p.ds[0, -1, -1] < free.ds[0, -1, -1] - 5.0


def test_replace_nearest_swaps_in_the_observation():
    p = candidate_profiles(np.array([6.0, 9.0]), 13.9)
    k = np.array([2, 7])
    obs_v = p.v[np.arange(2), k] + 0.001  # a slightly noisy observation of candidate k
    obs_ds = p.ds[np.arange(2), k]
    q, nearest = replace_nearest(p, obs_v, obs_ds)
    np.testing.assert_array_equal(nearest, k)
    assert isinstance(q, Profiles) and q.v.shape == p.v.shape
    np.testing.assert_allclose(q.v[:, 0], obs_v)
    for d in range(2):
        rest = np.delete(p.v[d], k[d], axis=0)
        np.testing.assert_allclose(q.v[d, 1:], rest)


def test_bad_config_is_refused():
    with pytest.raises(ValueError):
        CandidateConfig(horizon_steps=0)
    with pytest.raises(ValueError):
        CandidateConfig(n_candidates=1)
    with pytest.raises(ValueError):
        CandidateConfig(a_dec=0.0)
