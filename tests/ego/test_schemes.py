"""Training distributions: GEP/GIS/NEP weights, the CEIS mixture, filtering, defensive bound."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from isgmt_data.density import Normal, TruncNormal, Uniform, parse_spec
from isgmt_data.errors import InputError
from isgmt_train.ego.schemes import SCHEMES, TrainingDistribution, make_training_distribution
from isgmt_train.evaluation import cross_entropy_search

P_NAT = Normal(1.5, 0.5)
MUS = (-0.12, 2.14, 0.81)  # the paper's CE proposals on InD


def _ceis(**kw) -> TrainingDistribution:
    return TrainingDistribution.ceis(P_NAT, [(m, 0.5) for m in MUS], bounds=None, **kw)


def test_mixture_logpdf_is_log_of_the_average_component_density():
    d = _ceis()
    b = np.linspace(-2.0, 4.0, 61)
    avg = np.mean([stats.norm.pdf(b, m, 0.5) for m in MUS], axis=0)
    np.testing.assert_allclose(d.logpdf(b), np.log(avg), rtol=1e-12)
    # Balance heuristic: the weight's denominator is the whole mixture, not one component.
    np.testing.assert_allclose(d.log_weight(b), stats.norm.logpdf(b, 1.5, 0.5) - np.log(avg))
    # Far in the tail the log density stays finite (logsumexp, not log of a sum of 0s).
    assert np.isfinite(d.logpdf([40.0])).all()


def test_mixture_sampling_picks_a_component_then_draws_from_it():
    d = TrainingDistribution.ceis(P_NAT, [(-0.5, 0.2), (2.5, 0.2)], defensive=0.2, bounds=None)
    n = 40_000
    beta, comp = d.sample(n, random_state=0, return_component=True)
    freq = np.bincount(comp, minlength=3) / n
    np.testing.assert_allclose(freq, [0.4, 0.4, 0.2], atol=4 * math.sqrt(0.25 / n))
    # Each component's draws follow that component.
    assert stats.kstest(beta[comp == 0], stats.norm(-0.5, 0.2).cdf).pvalue > 1e-3
    assert stats.kstest(beta[comp == 2], stats.norm(1.5, 0.5).cdf).pvalue > 1e-3
    # And the whole sample follows the mixture (its own CDF), not a blend of normals: the
    # authors' weighted sum 0.4·N(-0.5) + 0.4·N(2.5) + 0.2·N(1.5) is one normal around 1.1
    # (sd 0.15) with ~85 % of its mass in [0.7, 1.3], where the mixture has ~6 %.
    assert stats.kstest(beta, d.cdf).pvalue > 1e-3
    mid = float(np.diff(d.cdf([0.7, 1.3]))[0])
    assert mid < 0.1
    assert np.mean(np.abs(beta - 1.0) < 0.3) == pytest.approx(mid, abs=4 * math.sqrt(mid / n))
    # Same seed, same draws.
    np.testing.assert_array_equal(d.sample(100, random_state=5), d.sample(100, random_state=5))


def test_ppf_inverts_cdf_for_the_simulator_path():
    d = _ceis()
    u = np.linspace(0.01, 0.99, 25)
    np.testing.assert_allclose(d.cdf(d.ppf(u)), u, atol=1e-8)


def test_unlearnable_components_are_dropped_and_weights_renormalised():
    d = _ceis(learnable=[True, False, True])
    assert len(d.components) == 2
    np.testing.assert_allclose(d.weights, [0.5, 0.5])
    b = np.linspace(-1, 3, 11)
    avg = 0.5 * (stats.norm.pdf(b, MUS[0], 0.5) + stats.norm.pdf(b, MUS[2], 0.5))
    np.testing.assert_allclose(d.logpdf(b), np.log(avg), rtol=1e-12)
    info = d.describe()
    assert info["dropped"] == [1] and info["learnable"] == [True, False, True]
    with pytest.raises(InputError, match="unlearnable"):
        _ceis(learnable=[False, False, False])
    with pytest.raises(InputError, match="3 booleans"):
        _ceis(learnable=[True, False])


def test_defensive_component_bounds_the_weights():
    guarded = _ceis(defensive=0.1)
    np.testing.assert_allclose(guarded.weights, [0.3, 0.3, 0.3, 0.1])
    assert guarded.components[-1] is P_NAT
    assert guarded.describe()["weight_bound"] == pytest.approx(10.0)
    b = np.linspace(-3.0, 6.0, 2001)
    assert np.exp(guarded.log_weight(b)).max() <= 10.0 + 1e-9
    # A lone proposal far from p_nat's bulk: weights there explode without the guard.
    far = TrainingDistribution.ceis(P_NAT, [(-0.5, 0.3)], bounds=None)
    far_guarded = TrainingDistribution.ceis(P_NAT, [(-0.5, 0.3)], defensive=0.1, bounds=None)
    assert np.exp(far.log_weight(b)).max() > 1e6
    assert np.exp(far_guarded.log_weight(b)).max() <= 10.0 + 1e-9
    assert far_guarded.weight_range()[1] == pytest.approx(10.0, rel=1e-3)
    with pytest.raises(InputError, match="defensive"):
        _ceis(defensive=1.0)


def test_ceis_training_weights_are_unbiased_for_naturalistic_expectations():
    d = _ceis(defensive=0.1)
    b = d.sample(50_000, random_state=1)
    w = np.exp(d.log_weight(b))
    f = (b < 0.5).astype(float)
    est, se = np.mean(w * f), np.std(w * f, ddof=1) / math.sqrt(b.size)
    assert abs(est - stats.norm.cdf(-2.0)) < 4 * se
    assert np.mean(w) == pytest.approx(1.0, abs=4 * np.std(w) / math.sqrt(b.size))


def test_gep_gis_nep():
    gep = TrainingDistribution.gep(P_NAT)
    gis = TrainingDistribution.gis(P_NAT)
    nep = TrainingDistribution.nep(P_NAT)
    b = np.linspace(-1, 3, 9)
    np.testing.assert_array_equal(gep.log_weight(b), np.zeros(9))
    np.testing.assert_array_equal(nep.log_weight(b), np.zeros(9))
    np.testing.assert_allclose(gis.log_weight(b), stats.norm.logpdf(b, 1.5, 0.5) + math.log(4))
    np.testing.assert_allclose(gep.logpdf(b), np.full(9, -math.log(4)))
    s = gep.sample(2000, random_state=2)
    assert s.min() >= -1 and s.max() <= 3
    assert stats.kstest(nep.sample(2000, random_state=3), stats.norm(1.5, 0.5).cdf).pvalue > 1e-3
    assert not gep.weighted and gis.weighted and not nep.weighted
    # Per-vehicle mode: zeros for unweighted schemes, the sum over present vehicles else.
    betas = np.array([[0.0, 1.0], [2.0, 0.0]])
    seen = np.array([[True, True], [True, False]])
    np.testing.assert_array_equal(gep.log_weight_per_vehicle(betas, seen), [0.0, 0.0])
    want = [gis.log_weight([0.0, 1.0]).sum(), gis.log_weight([2.0])[0]]
    np.testing.assert_allclose(gis.log_weight_per_vehicle(betas, seen), want)


def test_make_training_distribution_by_name_and_describe():
    for name in SCHEMES:
        props = [(0.5, 0.5)] if name == "ceis" else ()
        d = make_training_distribution(name.upper(), parse_spec("normal:1.5,0.5"), props)
        assert d.scheme == name
        info = json.loads(json.dumps(d.describe(), allow_nan=False))
        assert info["scheme"] == name and info["components"]
        assert info["p_nat"] == "normal:1.5,0.5"
    ceis = make_training_distribution("ceis", P_NAT, [0.5, 2.0], defensive=0.1)
    assert isinstance(ceis.components[0], TruncNormal)  # means → N(μ, 0.5²) on [-1, 3]
    assert ceis.describe()["components"][0]["mu"] == 0.5
    assert make_training_distribution("gep").p_nat is None
    with pytest.raises(InputError, match="unknown training scheme"):
        make_training_distribution("ppo", P_NAT)
    with pytest.raises(InputError, match="needs the naturalistic density"):
        make_training_distribution("gis")
    with pytest.raises(InputError, match="CEIS only"):
        make_training_distribution("nep", P_NAT, [(0.5, 0.5)])
    with pytest.raises(InputError, match="at least one proposal"):
        make_training_distribution("ceis", P_NAT, [])
    with pytest.raises(InputError, match="not a density"):
        make_training_distribution("ceis", P_NAT, ["normal"])
    with pytest.raises(InputError, match="sigma"):
        make_training_distribution("ceis", P_NAT, [(0.5, -0.5)])


def test_ceis_accepts_ce_results_and_densities():
    def run(b):
        return b, np.where(b < 0.5, 2, 1)

    ce = cross_entropy_search(run, P_NAT, 1.5, n_per_iter=200, max_iter=2, n_final=50, seed=0)
    d = TrainingDistribution.ceis(P_NAT, [ce, Uniform(-1, 3)])
    assert d.components[0] is ce.proposal and isinstance(d.components[1], Uniform)
    b = d.sample(500, random_state=4)
    assert np.isfinite(d.log_weight(b)).all()


def test_simulator_config_accepts_a_training_distribution():
    from isgmt_train.sim.config import SimConfig

    d = _ceis(defensive=0.1)
    cfg = SimConfig(beta=d)
    assert cfg.beta is d
    assert d(np.array([0.5]))[0] == pytest.approx(d.pdf([0.5])[0])


def test_simulator_draws_world_betas_from_the_mixture():
    from isgmt_train.sim import SimConfig, reset

    d = TrainingDistribution.ceis(P_NAT, [-0.5, 2.5], defensive=0.1)
    st = reset(SimConfig(beta=d), seed=0, n_worlds=400)
    assert stats.kstest(np.asarray(st.world_beta), d.cdf).pvalue > 1e-3
