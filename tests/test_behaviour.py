"""The behaviour model of SPEC §3: values, signs, broadcasting, torch compatibility."""

import numpy as np
import pytest

from isgmt_data import behaviour as bm


def test_constants_match_spec():
    assert bm.DT == 0.1
    assert (bm.C_V, bm.C_EXIT, bm.C_COL) == (0.05, 3.0, 3.0)
    assert bm.GUIDING_BETAS == (-1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
    assert (bm.BETA_MIN, bm.BETA_MAX, bm.KL_RADIUS) == (-1.0, 3.0, 0.5)


def test_r1_r2_values():
    p = bm.RewardParams(v_ref=10.0)
    assert bm.r1(10.0, False, False, p) == pytest.approx(0.05)
    assert bm.r1(5.0, True, False, p) == pytest.approx(0.025 + 3.0)
    assert bm.r1(0.0, False, True, p) == pytest.approx(-3.0)
    assert bm.r2(10.0, False, p) == pytest.approx(0.05)
    assert bm.r2(10.0, True, p) == pytest.approx(0.05 - 3.0)


def test_aggressive_beta_prefers_slow_partner():
    """β < 0 is rewarded when the partner is slow; β > 0 when it is fast (SPEC §3)."""
    p = bm.RewardParams(v_ref=10.0)
    slow, fast = 1.0, 9.0
    for beta, prefers_slow in [(-1.0, True), (0.0, None), (2.0, False)]:
        r_slow = bm.step_reward(8.0, slow, False, False, beta, p)
        r_fast = bm.step_reward(8.0, fast, False, False, beta, p)
        if prefers_slow is None:
            assert r_slow == pytest.approx(r_fast)
        else:
            assert (r_slow > r_fast) == prefers_slow


def test_broadcasts_over_candidates_and_betas():
    p = bm.RewardParams(v_ref=9.0)
    speed = np.linspace(0, 9, 12).reshape(3, 4)
    partner = np.full((3, 4), 4.5)
    beta = np.array([-1.0, 0.0, 3.0])[:, None]
    r = bm.step_reward(speed, partner, np.zeros((3, 4), bool), np.zeros((3, 4), bool), beta, p)
    assert r.shape == (3, 4)
    expected = 0.05 * speed / 9.0 + beta * 0.05 * 4.5 / 9.0
    np.testing.assert_allclose(r, expected)


def test_works_on_torch_tensors():
    torch = pytest.importorskip("torch")
    p = bm.RewardParams(v_ref=10.0)
    v = torch.tensor([0.0, 10.0])
    out = bm.step_reward(v, v, torch.tensor([False, True]), torch.tensor([True, False]), 0.5, p)
    np.testing.assert_allclose(out.numpy(), [-3.0 - 1.5, 0.05 + 3.0 + 0.025], rtol=1e-6)


def test_v_ref_must_be_positive():
    with pytest.raises(ValueError):
        bm.RewardParams(v_ref=0.0)
