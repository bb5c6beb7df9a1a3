"""The Gaussian observation model of the IRL (issue 14): choices read from noisy tracks.

Features are drawn from the choice model (:func:`sample_decision_features`); each
candidate gets a point ``m_k`` where its committed stretch would end (in m/s, on the
line of end speed and mean speed, placed by its R1: similar candidates end near each
other, as neighbouring accelerations do), and the track shows the chosen one's point
plus Gaussian noise of a known covariance. Features then hold what
:func:`~isgmt_data.irl.features.build_features` gives: the nearest candidate in column 0
and every candidate's miss of the observation.
"""

from __future__ import annotations

import numpy as np
import pytest

from isgmt_data.irl.estimator import MaxEntBetaEstimator, _evaluate, observation_weights
from isgmt_data.irl.types import DecisionFeatures, chosen_first
from isgmt_data.synth import sample_decision_features

LAM = 8.0
#: covariance of the observation error [m²/s²]: end speed and mean speed, correlated
#: as the smoothed tracks' (sd 0.08 / 0.045 m/s, correlation 0.95)
COV = np.array([[0.08**2, 0.95 * 0.08 * 0.045], [0.95 * 0.08 * 0.045, 0.045**2]])


def noisy_features(beta: np.ndarray, seed: int, cov: np.ndarray | None = COV, n_decisions: int = 40):
    """Features of drivers of known β observed through Gaussian noise of ``cov``.

    Candidates end at ``m_k = 0.6·R1_k·(1, 0.5)`` m/s plus 5 mm of spread (candidates of
    a decision are ≈ 0.05–0.1 m/s apart, the spacing of the 0.2-s accelerations); the
    nearest candidate goes to column 0 (``cov=None``: no noise, the true one).
    """
    f = sample_decision_features(beta, LAM, n_decisions=n_decisions, seed=seed)
    rng = np.random.default_rng(10_000 + seed)
    n, k = f.r1.shape
    m = 0.6 * f.r1[..., None] * np.array([1.0, 0.5]) + rng.normal(0.0, 0.005, (n, k, 2))
    obs = m[:, 0, :].copy()
    if cov is not None:
        obs += rng.multivariate_normal(np.zeros(2), cov, n)
    res = m - obs[:, None, :]
    err = np.where(f.valid, np.abs(res).max(axis=-1), np.inf)
    near = np.argmin(err, axis=1)
    r1, r2, valid, rv, rm = chosen_first(near, f.r1, f.r2, f.valid, res[..., 0], res[..., 1])
    return DecisionFeatures(r1=r1, r2=r2, valid=valid, vehicle=f.vehicle, recording_id=f.recording_id,
                            track_id=f.track_id, vehicle_class=f.vehicle_class,
                            residual=np.stack([rv, rm], axis=-1)), float(np.mean(near == 0))


def test_gaussian_observation_recovers_lambda_where_the_nearest_match_fails():
    """Over 3 datasets (300 vehicles × 40 decisions, about half the nearest candidates
    wrong): the nearest match makes the choices look random (λ̂ ≈ 0.63 λ measured); the
    Gaussian observation model with Σ estimated by EM gets λ within 10 % (measured within
    3 %) and the observation's standard deviations within 20 % (measured within 1 %)."""
    rng = np.random.default_rng(0)
    lam_near, lam_soft, sd_soft, hits = [], [], [], []
    for rep in range(3):
        beta = rng.uniform(0.0, 2.0, 300)
        feats, hit = noisy_features(beta, seed=rep)
        hits.append(hit)
        near = MaxEntBetaEstimator(observation="nearest").fit(feats)
        soft = MaxEntBetaEstimator().fit(feats)  # "auto": the misses say the tracks are noisy
        assert soft.observation_ == "gaussian" and near.observation_ == "nearest"
        lam_near.append(near.lambda_)
        lam_soft.append(soft.lambda_)
        sd_soft.append(np.sqrt(np.diag(soft.observation_cov_)))
    assert 0.3 < np.mean(hits) < 0.7  # the case the brief describes: the nearest is often a neighbour
    assert np.mean(lam_near) < 0.75 * LAM
    assert abs(np.mean(lam_soft) / LAM - 1.0) < 0.10
    assert np.all(np.abs(np.mean(sd_soft, axis=0) / np.sqrt(np.diag(COV)) - 1.0) < 0.20)


