"""GaussianKDE: agreement with scipy, CV bandwidth, boundary handling, sampling, moments."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, stats

from isgmt_data.density import GaussianKDE, NotFittedError, se_weights
from isgmt_data.errors import InputError

SAMPLE_SETS = {
    "normal": lambda rng: rng.normal(0.7, 0.6, 250),
    "bimodal": lambda rng: np.concatenate([rng.normal(-0.5, 0.2, 80), rng.normal(1.8, 0.4, 120)]),
    "skewed": lambda rng: rng.gamma(2.0, 0.4, 150) - 1.0,
    "tiny": lambda rng: np.array([0.1, 0.5, 0.55, 2.0]),
}


@pytest.mark.parametrize("name", sorted(SAMPLE_SETS))
@pytest.mark.parametrize("method", ["scott", "silverman"])
@pytest.mark.parametrize("weighted", [False, True])
def test_rule_of_thumb_matches_scipy(name, method, weighted):
    rng = np.random.default_rng(hash(name) % 2**32)
    x = SAMPLE_SETS[name](rng)
    w = rng.uniform(0.1, 3.0, x.size) if weighted else None
    ours = GaussianKDE(bandwidth=method).fit(x, sample_weight=w)
    ref = stats.gaussian_kde(x, bw_method=method, weights=w)
    assert ours.bandwidth_ == pytest.approx(np.sqrt(ref.covariance[0, 0]), rel=1e-12)
    assert ours.n_eff_ == pytest.approx(ref.neff, rel=1e-12)
    grid = np.linspace(x.min() - 1.5, x.max() + 1.5, 701)
    np.testing.assert_allclose(ours.pdf(grid), ref(grid), rtol=1e-9, atol=0)
    np.testing.assert_allclose(ours.logpdf(grid), ref.logpdf(grid), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("h", [0.05, 0.3, 1.2])
def test_float_bandwidth_is_kernel_std_and_matches_scipy(h):
    rng = np.random.default_rng(3)
    x = rng.normal(1.0, 0.5, 120)
    w = rng.uniform(0.5, 1.5, x.size)
    ours = GaussianKDE(bandwidth=h).fit(x.reshape(-1, 1), sample_weight=w)
    ref = stats.gaussian_kde(x, weights=w)
    # scipy's scalar is a factor on the weighted data std; ours is the kernel std itself.
    ref.set_bandwidth(h / np.sqrt(ref._data_covariance[0, 0]))
    grid = np.linspace(-2, 4, 301)
    assert ours.bandwidth_ == h
    np.testing.assert_allclose(ours.pdf(grid.reshape(-1, 1)), ref(grid), rtol=1e-9)
    np.testing.assert_allclose(
        ours.cdf(grid), [ref.integrate_box_1d(-np.inf, g) for g in grid], atol=1e-12
    )


def test_cv_bandwidth_on_known_mixture():
    # Mixture with known density: the oracle bandwidth minimises the ISE to it.
    mix_w, mix_m, mix_s = np.array([0.4, 0.6]), np.array([-0.3, 1.5]), np.array([0.25, 0.5])
    rng = np.random.default_rng(11)

    def draw(n):
        k = rng.choice(2, size=n, p=mix_w)
        return rng.normal(mix_m[k], mix_s[k])

    def truth(t):
        return np.sum(mix_w * stats.norm.pdf(t[:, None], mix_m, mix_s), axis=1)

    x, held_out = draw(400), draw(2000)
    grid = np.linspace(-3, 5, 1601)
    hs = np.geomspace(0.02, 1.5, 30)
    ise = [
        np.trapezoid((GaussianKDE(bandwidth=h).fit(x).pdf(grid) - truth(grid)) ** 2, grid)
        for h in hs
    ]
    h_oracle = hs[int(np.argmin(ise))]

    cv = GaussianKDE(bandwidth="cv").fit(x)
    assert h_oracle / 2 < cv.bandwidth_ < 2 * h_oracle
    # CV beats a badly oversmoothed estimate on held-out data, and the CV optimum is a
    # maximum of the LOO criterion (nearby bandwidths score lower).
    over = GaussianKDE(bandwidth=4 * cv.bandwidth_).fit(x)
    assert cv.score(held_out) > over.score(held_out) + 20
    for f in (0.7, 1.4):
        assert cv._loo_log_likelihood(f * cv.bandwidth_) < cv.cv_log_likelihood_


def test_cv_with_support_and_weights_runs_and_is_bounded():
    rng = np.random.default_rng(5)
    x = rng.normal(0.0, 0.7, 220)
    x = x[(x >= -1) & (x <= 3)]
    w = rng.uniform(0.5, 1.0, x.size)
    kde = GaussianKDE(bandwidth="cv", support=(-1, 3)).fit(x, sample_weight=w)
    scott = GaussianKDE(support=(-1, 3)).fit(x, sample_weight=w).bandwidth_
    assert scott / 30 <= kde.bandwidth_ <= 3 * scott
    assert np.isfinite(kde.cv_log_likelihood_)


@pytest.mark.parametrize("boundary", ["reflect", "truncate"])
@pytest.mark.parametrize("h", [0.05, 0.4, 3.0])
def test_support_mass_is_one_and_zero_outside(boundary, h):
    rng = np.random.default_rng(2)
    # Samples crowd the lower edge, where a plain KDE would lose much mass.
    x = np.clip(rng.exponential(0.4, 300) - 1.0, -1, 3)
    kde = GaussianKDE(bandwidth=h, support=(-1.0, 3.0), boundary=boundary).fit(x)
    mass, _ = integrate.quad(lambda t: kde.pdf([t])[0], -1.0, 3.0, limit=400, points=[-0.9, -0.5])
    assert mass == pytest.approx(1.0, abs=1e-6)
    outside = np.array([-3.0, -1.0 - 1e-9, 3.0 + 1e-9, 5.0])
    assert np.all(kde.pdf(outside) == 0.0)
    assert np.all(np.isneginf(kde.logpdf(outside)))
    np.testing.assert_allclose(kde.cdf([-1.0, 3.0, -7.0, 9.0]), [0.0, 1.0, 0.0, 1.0], atol=1e-12)
    # cdf is the integral of pdf.
    t = 0.3
    part, _ = integrate.quad(lambda s: kde.pdf([s])[0], -1.0, t, limit=400)
    assert kde.cdf([t])[0] == pytest.approx(part, abs=1e-7)


def test_reflection_fixes_boundary_bias():
    # Uniform on the support: the true density at the edges is 1/4; a plain KDE gives ~1/8.
    rng = np.random.default_rng(4)
    x = rng.uniform(-1, 3, 4000)
    refl = GaussianKDE(support=(-1, 3), boundary="reflect").fit(x)
    plain = GaussianKDE().fit(x)
    assert refl.pdf([-1.0])[0] == pytest.approx(0.25, rel=0.15)
    assert plain.pdf([-1.0])[0] < 0.17


def test_reflection_equals_explicit_formula():
    x = np.array([-0.9, -0.2, 0.4, 2.7])
    h, lo, hi = 0.3, -1.0, 3.0
    kde = GaussianKDE(bandwidth=h, support=(lo, hi)).fit(x)
    t = np.linspace(lo, hi, 97)
    raw = sum(stats.norm.pdf(t[:, None], c, h).mean(axis=1) for c in (x, 2 * lo - x, 2 * hi - x))
    mass = integrate.quad(
        lambda s: sum(stats.norm.pdf(s, c, h).mean() for c in (x, 2 * lo - x, 2 * hi - x)), lo, hi
    )[0]
    np.testing.assert_allclose(kde.pdf(t), raw / mass, rtol=1e-9)


@pytest.mark.parametrize("boundary", ["reflect", "truncate"])
def test_sampling_respects_support_and_distribution(boundary):
    rng = np.random.default_rng(8)
    x = np.clip(rng.normal(-0.8, 0.3, 200), -1, 3)
    kde = GaussianKDE(bandwidth=0.25, support=(-1, 3), boundary=boundary).fit(x)
    s = kde.sample(20000, random_state=1)
    assert s.shape == (20000,)
    assert s.min() >= -1 and s.max() <= 3
    # Kolmogorov–Smirnov against the KDE's own cdf.
    assert stats.kstest(s, kde.cdf).pvalue > 1e-3
    np.testing.assert_array_equal(s, kde.sample(20000, random_state=1))
    assert not np.array_equal(s, kde.sample(20000, random_state=2))


def test_sampling_without_support_matches_moments():
    x = np.random.default_rng(0).normal(0.5, 1.0, 100)
    kde = GaussianKDE().fit(x)
    s = kde.sample(200000, random_state=0)
    assert s.mean() == pytest.approx(kde.mean(), abs=0.01)
    assert s.std() == pytest.approx(kde.std(), abs=0.01)
    # Closed form: weighted mean and variance + h².
    assert kde.mean() == pytest.approx(x.mean(), rel=1e-12)
    assert kde.var() == pytest.approx(x.var() + kde.bandwidth_**2, rel=1e-10)


@pytest.mark.parametrize("boundary", ["reflect", "truncate"])
def test_moments_mode_quantiles_with_support(boundary):
    rng = np.random.default_rng(9)
    x = np.clip(rng.normal(0.6, 0.6, 300), -1, 3)
    kde = GaussianKDE(support=(-1, 3), boundary=boundary).fit(x)
    g = np.linspace(-1, 3, 8001)
    p = kde.pdf(g)
    mean = integrate.simpson(g * p, x=g)
    assert kde.mean() == pytest.approx(mean, abs=1e-8)
    assert kde.std() == pytest.approx(
        np.sqrt(integrate.simpson((g - mean) ** 2 * p, x=g)), abs=1e-8
    )
    assert kde.mode() == pytest.approx(g[np.argmax(p)], abs=1e-3)
    assert kde.pdf([kde.mode()])[0] >= p.max()
    q = np.array([0.05, 0.5, 0.95])
    np.testing.assert_allclose(kde.cdf(kde.ppf(q)), q, atol=1e-9)
    assert kde.ppf([0.0])[0] == pytest.approx(-1.0, abs=1e-8)


def test_score_is_sum_of_score_samples_and_shapes():
    x = np.random.default_rng(1).normal(size=50)
    kde = GaussianKDE().fit(x)
    pts = np.linspace(-1, 1, 7)
    assert kde.score_samples(pts).shape == (7,)
    assert kde.score_samples(pts.reshape(-1, 1)).shape == (7,)
    assert kde.score(pts) == pytest.approx(kde.score_samples(pts).sum())
    # Far tail: log density stays finite where the density underflows.
    assert np.isfinite(kde.logpdf([60.0])[0]) and kde.pdf([60.0])[0] == 0.0


def test_chunked_evaluation_equals_direct(monkeypatch):
    import isgmt_data.density.kde as kde_mod

    x = np.random.default_rng(0).normal(size=300)
    pts = np.linspace(-4, 4, 1001)
    kde = GaussianKDE(support=(-2.5, 3.0)).fit(np.clip(x, -2.5, 3.0))
    full = kde.logpdf(pts), kde.cdf(pts)
    monkeypatch.setattr(kde_mod, "_CHUNK_ELEMENTS", 1000)
    # Only the summation order differs between chunkings.
    np.testing.assert_allclose(kde.logpdf(pts), full[0], rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(kde.cdf(pts), full[1], rtol=0, atol=1e-15)


def test_unfitted_use_is_a_clear_error():
    kde = GaussianKDE()
    for call in (lambda: kde.pdf([0.0]), lambda: kde.sample(3), kde.mean, kde.mode):
        with pytest.raises(NotFittedError, match="not fitted"):
            call()


@pytest.mark.parametrize(
    ("params", "X", "match"),
    [
        ({"bandwidth": "wide"}, [0.0, 1.0], "bandwidth"),
        ({"bandwidth": -0.1}, [0.0, 1.0], "bandwidth"),
        ({"support": (3, -1)}, [0.0, 1.0], "lo < hi"),
        ({"boundary": "mirror"}, [0.0, 1.0], "boundary"),
        ({}, [], "0 samples"),
        ({}, [0.0, np.nan], "non-finite"),
        ({}, [1.0, 1.0, 1.0], "identical"),
        ({}, [0.5], "at least 2"),
        ({"support": (-1, 3)}, [0.0, 3.5], "outside the support"),
        ({}, np.zeros((3, 2)), "shape"),
    ],
)
def test_invalid_input_raises_input_error(params, X, match):
    with pytest.raises(InputError, match=match):
        GaussianKDE(**params).fit(X)


def test_invalid_weights():
    with pytest.raises(InputError, match="one weight per sample"):
        GaussianKDE().fit([0.0, 1.0, 2.0], sample_weight=[1.0, 2.0])
    with pytest.raises(InputError, match=">= 0"):
        GaussianKDE().fit([0.0, 1.0, 2.0], sample_weight=[1.0, -1.0, 1.0])


def test_zero_weight_samples_are_ignored():
    x = np.array([0.0, 0.3, 1.0, 9.0])
    a = GaussianKDE(bandwidth=0.2).fit(x, sample_weight=[1, 1, 1, 0])
    b = GaussianKDE(bandwidth=0.2).fit(x[:3])
    np.testing.assert_allclose(
        a.pdf(np.linspace(-1, 2, 31)), b.pdf(np.linspace(-1, 2, 31)), rtol=1e-12
    )


def test_se_weights():
    w = se_weights([0.0, 0.2, np.nan, 1.0], bandwidth=0.2)
    assert w.sum() == pytest.approx(1.0)
    # se = h halves the weight of an exact estimate; a missing se gets the smallest weight.
    assert w[1] == pytest.approx(w[0] / 2)
    assert w[2] == pytest.approx(w[3]) and w[3] < w[1]


def test_get_set_params_and_repr():
    kde = GaussianKDE(bandwidth="cv", support=(-1, 3))
    assert kde.get_params()["bandwidth"] == "cv"
    assert kde.set_params(bandwidth=0.3) is kde and kde.bandwidth == 0.3
    assert "GaussianKDE(bandwidth=0.3" in repr(kde)
    with pytest.raises(InputError, match="no parameter"):
        kde.set_params(kernel="tophat")


def test_cv_warns_when_ties_drive_it_to_the_lower_edge():
    rng = np.random.default_rng(0)
    x = np.clip(rng.normal(-0.6, 0.6, 300), -1, 3)  # ~25% of the samples tie at -1
    with pytest.warns(UserWarning, match="repeat"):
        kde = GaussianKDE(bandwidth="cv", support=(-1, 3)).fit(x)
    assert kde.bandwidth_ > 0


@pytest.mark.parametrize("h", [0.01, "scott", 2.0])
@pytest.mark.parametrize("support", [(-1.0, 3.0), None])
def test_ppf_inverts_cdf_everywhere(h, support):
    rng = np.random.default_rng(12)
    x = rng.normal(-0.5, 0.6, 300)
    if support is not None:
        x = x[(x >= -1) & (x <= 3)]
    kde = GaussianKDE(bandwidth=h, support=support).fit(x)
    q = np.concatenate([[0.0, 1e-12, 1e-6, 0.5, 1 - 1e-9, 1.0], rng.random(500)])
    v = kde.ppf(q)
    np.testing.assert_allclose(kde.cdf(v), q, rtol=0, atol=1e-12)
    assert np.all(np.diff(v[np.argsort(q)]) >= 0)
    if support is not None:
        assert v[0] == -1.0 and v[5] == 3.0


@pytest.mark.parametrize("support", [(-1.0, 3.0), None])
@pytest.mark.parametrize("boundary", ["reflect", "truncate"])
def test_loo_criterion_equals_brute_force_refits(support, boundary):
    rng = np.random.default_rng(13)
    x = np.clip(rng.normal(-0.3, 0.8, 15), -1, 3)
    w = rng.uniform(0.2, 1.0, x.size)
    w /= w.sum()
    kde = GaussianKDE(bandwidth=0.3, support=support, boundary=boundary).fit(x, sample_weight=w)
    for h in (0.1, 0.3, 1.0):
        brute = 0.0
        for i in range(x.size):
            rest = np.arange(x.size) != i
            sub = GaussianKDE(bandwidth=h, support=support, boundary=boundary)
            brute += w[i] * sub.fit(x[rest], sample_weight=w[rest]).logpdf([x[i]])[0]
        assert kde._loo_log_likelihood(h) == pytest.approx(brute, rel=1e-10)


@pytest.mark.parametrize("boundary", ["reflect", "truncate"])
@pytest.mark.parametrize("h", [1e6, 1e3])
def test_moments_of_a_bandwidth_much_wider_than_the_support(boundary, h):
    """h ≫ support width: the density is uniform on [-1, 3], std 4/√12 = 1.155 (was 0.000)."""
    x = np.random.default_rng(0).normal(1.0, 0.5, 300).clip(-1, 3)
    kde = GaussianKDE(bandwidth=h, support=(-1, 3), boundary=boundary).fit(x)
    grid = np.linspace(-1, 3, 200_001)
    p = kde.pdf(grid)
    mean = np.trapezoid(grid * p, grid)
    std = np.sqrt(np.trapezoid((grid - mean) ** 2 * p, grid))
    assert kde.std() == pytest.approx(std, rel=1e-8)
    assert kde.std() == pytest.approx(4 / np.sqrt(12), rel=1e-3)
    assert kde.mean() == pytest.approx(mean, abs=1e-9)
