"""The empirical-Bayes deconvolution (``DeconvolvedDensity``) against known populations."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from scipy import stats

from isgmt_data.density import GaussianKDE, load_kde, save_kde, tv_distance
from isgmt_data.density.deconvolve import (
    DeconvolvedDensity,
    _Problem,
    bootstrap_counts,
    smoothing_grid_for,
)
from isgmt_data.density.kde import NotFittedError
from isgmt_data.errors import InputError
from isgmt_data.irl.types import CURVE_GRID

X = np.linspace(-1.0, 3.0, 801)


def _bimodal() -> np.ndarray:
    d = 0.4 * stats.norm.pdf(X, -0.2, 0.3) + 0.6 * stats.norm.pdf(X, 1.6, 0.4)
    return d / np.trapezoid(d, X)


def _draw(density: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    cdf = np.cumsum(density)
    return np.interp(rng.random(n), cdf / cdf[-1], X)


def _gaussian_curves(beta: np.ndarray, se: np.ndarray, rng: np.random.Generator):
    """Curves of a normal measurement β̂ ~ N(β, se²) and the β̂ themselves."""
    beta_hat = beta + se * rng.standard_normal(beta.size)
    curves = -0.5 * ((CURVE_GRID[None, :] - beta_hat[:, None]) / se[:, None]) ** 2
    return curves - curves.max(axis=1, keepdims=True), beta_hat


@pytest.fixture(scope="module")
def noisy_bimodal():
    rng = np.random.default_rng(0)
    truth = _bimodal()
    beta = _draw(truth, 2000, rng)
    se = rng.uniform(0.2, 0.8, beta.size)
    curves, beta_hat = _gaussian_curves(beta, se, rng)
    groups = np.arange(beta.size) % 4
    dd = DeconvolvedDensity(n_bootstrap=100).fit(curves, CURVE_GRID, groups=groups)
    return truth, beta, beta_hat, curves, groups, dd


def test_recovers_a_bimodal_population_from_noisy_curves(noisy_bimodal):
    truth, beta, beta_hat, _curves, _g, dd = noisy_bimodal
    tv = tv_distance(dd.kde_, X, truth)
    tv_naive = tv_distance(GaussianKDE(support=(-1, 3)).fit(np.clip(beta_hat, -1, 3)), X, truth)
    tv_oracle = tv_distance(GaussianKDE(support=(-1, 3)).fit(beta), X, truth)
    # the KDE of the noisy β̂ is blurred; the deconvolution is near the KDE of the true β
    assert tv < 0.06 and tv_naive > 0.12 and tv < tv_oracle + 0.03
    assert abs(dd.kde_.mean() - beta.mean()) < 0.05
    assert dd.smoothing_ in dd.cv_scores_["kappa"] and dd.cv_scores_["folds"] == "recordings"
    assert dd.n_informative_ == dd.n_vehicles_ == 2000


def test_posterior_intervals_are_calibrated(noisy_bimodal):
    _truth, beta, beta_hat, curves, _g, dd = noisy_bimodal
    mean, lo, hi = dd.posterior(curves, CURVE_GRID)
    cover = np.mean((lo <= beta) & (beta <= hi))
    assert 0.86 <= cover <= 0.94
    # shrinkage: the posterior mean is closer to the truth than the MLE
    assert np.sqrt(np.mean((mean - beta) ** 2)) < 0.85 * np.sqrt(np.mean((beta_hat - beta) ** 2))


def test_band_and_intervals_hold_the_estimate(noisy_bimodal):
    *_, dd = noisy_bimodal
    u = dd.uncertainty_
    est, lo, hi = np.array(u["density"]), np.array(u["lower"]), np.array(u["upper"])
    # the band is that of a 10× less smoothed fit: it holds the reported fit nearly everywhere
    assert np.all(lo <= hi) and np.mean((lo <= est) & (est <= hi)) > 0.9
    for key in ("mean", "share_negative"):
        assert u[key][1] <= u[key][0] <= u[key][2]
    assert u["quantiles"]["5"][0] < u["quantiles"]["50"][0] < u["quantiles"]["95"][0]
    # the fit's density equals the exported KDE's
    np.testing.assert_allclose(est, dd.kde_.pdf(np.array(u["x"])), rtol=1e-3, atol=1e-4)


def test_batched_bootstrap_equals_exact_refits(noisy_bimodal):
    _t, _b, _bh, curves, groups, dd = noisy_bimodal
    lik = dd._node_lik(curves, CURVE_GRID)
    assert dd.band_smoothing_ == pytest.approx(dd.smoothing_ / 10)
    prob = _Problem(lik, dd.band_smoothing_, dd.nodes_.size)
    counts = bootstrap_counts(groups, 100, dd.random_state)
    for b in (0, 37, 99):
        exact = prob.fit(counts[:, b], dd._band_theta)
        g = np.exp(exact - exact.max())
        np.testing.assert_allclose(dd.bootstrap_masses_[b], g / g.sum(), atol=2e-5)


def test_flat_curves_change_nothing_and_one_sided_curves_count():
    rng = np.random.default_rng(1)
    beta = rng.normal(1.0, 0.5, 600).clip(-1, 3)
    curves, _ = _gaussian_curves(beta, np.full(beta.size, 0.3), rng)
    fit = DeconvolvedDensity(n_bootstrap=0, smoothing=100.0).fit(curves, CURVE_GRID)
    padded = np.vstack([curves, np.zeros((300, CURVE_GRID.size))])
    fit2 = DeconvolvedDensity(n_bootstrap=0, smoothing=100.0).fit(padded, CURVE_GRID)
    np.testing.assert_allclose(fit2.masses_, fit.masses_, atol=1e-8)
    assert fit2.n_vehicles_ == 900 and fit2.n_informative_ == 600
    # 600 more vehicles known only as "β below 0" (a one-sided curve) move mass below 0
    one_sided = np.where(CURVE_GRID < 0, 0.0, -50.0 * CURVE_GRID)[None].repeat(600, axis=0)
    fit3 = DeconvolvedDensity(n_bootstrap=0, smoothing=100.0).fit(np.vstack([curves, one_sided]), CURVE_GRID)
    share = lambda f: float(f.kde_.cdf(np.array([0.0]))[0])  # noqa: E731
    assert share(fit) < 0.1 and 0.45 < share(fit3) < 0.6


def test_bootstrap_counts_resample_recordings_then_vehicles():
    groups = np.repeat([7, 8, 9], [10, 20, 30])
    counts = bootstrap_counts(groups, 50, 3)
    assert counts.shape == (60, 50) and np.all(counts == np.round(counts))
    for b in range(50):
        per_rec = np.array([counts[groups == r, b].sum() for r in (7, 8, 9)])
        mult = per_rec / np.array([10, 20, 30])
        # each recording drawn a whole number of times, three draws in all
        assert np.allclose(mult, np.round(mult)) and mult.sum() == 3
    np.testing.assert_array_equal(counts, bootstrap_counts(groups, 50, 3))  # seeded


def test_sklearn_shape_and_errors():
    dd = DeconvolvedDensity(smoothing=10.0)
    assert dd.smoothing == 10.0 and dd.n_bootstrap == 200  # __init__ only stores
    with pytest.raises(NotFittedError):
        dd.pdf(np.array([0.0]))
    curves = np.zeros((5, CURVE_GRID.size))
    with pytest.raises(InputError, match="only 0 of the 5 vehicles"):
        DeconvolvedDensity(n_bootstrap=0).fit(curves, CURVE_GRID)
    curves = -((CURVE_GRID[None, :] - np.arange(5.0)[:, None] / 2) ** 2)
    dd = DeconvolvedDensity(n_bootstrap=0, smoothing=10.0)
    assert dd.fit(curves, CURVE_GRID) is dd and dd.masses_.sum() == pytest.approx(1.0)
    with pytest.raises(InputError, match="shape"):
        DeconvolvedDensity().fit(np.zeros((5, 7)), CURVE_GRID)
    with pytest.raises(InputError, match="does not cover the support"):
        DeconvolvedDensity(support=(-2.0, 3.0)).fit(curves, CURVE_GRID)
    for bad in ({"smoothing": -1.0}, {"node_spacing": 0.0}, {"level": 1.5}, {"n_bootstrap": -2},
                {"band_undersmoothing": 0.5}, {"penalty_order": 4}):
        with pytest.raises(InputError, match=next(iter(bad))):
            DeconvolvedDensity(**bad).fit(curves, CURVE_GRID)


def test_artifact_stores_the_band_safely_and_deterministically(tmp_path, noisy_bimodal):
    *_, dd = noisy_bimodal
    prov = {"fit": {"method": "deconvolve", "smoothing": dd.smoothing_}}
    a = save_kde(dd.kde_, tmp_path / "a.pkl", prov, uncertainty=dd.uncertainty_)
    b = save_kde(dd.kde_, tmp_path / "b.pkl", prov, uncertainty=dd.uncertainty_)
    ka, kb = load_kde(a), load_kde(b)
    assert ka.artifact_["content_sha256"] == kb.artifact_["content_sha256"]
    assert ka.uncertainty_ == dd.uncertainty_
    np.testing.assert_array_equal(ka.pdf(X), dd.kde_.pdf(X))
    # without a band the hash is that of a plain KDE file (no new field)
    plain = load_kde(save_kde(dd.kde_, tmp_path / "c.pkl", prov))
    assert plain.uncertainty_ is None and plain.artifact_["content_sha256"] != ka.artifact_["content_sha256"]
    # an edited band is refused
    doc = pickle.loads(a.read_bytes())
    doc["kde"]["uncertainty"]["upper"][3] += 1e-9
    a.write_bytes(pickle.dumps(doc, protocol=4))
    with pytest.raises(InputError, match="content hash mismatch"):
        load_kde(a)


def test_test_densities_for_synth():
    from isgmt_data.synth.standins import DENSITY_CHOICES, density_for, standin_density

    assert DENSITY_CHOICES == ("standin", "bimodal", "skewed")
    assert density_for("standin", "aseag") is standin_density("aseag")
    for name in ("bimodal", "skewed"):
        d = density_for(name, "heckstrasse")
        assert np.trapezoid(d.density, d.x) == pytest.approx(1.0, abs=1e-9)
        assert name in d.description and "NOT the real data" in d.description
    bi = density_for("bimodal", "heckstrasse").density
    peaks = np.flatnonzero((bi[1:-1] > bi[:-2]) & (bi[1:-1] > bi[2:]))
    assert peaks.size == 2
    sk = density_for("skewed", "heckstrasse")
    assert sk.mean > sk.mode + 0.3  # a long right tail
    with pytest.raises(InputError, match="--density must be one of standin, bimodal, skewed"):
        density_for("uniform", "heckstrasse")


@pytest.mark.parametrize("order", [1, 2, 3])
def test_heavy_penalty_leaves_the_null_space_of_its_differences(order):
    # κ → ∞ pins Δᵏ log g to 0: order 1 a uniform, 2 a log-linear, 3 a Gaussian density;
    # the data (β near N(0.8, 0.4²), precise) decide the rest
    rng = np.random.default_rng(3)
    beta = rng.normal(0.8, 0.4, 1500)
    curves, _ = _gaussian_curves(beta, np.full(beta.size, 0.1), rng)
    dd = DeconvolvedDensity(n_bootstrap=0, smoothing=1e9, penalty_order=order).fit(curves, CURVE_GRID)
    log_g = np.log(dd.masses_)
    assert np.abs(np.diff(log_g, n=order)).max() < 1e-3
    if order == 3:  # a Gaussian: fitted mean and spread near the population's
        coef = np.polyfit(dd.nodes_, log_g, 2)
        assert -0.5 / coef[0] == pytest.approx(0.4**2, rel=0.2) and -coef[1] / (2 * coef[0]) == pytest.approx(0.8, abs=0.05)
    assert smoothing_grid_for(order) == tuple(v * 100.0 ** (order - 2) for v in smoothing_grid_for(2))
