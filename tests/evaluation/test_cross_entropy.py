"""The failure-targeted CE search on analytic egos whose failure region is known exactly."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from isgmt_data.density import Normal, TruncNormal
from isgmt_data.density.distributions import Mixture
from isgmt_data.errors import InputError
from isgmt_train.evaluation import (
    CEResult,
    cross_entropy_search,
    log_weights,
    repeat_cross_entropy_search,
)
from isgmt_train.evaluation.toys import logistic_toy, threshold_toy, two_sided_toy

Z90 = 1.6448536269514722
P_NAT = Normal(1.5, 0.5)
B0 = 0.5  # the bounded analytic ego collides iff β < B0


def crash_below(beta: np.ndarray):
    """Collision iff β < B0; criticality grows as β falls (1 at B0); reward −3 / +3 + 0.1β."""
    fail = beta < B0
    return 1.0 + (B0 - beta), np.where(fail, 2, 1), np.where(fail, -3.0, 3.0) + 0.1 * beta


def _cond_mean_below(mu: float, sigma: float, t: float, lo: float = -np.inf) -> float:
    """E[β | lo ≤ β < t] for β ~ N(mu, sigma²)."""
    a, b = (lo - mu) / sigma, (t - mu) / sigma
    return mu + sigma * (stats.norm.pdf(a) - stats.norm.pdf(b)) / (stats.norm.cdf(b) - stats.norm.cdf(a))


def test_multilevel_search_settles_on_the_failure_region_and_estimates_it():
    res = cross_entropy_search(crash_below, P_NAT, mu0=1.5, seed=0)
    assert isinstance(res, CEResult)
    assert res.stop_reason == "settled" and res.converged and res.n_iter < 10
    assert res.at_failure_level[-1] and not res.at_failure_level[0]
    assert "settled within its standard error" in res.describe_stop()
    # the level climbs to the failure level (1); the last step is within its own SE,
    # √(SE_t² + SE_{t−1}²), and no earlier step at the failure level was
    assert res.elite_thresholds[-1] == 1.0 and res.elite_thresholds[0] < 1.0
    se = [s[0] for s in res.mean_se]
    steps = np.abs(np.diff(res.mu_path))
    assert steps[-1] <= math.hypot(se[-1], se[-2])
    for t in range(1, res.n_iter - 1):
        assert not (res.at_failure_level[t] and steps[t] <= math.hypot(se[t], se[t - 1]))
    # the fixed point: p_nat conditioned on failure (within the β bounds)
    assert res.mu == pytest.approx(_cond_mean_below(1.5, 0.5, B0, lo=-1.0), abs=0.05)
    truth = stats.norm.cdf(-2.0) - stats.norm.cdf(-5.0)
    c = res.estimate.collision
    assert abs(c.p - truth) < 4 * c.se
    s_truth = stats.norm.cdf(3.0) - stats.norm.cdf(-2.0)
    comp = res.estimate.success_complement
    assert abs(comp.p - s_truth) < 4 * comp.se
    # sampling density: (1 − α) N_trunc(μ, σ²) + α p_nat restricted to the bounds
    assert isinstance(res.fitted, TruncNormal) and res.fitted.mu == res.mu
    assert isinstance(res.proposal, Mixture)
    np.testing.assert_allclose(res.log_w, log_weights(res.betas, P_NAT, res.proposal), atol=1e-9)
    assert np.exp(res.log_w).max() <= 1 / 0.1 + 1e-9  # the defensive bound
    assert res.n_adaptation == 1000 * res.n_iter
    assert res.estimate.n_episodes_total == 5000 + res.n_adaptation
    assert res.p_nat_mass_outside == pytest.approx(stats.norm.cdf(-5) + stats.norm.sf(3))


def test_without_the_defensive_component_the_weights_are_unbounded():
    res = cross_entropy_search(crash_below, P_NAT, mu0=1.5, seed=0, alpha=0.0, n_final=2000)
    assert isinstance(res.proposal, TruncNormal) and res.proposal is res.fitted
    assert np.exp(res.log_w).max() > 1 / 0.1  # above what α = 0.1 would allow


def test_paper_rule_needs_rewards_and_runs_to_the_bound_on_a_monotone_ego():
    def no_reward(b):
        return crash_below(b)[:2]

    with pytest.raises(InputError, match="episode rewards"):
        cross_entropy_search(no_reward, P_NAT, mu0=1.5, seed=0, rule="paper", n_per_iter=50, n_final=50)
    paper = cross_entropy_search(crash_below, P_NAT, mu0=1.5, seed=0, rule="paper", alpha=0.0)
    ours = cross_entropy_search(crash_below, P_NAT, mu0=1.5, seed=0)
    # lowest 10 % rewards = smallest β's: μ runs to the bound, and |Δμ| < tol calls it done
    assert paper.stop_reason == "|dmu| < tol" and paper.mu < -0.9
    assert "paper" in paper.describe_stop()
    assert abs(ours.mu - _cond_mean_below(1.5, 0.5, B0, lo=-1.0)) < abs(paper.mu - ours.mu)
    assert paper.settings["rule"] == "paper" and ours.settings["rule"] == "multilevel"


def test_iteration_cap_is_reported_when_no_failure_is_reached():
    def never_fails(b):
        return np.exp(-np.abs(b)), np.ones(b.size, int)

    res = cross_entropy_search(never_fails, P_NAT, mu0=1.5, seed=0, n_per_iter=100, n_final=100,
                               max_iter=4)
    assert res.stop_reason == "iteration cap" and not res.converged and res.n_iter == 4
    assert not any(res.at_failure_level)
    assert "iteration cap" in res.describe_stop() and "had not" in res.describe_stop()


def test_per_outcome_event_targets_one_failure_mode():
    toy = two_sided_toy(1e-2)  # collisions below -c, timeouts above c
    c = -stats.norm.ppf(5e-3)

    def run(score_sign):
        def episodes(b):
            _, outcome = toy(b)
            return score_sign * b - c, outcome  # closeness to the targeted boundary
        return episodes

    kw = dict(failure_level=0.0, bounds=None, seed=4, n_per_iter=1000, n_final=2000)
    col = cross_entropy_search(run(-1.0), toy.p_nat, 0.0, event="collision", **kw)
    tim = cross_entropy_search(run(1.0), toy.p_nat, 0.0, event="timeout", **kw)
    # timeouts are not the event of the collision search (and vice versa): the outcome
    # decides, whatever the score says
    assert col.mu == pytest.approx(toy.modes[0], abs=0.2)
    assert tim.mu == pytest.approx(toy.modes[1], abs=0.2)
    assert abs(col.estimate.collision.p - 5e-3) < 4 * col.estimate.collision.se


def test_mixture_finds_both_failure_modes_in_one_search():
    toy = two_sided_toy(1e-3)
    res = cross_entropy_search(toy, toy.p_nat, 0.0, family="mixture", failure_level=0.0,
                               bounds=None, seed=5)
    assert isinstance(res.mu, tuple) and len(res.mu) == 2
    np.testing.assert_allclose(sorted(res.mu), toy.modes, atol=0.2)
    assert res.stop_reason == "settled"
    e = res.estimate
    assert abs(e.collision.p + e.timeout.p - 1e-3) < 4 * math.hypot(e.collision.se, e.timeout.se)
    np.testing.assert_allclose(res.log_w, log_weights(res.betas, toy.p_nat, res.proposal), atol=1e-9)
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    assert len(d["mu"]) == 2 and d["settings"]["family"] == "mixture"


def test_same_seed_same_result_and_other_seed_differs():
    kw = dict(mu0=1.5, n_per_iter=300, n_final=400)
    a = cross_entropy_search(crash_below, P_NAT, seed=11, **kw)
    b = cross_entropy_search(crash_below, P_NAT, seed=11, **kw)
    c = cross_entropy_search(crash_below, P_NAT, seed=12, **kw)
    assert a.mu_path == b.mu_path
    assert a.estimate.to_dict() == b.estimate.to_dict()
    np.testing.assert_array_equal(a.betas, b.betas)
    assert a.mu_path != c.mu_path


def test_max_iter_zero_estimates_from_mu0_and_callback_and_json():
    calls = []
    res = cross_entropy_search(crash_below, P_NAT, mu0=0.4, max_iter=0, n_final=300, seed=5,
                               bounds=None, on_iteration=lambda k, mu, lvl: calls.append(k))
    assert res.mu_path == (0.4,) and res.n_adaptation == 0 and res.stop_reason == "iteration cap"
    assert isinstance(res.fitted, Normal) and res.p_nat_mass_outside == 0.0
    assert calls == []
    res = cross_entropy_search(crash_below, P_NAT, mu0=5.0, max_iter=3, n_per_iter=200,
                               n_final=200, seed=5, on_iteration=lambda k, mu, lvl: calls.append(k))
    assert res.mu_path[0] == 3.0  # mu0 clipped into the bounds
    assert calls == list(range(res.n_iter)) and res.n_adaptation == 200 * res.n_iter
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    assert d["n_iter"] == res.n_iter and d["estimate"]["n_episodes_total"] == 200 + res.n_adaptation
    assert d["fitted"].startswith("truncnormal:") and d["stop"] == res.describe_stop()


def test_repeated_searches_match_the_single_search_algorithm():
    toy = threshold_toy(1e-2)
    st = repeat_cross_entropy_search(toy, toy.p_nat, 0.0, repetitions=20, seed=0, bounds=None,
                                     failure_level=toy.failure_level, n_per_iter=500, n_final=500)
    assert st.mu.shape == (20, 1) and st.n_total.shape == (20,)
    assert (st.stop_reason == "settled").mean() > 0.8
    np.testing.assert_allclose(st.mu[:, 0], toy.modes[0], atol=0.2)
    np.testing.assert_allclose(st.se["event"], st.sd["event"] / math.sqrt(500))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(sigma=-0.5), "sigma"),
        (dict(sigma=0.0), "sigma"),
        (dict(rho=0.0), "rho"),
        (dict(rho=1.0), "rho"),
        (dict(alpha=1.0), "alpha"),
        (dict(alpha=-0.1), "alpha"),
        (dict(family="gmm"), "family"),
        (dict(rule="lowest"), "rule"),
        (dict(event="crash"), "event"),
        (dict(n_per_iter=1), "n_per_iter"),
        (dict(n_final=1), "n_final"),
        (dict(max_iter=-1), "max_iter"),
        (dict(tol=-1.0), "tol"),
        (dict(bounds=(3.0, -1.0)), "bounds"),
        (dict(mu0=math.nan), "mu0"),
        (dict(family="mixture", components=2, mu0=(0.0, 1.0, 2.0)), "components"),
    ],
)
def test_bad_parameters(kwargs, match):
    args = dict(mu0=1.5, n_per_iter=50, n_final=50, seed=0) | kwargs
    with pytest.raises(InputError, match=match):
        cross_entropy_search(crash_below, P_NAT, **args)


@pytest.mark.parametrize(
    ("run", "match"),
    [
        (lambda b: (np.zeros(b.size - 1), np.ones(b.size, int)), "criticality scores for"),
        (lambda b: (np.full(b.size, np.nan), np.ones(b.size, int)), "NaN"),
        (lambda b: (np.zeros(b.size), np.full(b.size, "crash")), "unknown outcome"),
        (lambda b: np.zeros(b.size), "tuple"),
    ],
)
def test_bad_run_episodes(run, match):
    with pytest.raises(InputError, match=match):
        cross_entropy_search(run, P_NAT, mu0=1.5, n_per_iter=20, n_final=20, seed=0)


def test_elite_outside_p_nat_support_is_an_error():
    from isgmt_data.density import Uniform

    def run(b):
        return -b, np.where(b < 0, 2, 1)

    with pytest.raises(InputError, match="zero density at every elite"):
        cross_entropy_search(run, Uniform(2.0, 3.0), mu0=-1.0, alpha=0.0, n_per_iter=50,
                             n_final=50, seed=0)


# ---------------------------------------------------------------------------------------
# The must-show study on exact toys (SPEC §4, issue 10): 500 repetitions per case at the
# SPEC budget (1000 per iteration, 5000 final; ~100 s). The width is the paper's in
# units of p_nat's spread: the paper's σ = 0.5 is the sd of its synthetic
# p_nat = N(1.5, 0.5²), so under the toys' N(0, 1) it is σ = 1. Half that width
# (σ = 0.5 here) under-covers the logistic toy, whose failures in the bulk of p_nat a
# thin proposal almost never samples (benchmarks/ce_logistic_cause.py, docs).

R = 500
BUDGET = dict(n_per_iter=1000, n_final=5000)
#: The paper's σ / sd(p_nat) = 0.5 / 0.5, times the toys' sd(p_nat) = 1.
TOY_SIGMA = 1.0


def _check_study(toy, family, seed, sigma=TOY_SIGMA, budget=BUDGET):
    st = repeat_cross_entropy_search(toy, toy.p_nat, 0.0, repetitions=R, seed=seed, bounds=None,
                                     failure_level=toy.failure_level, family=family, sigma=sigma,
                                     **budget)
    mu = np.where(st.weights > 0, st.mu, np.nan)
    err = np.nanmin(np.abs(mu[:, :, None] - np.array(toy.modes)[None, None, :]), axis=1).max(axis=1)
    est, se = st.p["event"], st.se["event"]
    bias_se = (est.mean() - toy.p) / (est.std(ddof=1) / math.sqrt(R))
    coverage = np.mean(np.abs(est - toy.p) <= Z90 * se)
    return float(np.median(err)), float(bias_se), float(coverage)


@pytest.mark.parametrize("p", [1e-2, 1e-3, 1e-4])
@pytest.mark.parametrize(
    ("make", "family"),
    [(threshold_toy, "gaussian"), (two_sided_toy, "mixture"),
     (lambda p: logistic_toy(p, scale=0.15), "gaussian")],
    ids=["threshold", "two-sided-mixture", "logistic-0.15"],
)
def test_toy_study_meets_the_targets(make, family, p):
    toy = make(p)
    assert toy.p_nat.std() == TOY_SIGMA  # σ = sd(p_nat): the paper's ratio
    err, bias_se, coverage = _check_study(toy, family, seed=100 + int(-math.log10(p)))
    assert err <= 0.2
    assert abs(bias_se) <= 3
    assert 0.86 <= coverage <= 0.94


def test_logistic_toy_under_covers_with_half_the_width():
    # σ = 0.5 under N(0, 1): the measured miss of docs/evaluation.md (0.858 at p = 1e-3,
    # 0.788 at 1e-4 with the SPEC budget; 0.748 at 1e-4 with this smaller one)
    toy = logistic_toy(1e-4, scale=0.15)
    _, _, coverage = _check_study(toy, "gaussian", seed=104, sigma=0.5,
                                  budget=dict(n_per_iter=500, n_final=1000))
    assert coverage < 0.8


def test_single_gaussian_misses_one_of_two_failure_modes():
    toy = two_sided_toy(1e-3)
    _, _, coverage = _check_study(toy, "gaussian", seed=0, sigma=0.5,
                                  budget=dict(n_per_iter=500, n_final=1000))
    assert coverage < 0.6  # one mode only: the other is reached through α·p_nat alone


@pytest.mark.parametrize(
    ("make", "family", "n_per_iter"),
    [(threshold_toy, "gaussian", 50), (lambda p: logistic_toy(p, scale=0.15), "gaussian", 50),
     (two_sided_toy, "mixture", 100)],
    ids=["threshold", "logistic-0.15", "two-sided-mixture"],
)
def test_episodes_for_a_relative_half_width_of_0_3_at_p_1e_3(make, family, n_per_iter):
    # issue 10: ≥ 50× fewer episodes than naive MC for a 90 % relative half-width ≤ 0.3,
    # CE episodes counted. The final budget is the median that the searches' own sd says
    # is needed; a second set of searches with that budget checks it directly: about half
    # of them reach 0.3 (a median), their interval still covers, the mixture keeps both modes.
    toy = make(1e-3)
    kw = dict(repetitions=R, bounds=None, failure_level=toy.failure_level, family=family,
              n_per_iter=n_per_iter, sigma=TOY_SIGMA)
    st = repeat_cross_entropy_search(toy, toy.p_nat, 0.0, seed=7, n_final=2000, **kw)
    final = int(math.ceil(np.median((Z90 * st.sd["event"] / (0.3 * toy.p)) ** 2)))
    check = repeat_cross_entropy_search(toy, toy.p_nat, 0.0, seed=8, n_final=final, **kw)
    naive = Z90**2 * (1 - toy.p) / (0.09 * toy.p)
    assert naive / np.median(check.n_total) >= 50
    est, se = check.p["event"], check.se["event"]
    assert 0.4 <= np.mean(Z90 * se <= 0.3 * est) <= 0.75
    assert 0.84 <= np.mean(np.abs(est - toy.p) <= Z90 * se) <= 0.94
    if family == "mixture":  # a live mean within 0.2 of each mode (at 50 per iteration: 0.82)
        mu = np.where(check.weights > 0, check.mu, np.nan)
        err = np.nanmin(np.abs(mu[:, :, None] - np.array(toy.modes)[None, None, :]), axis=1).max(axis=1)
        assert np.mean(err <= 0.2) >= 0.95