def test_gaussian_observation_beta_coverage():
    """β̂ under the observation model (Σ and λ given): 90 % intervals cover 0.85–0.95 of
    the interior vehicles; with the nearest match they do not (the choices are wrong)."""
    rng = np.random.default_rng(1)
    beta = rng.uniform(0.0, 2.0, 600)
    feats, _ = noisy_features(beta, seed=7, n_decisions=60)
    soft = MaxEntBetaEstimator(lam=LAM, observation="gaussian", observation_cov=COV, prior=None).fit(feats)
    near = MaxEntBetaEstimator(lam=LAM, observation="nearest", prior=None).fit(feats)
    ok = soft.identifiable_ & ~soft.at_bound_ & ~near.at_bound_
    cover = np.abs(soft.beta_ - beta)[ok] <= 1.645 * soft.beta_se_[ok]
    cover_near = np.abs(near.beta_ - beta)[ok] <= 1.645 * near.beta_se_[ok]
    assert ok.sum() > 300
    assert 0.85 <= cover.mean() <= 0.95
    assert cover_near.mean() < 0.8


def test_exact_tracks_keep_the_nearest_match_bit_for_bit():
    """Misses of the CSV's rounding (1e-4 m/s): "auto" takes the nearest candidate, and
    the fit is the one of features without residuals, to the bit."""
    rng = np.random.default_rng(2)
    beta = rng.uniform(0.0, 2.0, 100)
    f = sample_decision_features(beta, LAM, n_decisions=30, seed=3)
    res = rng.normal(0.0, 1e-4, f.r1.shape + (2,))
    with_res = DecisionFeatures(r1=f.r1, r2=f.r2, valid=f.valid, vehicle=f.vehicle, recording_id=f.recording_id,
                                track_id=f.track_id, vehicle_class=f.vehicle_class, residual=res)
    a = MaxEntBetaEstimator().fit(f)
    b = MaxEntBetaEstimator().fit(with_res)
    assert b.observation_ == "nearest" and b.observation_cov_ is None
    assert a.lambda_ == b.lambda_
    np.testing.assert_array_equal(a.beta_, b.beta_)
    np.testing.assert_array_equal(a.beta_se_, b.beta_se_)


def test_gaussian_observation_needs_residuals():
    f = sample_decision_features(np.array([0.0, 1.0]), LAM, seed=0)
    with pytest.raises(ValueError, match="residuals"):
        MaxEntBetaEstimator(observation="gaussian").fit(f)


def test_soft_likelihood_derivatives_and_curves():
    """Gradient and observed information of the summed likelihood match central
    differences of its log-likelihood; the curves equal the likelihood on the grid."""
    rng = np.random.default_rng(4)
    beta = rng.uniform(0.0, 2.0, 50)
    feats, _ = noisy_features(beta, seed=11)
    est = MaxEntBetaEstimator(lam=LAM, observation="gaussian", observation_cov=COV)
    est.fit(feats)
    dec = est._decisions
    assert dec.w is not None
    b0 = np.full(50, 0.7)
    h = 1e-4
    ll, g, info = _evaluate(dec, b0, LAM)
    llp, gp, _ = _evaluate(dec, b0 + h, LAM)
    llm, gm, _ = _evaluate(dec, b0 - h, LAM)
    np.testing.assert_allclose(g, (llp - llm) / (2 * h), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(info, -(gp - gm) / (2 * h), rtol=1e-4, atol=1e-5)
    grid = np.array([0.0, 0.7, 1.4])
    curves = est.loglik_curves(grid)
    direct = np.stack([_evaluate(dec, np.full(50, b), LAM)[0] for b in grid], axis=1)
    direct -= direct.max(axis=1, keepdims=True)
    np.testing.assert_allclose(curves, direct, atol=2e-3)
    # weights: 1 at each decision's best candidate, 0 at invalid ones
    w = observation_weights(feats.residual, feats.valid, COV)
    assert np.allclose(w.max(axis=0), 1.0) and np.all(w[~feats.valid.T] == 0.0)
