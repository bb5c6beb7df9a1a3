"""Candidate speed profiles: kinematics, limits, leader constraint, twins, matching the observation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from isgmt_data.behaviour import DT
from isgmt_data.irl.candidates import (
    CandidateConfig,
    candidate_profiles,
    distinct_prefixes,
    match_prefix,
)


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
    law=st.sampled_from(["accel", "target"]),
)
def test_kinematics_hold_for_any_state(v0, v_max, band, law):
    cfg = CandidateConfig(speed_band=band, law=law)
    p = candidate_profiles(np.array([v0]), v_max, config=cfg)
    dv = np.diff(p.v, axis=2) / DT
    # acceleration limits and no reversing
    assert dv.max() <= cfg.a_acc + 1e-9
    assert dv.min() >= -cfg.a_dec - 1e-9
    assert p.v.min() >= 0.0
    # displacement is exactly the trapezoid of the step speeds (piecewise-linear speed)
    np.testing.assert_allclose(np.diff(p.ds, axis=2), 0.5 * (p.v[..., 1:] + p.v[..., :-1]) * DT, atol=1e-12)
    # within [0, v_max] and ordered: final speeds never decrease with the index
    final = p.v[0, :, -1]
    assert np.all(np.diff(final) >= -1e-9)
    assert final.max() <= max(v_max, v0) + 1e-9


def test_acceleration_levels_hold_and_stop_at_the_limits():
    cfg = CandidateConfig(n_candidates=7, a_acc=2.0, a_dec=4.5)
    np.testing.assert_allclose(cfg.accelerations(), [-4.5, -3.0, -1.5, 0.0, 2 / 3, 4 / 3, 2.0])
    p = candidate_profiles(np.array([8.0]), 10.0, config=cfg)
    acc = np.diff(p.v[0], axis=1) / DT
    # the braking levels hold for the whole horizon (none reaches 0 from 8 m/s in 2 s
    # except -4.5, which stops at 0 and stays), the accelerating ones stop at v_max
    np.testing.assert_allclose(acc[1:3], [[-3.0] * 20, [-1.5] * 20])
    assert p.v[0, 0, -1] == 0.0 and p.v[0, 3, -1] == 8.0
    assert p.v[0, 4, -1] == pytest.approx(8.0 + 2 / 3 * 2.0)
    assert np.all(p.v[0, 5:, -1] == pytest.approx(10.0))
    assert acc[6, 0] == pytest.approx(2.0)


def test_targets_span_the_clipped_band_without_collapsing():
    cfg = CandidateConfig(n_candidates=5, speed_band=4.0)
    t = cfg.targets(np.array([1.0, 13.9, 20.0]), np.array([13.9, 13.9, 13.9]))
    np.testing.assert_allclose(t[0], [0.0, 1.25, 2.5, 3.75, 5.0])
    np.testing.assert_allclose(t[1], [9.9, 10.9, 11.9, 12.9, 13.9])
    # faster than the cap: the band is taken below the cap, still distinct
    np.testing.assert_allclose(t[2], t[1])


def test_leader_constraint_keeps_a_gap():
    cfg = CandidateConfig(law="target")
    gap0, u_lead = 8.0, 2.0
    p = candidate_profiles(np.array([12.0]), 13.9, np.array([gap0]), np.array([u_lead]), config=cfg)
    t = np.arange(cfg.horizon_steps + 1) * DT
    gap = gap0 + u_lead * t - p.ds[0]
    assert gap.min() > 0.5  # braking keeps every candidate behind the leader
    free = candidate_profiles(np.array([12.0]), 13.9, config=cfg)
    assert np.all(p.ds[0, :, -1] <= free.ds[0, :, -1] + 1e-9)
    assert p.ds[0, -1, -1] < free.ds[0, -1, -1] - 5.0


def test_twins_are_dropped_and_only_twins():
    cfg = CandidateConfig(n_candidates=13)  # accel law, commit 2 steps
    M = cfg.commit
    # moving freely: every level is its own candidate; standing: the braking levels and 0
    # all stand still, so they are one candidate (the first of them); at the speed cap the
    # accelerating levels all hold it, as level 0 does
    p = candidate_profiles(np.array([6.0, 0.0, 13.9]), 13.9, config=cfg)
    ok = distinct_prefixes(p, M, cfg.prefix_tol)
    assert ok[0].all()
    np.testing.assert_array_equal(ok[1], [True] + [False] * 6 + [True] * 6)
    np.testing.assert_array_equal(ok[2], [True] * 7 + [False] * 6)
    # behind a close leader the IDM cap merges the levels above it
    q = candidate_profiles(np.array([10.0]), 13.9, np.array([20.0]), np.array([8.0]), config=cfg)
    okq = distinct_prefixes(q, M, cfg.prefix_tol)
    assert 1 < okq.sum() < cfg.n_candidates
    # the kept candidates are pairwise distinguishable, every dropped one has a kept twin
    for d, keep in [(0, ok[1]), (1, ok[2])]:
        end = np.stack([p.v[d + 1, :, M], p.ds[d + 1, :, M] / (M * DT)], axis=-1)
        gap = np.abs(end[:, None] - end[None, :]).max(axis=-1)
        kept = np.nonzero(keep)[0]
        assert (gap[np.ix_(kept, kept)] + np.eye(len(kept)) * 1e9 >= cfg.prefix_tol).all()
        assert all((gap[k, kept] < cfg.prefix_tol).any() for k in np.nonzero(~keep)[0])


def test_match_prefix_finds_the_chosen_candidate():
    cfg = CandidateConfig(n_candidates=13)
    p = candidate_profiles(np.array([0.0, 6.0, 9.0]), 13.9, config=cfg)
    ok = distinct_prefixes(p, cfg.commit, cfg.prefix_tol)
    k = np.array([0, 2, 11])
    rng = np.random.default_rng(0)
    M = cfg.commit
    noise = rng.uniform(-5e-4, 5e-4, size=(2, 3))  # the CSV's rounding
    v_end = p.v[np.arange(3), k, M] + noise[0]
    ds_end = p.ds[np.arange(3), k, M] + noise[1]
    choice, err = match_prefix(p, ok, v_end, ds_end, M)
    np.testing.assert_array_equal(choice, k)
    assert (err < 1e-2).all()
    # an observed twin maps to the kept one of its twins
    c2, _ = match_prefix(p, ok, p.v[:, 3, M], p.ds[:, 3, M], M)  # standing: level 3 = level 0
    assert c2[0] == 0 and c2[1] == 3


def test_bad_config_is_refused():
    with pytest.raises(ValueError):
        CandidateConfig(horizon_steps=0)
    with pytest.raises(ValueError):
        CandidateConfig(n_candidates=1)
    with pytest.raises(ValueError):
        CandidateConfig(a_dec=0.0)
    with pytest.raises(ValueError, match="law"):
        CandidateConfig(law="jerk")
    with pytest.raises(ValueError, match="commit_steps"):
        CandidateConfig(commit_steps=21)
