"""MaxEntBetaEstimator: known optima, no-root and unidentifiable cases, agreement with a
per-vehicle scipy solution, λ recovery and interval coverage on data from the model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from scipy.special import logit, logsumexp

from isgmt_data.errors import InputError
from isgmt_data.irl.estimator import MaxEntBetaEstimator
from isgmt_data.irl.types import DecisionFeatures
from isgmt_data.synth.decisions import sample_decision_features


def _features(r1, r2, valid=None, vehicle=None, n_vehicles=None):
    r1 = np.asarray(r1, float)
    r2 = np.asarray(r2, float)
    valid = np.ones(r1.shape, bool) if valid is None else np.asarray(valid, bool)
    vehicle = np.zeros(len(r1), np.int64) if vehicle is None else np.asarray(vehicle, np.int64)
    n = int(vehicle.max()) + 1 if n_vehicles is None else n_vehicles
    return DecisionFeatures(
        r1=r1,
        r2=r2,
        valid=valid,
        vehicle=vehicle,
        recording_id=np.full(n, 7, np.int64),
        track_id=np.arange(100, 100 + n, dtype=np.int64),
        vehicle_class=np.array(["car"] * n, dtype=object),
    )


def _two_choice(n_a, n_b):
    """n_a decisions where the driver chose (R1, R2) = (0, 1) over (1, 0), n_b the reverse."""
    r1 = [[0.0, 1.0]] * n_a + [[1.0, 0.0]] * n_b
    r2 = [[1.0, 0.0]] * n_a + [[0.0, 1.0]] * n_b
    return _features(r1, r2)


@pytest.mark.parametrize("n_a,n_b,lam", [(3, 1, 2.0), (1, 4, 5.0), (5, 5, 1.0), (7, 2, 0.5)])
def test_two_candidate_optimum_is_analytic(n_a, n_b, lam):
    # ℓ = n_a log σ(x) + n_b log σ(−x), x = λ(β − 1): maximum at σ(x) = n_a / (n_a + n_b).
    q = n_a / (n_a + n_b)
    expected = 1.0 + logit(q) / lam
    # SE and log-likelihood come from the last Newton evaluation, within tol of β̂.
    est = MaxEntBetaEstimator(lam=lam, prior=None, beta_bounds=(-50.0, 50.0), tol=1e-12, min_information=0)
    est.fit(_two_choice(n_a, n_b))
    assert est.beta_[0] == pytest.approx(expected, abs=1e-9)
    info = lam**2 * (n_a + n_b) * q * (1 - q)
    assert est.beta_se_[0] == pytest.approx(1 / math.sqrt(info), rel=1e-9)
    assert est.converged_[0] and est.identifiable_[0] and est.finite_root_[0]
    assert not est.at_bound_[0]
    assert est.information_[0] == pytest.approx(info, rel=1e-9)


def test_prior_moves_the_optimum_as_the_penalised_equation_says():
    lam, mu0, sd0 = 2.0, 1.0, 2.0
    est = MaxEntBetaEstimator(lam=lam, prior=(mu0, sd0)).fit(_two_choice(3, 1))
    b = est.beta_[0]
    x = lam * (b - 1.0)
    sig = 1 / (1 + math.exp(-x))
    # d/dβ [3 log σ(x) + log σ(−x)] − (β − μ0)/σ0² = λ(3(1 − σ) − σ) − (β − μ0)/σ0² = 0
    assert lam * (3 * (1 - sig) - sig) - (b - mu0) / sd0**2 == pytest.approx(0.0, abs=1e-8)


def _scipy_objective(r1, r2, valid, lam, prior):
    def neg(beta):
        z = np.where(valid, lam * (r1 + beta * r2), -np.inf)
        ll = np.sum(z[:, 0] - logsumexp(z, axis=1))
        if prior is not None:
            ll -= 0.5 * (beta - prior[0]) ** 2 / prior[1] ** 2
        return -ll

    return neg


@pytest.mark.parametrize("prior,lam", [((1.0, 2.0), 6.0), (None, 6.0), ((1.0, 2.0), 300.0)])
def test_agrees_with_per_vehicle_scipy(prior, lam):
    # λ = 300 makes logits exceed the no-shift limit: the max-shifted softmax path runs.
    rng = np.random.default_rng(5)
    beta = rng.uniform(-1.5, 3.5, 150)  # some true values outside the bounds → bound solutions
    feats = sample_decision_features(beta, lam=lam, n_decisions=rng.integers(2, 25, 150), seed=11)
    est = MaxEntBetaEstimator(lam=lam, prior=prior).fit(feats)
    ref = np.empty(len(beta))
    for v in range(len(beta)):
        rows = feats.vehicle == v
        neg = _scipy_objective(feats.r1[rows], feats.r2[rows], feats.valid[rows], lam, prior)
        ref[v] = minimize_scalar(neg, bounds=(-1, 3), method="bounded", options={"xatol": 1e-11}).x
    assert np.max(np.abs(est.beta_ - ref)) < 1e-6
    assert est.converged_.all()
    assert est.at_bound_.any() and not est.at_bound_.all()


def test_brute_force_grid_with_ragged_candidate_sets():
    r1 = np.array([[0.2, 0.9, 0.5, 0.0], [0.7, 0.1, 0.0, 0.0], [0.0, 0.4, 0.8, 1.2]])
    r2 = np.array([[0.6, 0.1, 0.4, 9.9], [0.2, 0.5, 0.0, 0.0], [0.9, 0.6, 0.3, -0.4]])
    valid = np.array([[1, 1, 1, 0], [1, 1, 0, 0], [1, 1, 1, 1]], bool)
    lam = 4.0

    def loglik(grid):
        z = lam * (r1[None] + grid[:, None, None] * r2[None])
        z = np.where(valid[None], z, -np.inf)
        return (z[:, :, 0] - logsumexp(z, axis=2)).sum(axis=1)

    grid = np.linspace(-1, 3, 4001)  # coarse brute force, then a fine one around its best
    best = grid[np.argmax(loglik(grid))]
    fine = np.linspace(best - 2e-3, best + 2e-3, 4001)
    best = fine[np.argmax(loglik(fine))]
    est = MaxEntBetaEstimator(lam=lam, prior=None).fit(_features(r1, r2, valid))
    assert -1 < best < 3
    assert est.beta_[0] == pytest.approx(best, abs=2e-6)  # fine grid spacing 1e-6
    # The invalid candidate's absurd R2 (9.9) must not matter.
    r2b = r2.copy()
    r2b[0, 3] = -1e6
    assert MaxEntBetaEstimator(lam=lam, prior=None).fit(_features(r1, r2b, valid)).beta_[0] == est.beta_[0]


def test_no_root_observed_always_r2_max():
    # The observed candidate has the largest R2 everywhere: ℓ increases without end in β.
    r1 = np.array([[0.0, 0.5, 1.0], [0.1, 0.3, 0.9]])
    r2 = np.array([[1.0, 0.5, 0.0], [0.8, 0.4, 0.2]])
    f = _features(r1, r2)
    est = MaxEntBetaEstimator(lam=3.0, prior=None, min_information=0).fit(f)
    assert est.beta_[0] == 3.0
    assert est.at_bound_[0] and est.converged_[0] and est.identifiable_[0]
    assert not est.finite_root_[0]
    # Mirrored: observed has the smallest R2 everywhere → lower bound.
    est = MaxEntBetaEstimator(lam=3.0, prior=None).fit(_features(r1[:, ::-1], r2[:, ::-1]))
    assert est.beta_[0] == -1.0 and not est.finite_root_[0] and est.converged_[0]
    # With the weak prior the answer is finite and the penalised derivative is 0 or
    # points out of the support at the bound.
    est = MaxEntBetaEstimator(lam=0.5, prior=(1.0, 2.0)).fit(f)
    assert 1.0 < est.beta_[0] < 3.0 and not est.finite_root_[0] and est.converged_[0]


def test_identifiable_needs_enough_information():
    # Information λ²·n·q(1 − q) = 0.25 · 9 · (7/9)(2/9) ≈ 0.39 at λ = 0.5, ≈ 6.2 at λ = 2.
    f = _two_choice(7, 2)
    wide = (-50.0, 50.0)  # keep β̂ = 1 + logit(7/9)/λ interior
    at_est = dict(prior=None, beta_bounds=wide, information_at="estimate")
    weak = MaxEntBetaEstimator(lam=0.5, **at_est).fit(f)
    strong = MaxEntBetaEstimator(lam=2.0, **at_est).fit(f)
    assert weak.information_[0] == pytest.approx(0.25 * 9 * 14 / 81, rel=1e-6)
    assert not weak.identifiable_[0] and strong.identifiable_[0]
    assert MaxEntBetaEstimator(lam=0.5, min_information=0.3, **at_est).fit(f).identifiable_[0]


@pytest.mark.parametrize("lam", [0.5, 1.0, 1.2, 2.0])
def test_identifiable_over_the_support_does_not_look_at_the_choices(lam):
    # Two candidates (0, 1) vs (1, 0): Var_p[R2] = σ(x)σ(−x), x = λ(β − 1), whoever chose
    # what; over β in [−1, 3] it is least at the ends, x = ±2λ.
    expected = lam**2 * 9 * (1 / (1 + math.exp(-2 * lam))) * (1 / (1 + math.exp(2 * lam)))
    flags = []
    for n_a, n_b in [(7, 2), (2, 7), (9, 0)]:  # the same 9 situations, other choices
        est = MaxEntBetaEstimator(lam=lam).fit(_two_choice(n_a, n_b))
        assert est.identifiable_[0] == (expected >= 1.0)
        if expected >= 1.0:
            assert est.support_information_[0] == pytest.approx(expected, rel=1e-9)
        else:
            assert np.isnan(est.support_information_[0])
        full = MaxEntBetaEstimator(lam=lam, min_information=0.0).fit(_two_choice(n_a, n_b))
        assert full.support_information_[0] == pytest.approx(expected, rel=1e-9)
        flags.append(bool(est.identifiable_[0]))
    assert len(set(flags)) == 1
    # at β̂ the flag can depend on the choices: the info there differs between them
    at_est = [MaxEntBetaEstimator(lam=lam, information_at="estimate").fit(_two_choice(a, b)).information_[0]
              for a, b in [(7, 2), (9, 0)]]
    assert at_est[0] != pytest.approx(at_est[1], rel=1e-3)


def test_unidentifiable_when_r2_never_varies():
    r1 = np.array([[0.0, 0.5, 1.0], [0.3, 0.1, 0.2], [0.0, 1.0, 0.0]])
    r2 = np.array([[0.4, 0.4, 0.4], [0.1, 0.1, 0.1], [2.0, 2.0, 2.0]])
    # vehicle 1 is a normal identifiable vehicle beside the flat one (6 decisions each way:
    # enough information at every β of the support)
    r1 = np.vstack([r1, np.repeat([[0.0, 1.0], [1.0, 0.0]], 6, axis=0) @ np.eye(2, 3)])
    r2 = np.vstack([r2, np.repeat([[1.0, 0.0], [0.0, 1.0]], 6, axis=0) @ np.eye(2, 3)])
    valid = np.ones(r1.shape, bool)
    valid[3:, 2] = False
    f = _features(r1, r2, valid, vehicle=[0, 0, 0] + [1] * 12)
    est = MaxEntBetaEstimator(lam=1.0, prior=(1.0, 2.0)).fit(f)
    assert list(est.identifiable_) == [False, True]
    assert est.beta_[0] == pytest.approx(1.0) and est.beta_se_[0] == pytest.approx(2.0)
    est = MaxEntBetaEstimator(lam=1.0, prior=None).fit(f)
    assert np.isnan(est.beta_[0]) and est.beta_se_[0] == np.inf
    assert est.beta_[1] == pytest.approx(1.0, abs=1e-9)  # one decision each way → x = 0


def test_vehicle_without_decisions_is_reported_unidentifiable():
    f = _features([[0.0, 1.0], [1.0, 0.0]], [[1.0, 0.0], [0.0, 1.0]], vehicle=[0, 0], n_vehicles=2)
    est = MaxEntBetaEstimator(lam=1.0).fit(f)
    assert list(est.n_decisions_) == [2, 0]
    assert not est.identifiable_[1] and est.beta_[1] == pytest.approx(1.0)


def test_lambda_and_beta_recovery_with_interval_coverage():
    rng = np.random.default_rng(2024)
    n = 2000
    beta = np.clip(rng.normal(1.0, 0.8, n), -0.9, 2.9)
    lam = 8.0
    feats = sample_decision_features(beta, lam=lam, n_decisions=rng.integers(15, 45, n), seed=3)
    est = MaxEntBetaEstimator().fit(feats)  # split-panel jackknife λ̂
    profile = MaxEntBetaEstimator(lambda_method="profile").fit(feats)
    # The plain profile MLE is biased upwards (one β per vehicle fitted: incidental
    # parameters); the jackknife removes most of it.
    assert profile.lambda_ > lam + 3 * profile.lambda_se_
    assert abs(est.lambda_ / lam - 1) < 0.03
    assert abs(est.lambda_ - lam) < 0.5 * (profile.lambda_ - lam)
    assert 0 < est.lambda_se_ < 0.02 * lam
    cover = np.mean(np.abs(est.beta_ - beta) <= 1.645 * est.beta_se_)
    assert 0.85 <= cover <= 0.95
    assert np.sqrt(np.mean((est.beta_ - beta) ** 2)) < 0.35
    assert est.converged_.all()


def test_lambda_scales_inversely_with_the_rewards():
    rng = np.random.default_rng(8)
    beta = rng.uniform(-0.5, 2.5, 300)
    f = sample_decision_features(beta, lam=5.0, seed=4)
    g = DecisionFeatures(
        r1=2.0 * f.r1, r2=2.0 * f.r2, valid=f.valid, vehicle=f.vehicle,
        recording_id=f.recording_id, track_id=f.track_id, vehicle_class=f.vehicle_class,
    )
    a = MaxEntBetaEstimator().fit(f)
    b = MaxEntBetaEstimator().fit(g)
    assert b.lambda_ == pytest.approx(a.lambda_ / 2, rel=1e-4)
    assert np.max(np.abs(a.beta_ - b.beta_)) < 1e-4


def test_deterministic():
    beta = np.random.default_rng(0).uniform(-1, 3, 200)
    f = sample_decision_features(beta, lam=4.0, seed=9)
    a = MaxEntBetaEstimator().fit(f)
    b = MaxEntBetaEstimator().fit(f)
    assert a.lambda_ == b.lambda_
    np.testing.assert_array_equal(a.beta_, b.beta_)
    np.testing.assert_array_equal(a.beta_se_, b.beta_se_)
    g = sample_decision_features(beta, lam=4.0, seed=9)
    np.testing.assert_array_equal(f.r1, g.r1)


def test_to_frame_types():
    f = sample_decision_features(np.array([0.0, 2.0]), lam=5.0, seed=1)
    df = MaxEntBetaEstimator(lam=5.0).fit(f).to_frame()
    assert len(df) == 2
    assert str(df["trackId"].dtype) == "int64" and str(df["n_decisions"].dtype) == "int64"
    assert str(df["beta"].dtype) == "float64" and str(df["identifiable"].dtype) == "bool"
    assert str(df["class"].dtype) == "string"
    with pytest.raises(InputError, match="not fitted"):
        MaxEntBetaEstimator().to_frame()


def test_bad_input():
    empty = _features(np.zeros((0, 3)), np.zeros((0, 3)), vehicle=np.zeros(0, np.int64), n_vehicles=0)
    with pytest.raises(InputError, match="no vehicles"):
        MaxEntBetaEstimator().fit(empty)
    no_dec = _features(np.zeros((0, 3)), np.zeros((0, 3)), vehicle=np.zeros(0, np.int64), n_vehicles=3)
    with pytest.raises(InputError, match="no decision points"):
        MaxEntBetaEstimator().fit(no_dec)
    r1 = np.array([[0.0, 1.0], [0.5, np.nan]])
    with pytest.raises(InputError, match="trackId 100"):
        MaxEntBetaEstimator().fit(_features(r1, np.ones((2, 2))))
    # NaN in an invalid candidate is ignored
    valid = np.array([[True, True], [True, False]])
    MaxEntBetaEstimator(lam=1.0).fit(_features(r1, np.ones((2, 2)), valid))
    with pytest.raises(InputError, match="expects DecisionFeatures"):
        MaxEntBetaEstimator().fit(np.zeros((3, 3)))
    f = _two_choice(1, 1)
    bad = (
        {"lam": -1.0}, {"beta_bounds": (3, -1)}, {"prior": (0.0, 0.0)}, {"max_iter": 0}, {"tol": 0},
        {"lambda_method": "bayes"}, {"min_information": -1}, {"information_at": "mode"}, {"lambda_bounds": (0, 10)},
    )
    for kw in bad:
        with pytest.raises(InputError, match=next(iter(kw))):
            MaxEntBetaEstimator(**kw).fit(f)


def test_invariant_to_candidate_order_and_to_the_other_vehicles():
    rng = np.random.default_rng(12)
    beta = rng.uniform(-1, 3, 60)
    f = sample_decision_features(beta, lam=5.0, n_decisions=rng.integers(3, 20, 60), seed=13)
    base = MaxEntBetaEstimator(lam=5.0).fit(f)
    # Shuffle candidates 1..K-1 of every decision independently (candidate 0 stays observed).
    k = f.r1.shape[1]
    perm = np.zeros((f.n_decisions, k), np.int64)
    perm[:, 1:] = np.argsort(rng.uniform(size=(f.n_decisions, k - 1)), axis=1) + 1
    shuffled = DecisionFeatures(
        r1=np.take_along_axis(f.r1, perm, 1), r2=np.take_along_axis(f.r2, perm, 1),
        valid=np.take_along_axis(f.valid, perm, 1), vehicle=f.vehicle,
        recording_id=f.recording_id, track_id=f.track_id, vehicle_class=f.vehicle_class,
    )
    np.testing.assert_allclose(MaxEntBetaEstimator(lam=5.0).fit(shuffled).beta_, base.beta_, atol=1e-9)
    # Given λ, a vehicle's β̂ depends on its own decisions only.
    keep = np.arange(0, 60, 3)
    rows = np.isin(f.vehicle, keep)
    sub = DecisionFeatures(
        r1=f.r1[rows], r2=f.r2[rows], valid=f.valid[rows],
        vehicle=np.searchsorted(keep, f.vehicle[rows]).astype(np.int64),
        recording_id=f.recording_id[keep], track_id=f.track_id[keep], vehicle_class=f.vehicle_class[keep],
    )
    np.testing.assert_allclose(MaxEntBetaEstimator(lam=5.0).fit(sub).beta_, base.beta_[keep], atol=1e-9)
