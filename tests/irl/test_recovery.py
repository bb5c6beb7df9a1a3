"""β recovery on synthetic recordings: files → features → estimator vs the ground truth.

The synthetic drivers choose with the IRL's own model, so what is tested here is the
whole chain as a user runs it (CSV files written and read back, decisions rebuilt from
the tracks, λ estimated by pooled maximum likelihood), against ``groundtruth/``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import spearmanr

from isgmt_data.irl.estimator import MaxEntBetaEstimator
from isgmt_data.irl.features import build_features
from isgmt_data.synth import DEFAULT_LAMBDA, generate_dataset


def _recover(root, ids):
    from isgmt_data.ingest import read_recording

    recs = [read_recording(root / "data", r, cache=False) for r in ids]
    feats = build_features(recs)
    est = MaxEntBetaEstimator().fit(feats)
    truth = {}
    for r in ids:
        gt = np.genfromtxt(root / "groundtruth" / f"{r:02d}_groundtruth.csv", delimiter=",",
                           names=True, dtype=None, encoding="utf-8")
        truth.update({(r, int(t)): float(b) for t, b in zip(gt["trackId"], gt["beta"], strict=True)})
    beta = np.array([truth.get((int(r), int(t)), np.nan) for r, t in zip(feats.recording_id, feats.track_id, strict=True)])
    return feats, est, beta


@pytest.fixture(scope="module")
def heck_small(tmp_path_factory):
    root = generate_dataset(tmp_path_factory.mktemp("rec") / "inD-dataset-v1.1", location="heckstrasse",
                            n_recordings=1, duration_s=600.0, seed=21)
    return _recover(root, [30])


def test_every_selected_vehicle_has_ground_truth(heck_small):
    feats, est, beta = heck_small
    assert feats.n_vehicles > 100
    assert np.isfinite(beta).all()  # selection finds simulated drivers only (no VRU, parked)


def test_lambda_is_recovered(heck_small):
    _, est, _ = heck_small
    assert est.lambda_ == pytest.approx(DEFAULT_LAMBDA, rel=0.15)


def test_estimates_move_with_the_truth(heck_small):
    feats, est, beta = heck_small
    idf = est.identifiable_
    assert idf.sum() >= 20
    rho = spearmanr(est.beta_[idf], beta[idf])[0]
    assert rho > 0.5
    cov = np.mean(np.abs(est.beta_[idf] - beta[idf]) <= 1.645 * est.beta_se_[idf])
    assert cov >= 0.85  # intervals are not too narrow


@pytest.mark.slow
def test_recovery_meets_the_issue_targets(tmp_path):
    root = generate_dataset(tmp_path / "inD-dataset-v1.1", location="heckstrasse", n_recordings=3,
                            duration_s=1200.0, seed=5)
    feats, est, beta = _recover(root, [30, 31, 32])
    # identifiable: whatever its β, the vehicle's situations give a data SE <= 1 (a
    # condition on the candidate sets, not on the choices)
    idf = est.identifiable_ & est.converged_
    b, bh, se = beta[idf], est.beta_[idf], est.beta_se_[idf]
    assert idf.sum() >= 300
    assert spearmanr(bh, b)[0] >= 0.85
    assert np.sqrt(np.mean((bh - b) ** 2)) <= 0.3
    assert 0.85 <= np.mean(np.abs(bh - b) <= 1.645 * se) <= 0.95
