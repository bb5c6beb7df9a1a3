"""Closed-form densities, spec parsing, load_density, tv_distance."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy import integrate, stats

from isgmt_data.density import (
    GaussianKDE,
    Mixture,
    Normal,
    NormalMixture,
    TruncNormal,
    Uniform,
    load_density,
    parse_spec,
    save_kde,
    tv_distance,
)
from isgmt_data.errors import InputError, MissingInputError

X = np.linspace(-3.0, 5.0, 401)


@pytest.mark.parametrize(
    ("spec", "ref"),
    [
        ("normal:1.5,0.5", stats.norm(1.5, 0.5)),
        ("uniform:-1,3", stats.uniform(-1, 4)),
        ("truncnormal:0.7,0.6,-1,3", stats.truncnorm((-1 - 0.7) / 0.6, (3 - 0.7) / 0.6, 0.7, 0.6)),
        (" Normal : -0.12 , 0.5 ", stats.norm(-0.12, 0.5)),
    ],
)
def test_specs_match_scipy(spec, ref):
    d = parse_spec(spec)
    inside = ref.pdf(X) > 0
    np.testing.assert_allclose(d.logpdf(X)[inside], ref.logpdf(X)[inside], rtol=1e-12, atol=1e-12)
    assert np.all(np.isneginf(d.logpdf(X)[~inside]))
    np.testing.assert_allclose(d.pdf(X), ref.pdf(X), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(d.cdf(X), ref.cdf(X), rtol=1e-10, atol=1e-13)
    assert d.mean() == pytest.approx(ref.mean(), rel=1e-10)
    assert d.std() == pytest.approx(ref.std(), rel=1e-10)
    q = np.array([0.05, 0.5, 0.95])
    np.testing.assert_allclose(d.ppf(q), ref.ppf(q), rtol=1e-8)
    s = d.sample(20000, random_state=3)
    assert s.shape == (20000,)
    assert stats.kstest(s, ref.cdf).pvalue > 1e-3
    np.testing.assert_array_equal(s, d.sample(20000, random_state=3))
    # The spec round-trips.
    assert parse_spec(d.spec) == d


def test_truncnormal_samples_stay_inside():
    d = parse_spec("truncnormal:2.8,1.0,-1,3")
    s = d.sample(5000, random_state=0)
    assert s.min() >= -1 and s.max() <= 3


def test_mixture_equal_and_given_weights():
    eq = parse_spec("mixture:-0.12,0.5;2.14,0.5;0.81,0.5")
    assert isinstance(eq, NormalMixture)
    np.testing.assert_allclose(eq.weights, [1 / 3] * 3)
    ref = sum(stats.norm.pdf(X, m, 0.5) for m in (-0.12, 2.14, 0.81)) / 3
    np.testing.assert_allclose(eq.pdf(X), ref, rtol=1e-12)
    wt = parse_spec("mixture:0,1,3;2,0.5,1")
    np.testing.assert_allclose(wt.weights, [0.75, 0.25])
    ref = 0.75 * stats.norm.pdf(X, 0, 1) + 0.25 * stats.norm.pdf(X, 2, 0.5)
    np.testing.assert_allclose(wt.pdf(X), ref, rtol=1e-12)
    assert wt.mean() == pytest.approx(0.5)
    var = 0.75 * 1 + 0.25 * (0.25 + 4) - 0.25
    assert wt.std() == pytest.approx(np.sqrt(var))
    s = wt.sample(40000, random_state=1)
    assert s.mean() == pytest.approx(0.5, abs=0.03)
    np.testing.assert_allclose(wt.cdf(wt.ppf([0.1, 0.9])), [0.1, 0.9], atol=1e-9)
    assert parse_spec(wt.spec) == wt and parse_spec(eq.spec) == eq


def test_mixture_logpdf_is_exact_in_far_tails():
    mix = NormalMixture([0.0, 1.0], 0.5)
    # Direct log(sum(exp)) underflows here; logsumexp does not.
    expected = np.logaddexp(
        stats.norm.logpdf(40.0, 0.0, 0.5), stats.norm.logpdf(40.0, 1.0, 0.5)
    ) + np.log(0.5)
    assert mix.logpdf([40.0])[0] == pytest.approx(expected, rel=1e-12)


def test_generic_mixture_with_a_kde_component():
    kde = GaussianKDE(support=(-1, 3)).fit(np.random.default_rng(0).uniform(-1, 3, 100))
    normal = Normal(1.0, 0.5)
    mix = Mixture([normal, kde], [0.9, 0.1])
    np.testing.assert_allclose(mix.pdf(X), 0.9 * normal.pdf(X) + 0.1 * kde.pdf(X), rtol=1e-12)
    assert mix.mean() == pytest.approx(0.9 * 1.0 + 0.1 * kde.mean())
    s = mix.sample(30000, random_state=0)
    assert stats.kstest(s, mix.cdf).pvalue > 1e-3


@pytest.mark.parametrize(
    "bad",
    [
        "gauss:1,2",
        "normal:1",
        "normal:1,-0.5",
        "normal:a,b",
        "uniform:3,-1",
        "truncnormal:0,1,2,1",
        "mixture:1,0.5;2",
        "mixture:",
        "1.5",
        "",
    ],
)
def test_bad_specs_name_the_accepted_forms(bad):
    with pytest.raises(InputError, match="accepted forms"):
        parse_spec(bad)


def test_load_density_spec_path_and_object(tmp_path):
    assert load_density("uniform:-1,3") == Uniform(-1, 3)
    n = Normal(0, 1)
    assert load_density(n) is n
    kde = GaussianKDE(support=(-1, 3)).fit([-0.5, 0.0, 0.2, 1.0, 2.5])
    p = save_kde(kde, tmp_path / "kde.pkl", {"dataset": "inD"})
    loaded = load_density(p)
    np.testing.assert_allclose(loaded.pdf(X), kde.pdf(X), rtol=1e-14)
    assert load_density(str(p)).provenance_["dataset"] == "inD"
    with pytest.raises(MissingInputError, match="not found"):
        load_density(tmp_path / "missing.pkl")
    with pytest.raises(InputError, match="accepted forms"):
        load_density("not-a-spec")


def test_tv_distance_known_values():
    x = np.linspace(-3, 5, 2001)
    # Identical densities: 0; two unit-width uniforms overlapping by half: 0.5.
    assert tv_distance(Normal(1, 0.5), x, stats.norm.pdf(x, 1, 0.5)) == pytest.approx(0, abs=1e-5)
    u = Uniform(0, 1)
    xq = np.linspace(0.5, 1.5, 1001)
    assert tv_distance(u, xq, np.ones_like(xq)) == pytest.approx(0.5, abs=2e-3)
    # Two normals: TV = 2Φ(δ/2σ) − 1.
    delta, sigma = 0.6, 0.5
    tv = tv_distance(Normal(0, sigma), x, stats.norm.pdf(x, delta, sigma))
    assert tv == pytest.approx(2 * stats.norm.cdf(delta / (2 * sigma)) - 1, abs=1e-5)
    # Disjoint: 1.
    xd = np.linspace(10, 11, 101)
    assert tv_distance(Uniform(0, 1), xd, np.ones_like(xd)) == pytest.approx(1.0, abs=1e-3)


def test_tv_distance_with_a_kde_and_invalid_grid():
    rng = np.random.default_rng(0)
    kde = GaussianKDE(support=(-1, 3)).fit(np.clip(rng.normal(0.7, 0.6, 400), -1, 3))
    x = np.linspace(-1, 3, 801)
    truth = TruncNormal(0.7, 0.6, -1, 3).pdf(x)
    tv = tv_distance(kde, x, truth)
    assert 0 < tv < 0.12
    # Independent check by adaptive quadrature (|p − q| has kinks, hence the warning filter).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", integrate.IntegrationWarning)
        q, _ = integrate.quad(
            lambda t: abs(kde.pdf([t])[0] - np.interp(t, x, truth)), -1, 3, limit=800
        )
    assert tv == pytest.approx(0.5 * q, abs=2e-3)
    with pytest.raises(InputError):
        tv_distance(kde, x[::-1], truth)


@pytest.mark.parametrize(
    "factory",
    [
        lambda: Normal(0, 0),
        lambda: Uniform(1, 1),
        lambda: NormalMixture([], 1.0),
        lambda: NormalMixture([0, 1], [1, 1], [1, -1]),
        lambda: TruncNormal(0, 1, 1, 1),
    ],
)
def test_invalid_parameters(factory):
    with pytest.raises(InputError):
        factory()


def test_mixture_ppf_inverts_the_cdf_across_spikes_kinks_and_tails():
    # a wide normal, a spike (σ 0.02, steep CDF) and a uniform (kinks at its ends), and a
    # KDE: the tabulated bracket plus safeguarded Newton meets the CDF to ~1e-15, where
    # the bisection it replaced stopped at a bracket width of 1e-11
    kde = GaussianKDE(bandwidth=0.3).fit(np.random.default_rng(0).normal(0.5, 0.7, size=300))
    m = Mixture([parse_spec("normal:1.5,0.5"), parse_spec("normal:2.8,0.02"), parse_spec("uniform:-1,3"), kde],
                [0.2, 0.3, 0.3, 0.2])
    q = np.r_[np.random.default_rng(1).uniform(size=5000), 1e-12, 1 - 1e-12, 0.3 * 0.5 + 0.5 * 0.3]
    x = m.ppf(q)
    np.testing.assert_allclose(m.cdf(x), q, atol=1e-13, rtol=0)
    assert np.all(np.diff(x[np.argsort(q)]) >= 0)  # a quantile function: monotone
    with pytest.raises(InputError):
        m.ppf([1.5])
