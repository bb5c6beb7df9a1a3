"""The numpy IDM (isgmt_data.idm) on cases whose value is known in closed form."""

import numpy as np
import pytest

from isgmt_data.idm import GAP_FLOOR, desired_gap, idm_acceleration

P = dict(accel=2.0, decel=4.0, s0=2.0, time_headway=1.5)  # sqrt(a·b) = 2.83, 2·sqrt(a·b) = 5.66


def test_free_road_follows_the_free_term():
    v = np.array([0.0, 5.0, 10.0, 12.0])
    got = idm_acceleration(v, 10.0, np.inf, 0.0, **P)
    np.testing.assert_allclose(got, 2.0 * (1.0 - (v / 10.0) ** 4), rtol=1e-15)
    assert got[0] == 2.0 and got[1] == 2.0 * (1.0 - 1.0 / 16.0) and got[2] == 0.0
    assert got[3] < 0.0  # above the desired speed it slows down


def test_delta_is_the_exponent_of_the_free_term():
    assert idm_acceleration(5.0, 10.0, np.inf, 0.0, delta=2.0, **P) == pytest.approx(2.0 * 0.75)
    assert idm_acceleration(5.0, 10.0, np.inf, 0.0, delta=3.0, **P) == pytest.approx(2.0 * (1 - 0.125))


def test_desired_gap_jam_headway_and_closing_terms():
    assert desired_gap(0.0, 0.0, decel=4.0, accel=1.0, s0=2.0, time_headway=1.5) == 2.0
    assert desired_gap(10.0, 10.0, decel=4.0, accel=1.0, s0=2.0, time_headway=1.5) == 17.0
    # closing on a standing obstacle at 10 m/s: + v·Δv / (2·sqrt(a·b)) = 100 / 4
    assert desired_gap(10.0, 0.0, decel=4.0, accel=1.0, s0=2.0, time_headway=1.5) == 42.0
    # a much faster leader never makes the desired gap smaller than the jam gap
    assert desired_gap(2.0, 30.0, decel=4.0, accel=1.0, s0=2.0, time_headway=1.5) == 2.0


def test_standing_behind_a_standing_obstacle():
    # at the jam gap the free and the interaction term cancel: equilibrium
    assert idm_acceleration(0.0, 10.0, 2.0, 0.0, **P) == 0.0
    # at half the jam gap: accel · (1 − 2²)
    assert idm_acceleration(0.0, 10.0, 1.0, 0.0, **P) == -3.0 * 2.0
    # touching: the gap is floored, a large but finite braking demand
    got = idm_acceleration(0.0, 10.0, 0.0, 0.0, **P)
    assert got == 2.0 * (1.0 - (2.0 / GAP_FLOOR) ** 2)


def test_following_at_the_desired_gap_only_the_free_term_is_lost():
    # same speed as the leader, gap = s0 + v·T: the interaction term is exactly accel
    v = 8.0
    gap = 2.0 + v * 1.5
    assert idm_acceleration(v, 16.0, gap, v, **P) == pytest.approx(2.0 * ((1 - 0.5**4) - 1.0))


def test_infinite_desired_speed_gives_the_interaction_term_alone():
    v, gap, v_lead = np.array([0.0, 6.0, 10.0]), np.array([5.0, 20.0, 30.0]), np.array([0.0, 3.0, 12.0])
    s_star = 2.0 + np.maximum(v * 1.5 + v * (v - v_lead) / (2.0 * np.sqrt(8.0)), 0.0)
    want = 2.0 * (1.0 - (s_star / gap) ** 2)
    np.testing.assert_allclose(idm_acceleration(v, np.inf, gap, v_lead, **P), want, rtol=1e-14)


def test_interaction_weight_scales_and_zero_drops_the_interaction():
    free = idm_acceleration(5.0, 10.0, np.inf, 0.0, **P)
    assert idm_acceleration(5.0, 10.0, 3.0, 0.0, interaction_weight=0.0, **P) == free
    full = idm_acceleration(5.0, 10.0, 3.0, 0.0, **P)
    half = idm_acceleration(5.0, 10.0, 3.0, 0.0, interaction_weight=0.5, **P)
    assert half == pytest.approx(0.5 * (free + full))


def test_free_accel_replaces_accel_in_the_free_term_only():
    # free term 1.5·(1 − 1/16); interaction term accel·(s*/gap)² with s* = 2 + 7.5 + 25/5.66
    s_star = 2.0 + 7.5 + 25.0 / (2.0 * np.sqrt(8.0))
    got = idm_acceleration(5.0, 10.0, 20.0, 0.0, free_accel=1.5, **P)
    assert got == pytest.approx(1.5 * (1.0 - 1.0 / 16.0) - 2.0 * (s_star / 20.0) ** 2)
    assert idm_acceleration(5.0, 10.0, np.inf, 0.0, free_accel=1.5, **P) == pytest.approx(1.5 * 15.0 / 16.0)


def test_no_desired_speed_brakes_to_standstill():
    got = idm_acceleration(np.array([0.0, 3.0]), 0.0, np.inf, 0.0, **P)
    np.testing.assert_array_equal(got, [0.0, 2.0 * (-3.0 / 0.5)])
    assert idm_acceleration(3.0, -1.0, np.inf, 0.0, stop_time=2.0, **P) == 2.0 * (-1.5)


def test_broadcasts_over_arrays_and_parameters():
    v = np.zeros((4, 1))
    gap = np.array([[1.0, 2.0, 4.0]])
    got = idm_acceleration(v, 10.0, gap, 0.0, accel=np.array([[1.0], [2.0], [3.0], [4.0]]),
                           decel=4.0, s0=2.0, time_headway=1.5)
    assert got.shape == (4, 3)
    np.testing.assert_allclose(got, np.arange(1.0, 5.0)[:, None] * (1.0 - (2.0 / gap) ** 2))


def test_the_shortcuts_give_the_general_formulas_value_and_shape():
    # v_des = inf skips the free term and weight 0 the interaction: the same numbers as an
    # array v_des (general path) and a zero weight array, and the broadcast shape kept
    v = np.array([[0.0, 4.0, 9.0]])
    gap, v_lead = np.array([[5.0, 12.0, 40.0]]), np.array([[0.0, 5.0, 8.0]])
    inf = np.full(v.shape, np.inf)
    np.testing.assert_array_equal(idm_acceleration(v, np.inf, gap, v_lead, **P),
                                  idm_acceleration(v, inf, gap, v_lead, **P))
    np.testing.assert_array_equal(idm_acceleration(v, 10.0, gap, v_lead, interaction_weight=0.0, **P),
                                  idm_acceleration(v, 10.0, gap, v_lead, interaction_weight=np.zeros(v.shape), **P))
    both = idm_acceleration(v, np.inf, gap, v_lead, interaction_weight=0.0, **P)
    assert both.shape == v.shape and np.all(both == P["accel"])
