"""λ̂'s standard error under correlated decisions: the per-vehicle sandwich of ``robust_lambda_se``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from isgmt_data.irl import MaxEntBetaEstimator
from isgmt_data.synth import sample_decision_features

LAM = 8.0


def _fits(persistence: int, reps: int, n_vehicles: int, n_decisions: int, method: str) -> np.ndarray:
    """(λ̂, model-based se, robust se) of ``reps`` datasets drawn from the choice model."""
    out = []
    for r in range(reps):
        beta = np.random.default_rng(100 + r).uniform(0.0, 2.0, n_vehicles)
        feats = sample_decision_features(beta, LAM, n_decisions=n_decisions, seed=1000 + r,
                                         persistence=persistence)
        est = MaxEntBetaEstimator(lambda_method=method).fit(feats)
        out.append((est.lambda_, est.lambda_se_, est.robust_lambda_se()))
    return np.array(out)


@pytest.mark.parametrize("method", ["profile", "jackknife"])
def test_independent_decisions_robust_equals_model_based(method):
    fits = _fits(persistence=1, reps=3, n_vehicles=400, n_decisions=40, method=method)
    ratio = fits[:, 2] / fits[:, 1]
    assert np.all((0.85 < ratio) & (ratio < 1.15)), ratio


def test_persistent_choices_naive_overconfident_robust_calibrated():
    # a driver keeps its choice for 5 decisions (1 s): the model-based se is ≈ √5 too small
    fits = _fits(persistence=5, reps=20, n_vehicles=100, n_decisions=100, method="jackknife")
    lam, naive, robust = fits.T
    sd = lam.std(ddof=1)
    assert 1.8 < np.median(robust / naive) < 2.8
    # the robust se matches the spread of λ̂ over datasets; the naive one does not
    assert 0.75 < robust.mean() / sd < 1.5  # conservative like the model-based se (docs/irl.md)
    assert naive.mean() / sd < 0.75
    z = np.abs(lam - LAM)
    assert np.mean(z <= 1.645 * naive) < 0.7
    assert np.mean(z <= 1.645 * robust) >= 0.8


def test_given_lambda_has_no_se():
    feats = sample_decision_features(np.zeros(5), LAM, seed=0)
    est = MaxEntBetaEstimator(lam=LAM).fit(feats)
    assert math.isnan(est.robust_lambda_se())
