"""Cross-entropy proposal search on analytic egos whose failure region is known."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from isgmt_data.density import Normal, TruncNormal
from isgmt_data.errors import InputError
from isgmt_train.evaluation import CEResult, cross_entropy_search, elite_mean, log_weights

P_NAT = Normal(1.5, 0.5)
B0 = 0.5  # the analytic ego collides iff β < B0


def crash_below(beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Collision (-3) iff β < B0, else the goal (+3); a small β term orders the episodes."""
    fail = beta < B0
    return np.where(fail, -3.0, 3.0) + 0.1 * beta, np.where(fail, 2, 1)


def worst_at(beta0: float):
    """Episode reward lowest at β = beta0 (a bowl), outcome collision iff β < B0."""

    def run(beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (beta - beta0) ** 2, np.where(beta < B0, "collision", "success")

    return run


def _cond_mean_below(mu: float, sigma: float, t: float) -> float:
    """E[β | β < t] for β ~ N(mu, sigma²)."""
    a = (t - mu) / sigma
    return mu - sigma * stats.norm.pdf(a) / stats.norm.cdf(a)


def test_ce_moves_to_the_failure_region_and_stops():
    res = cross_entropy_search(crash_below, P_NAT, mu0=1.5, seed=0, failure_level=0.0)
    assert isinstance(res, CEResult)
    assert res.converged and res.n_iter < 10
    mus = np.array(res.mu_path)
    assert mus[0] == 1.5 and np.all(np.diff(mus[:-1]) < 0)  # moves down, then settles
    assert abs(mus[-1] - mus[-2]) < 0.01
    # The fixed point of the weighted update is the naturalistic mean of the failure region.
    assert res.mu == pytest.approx(_cond_mean_below(1.5, 0.5, B0), abs=0.03)
    # Final estimate: failures from the last proposal only, adaptation counted in totals.
    truth = stats.norm.cdf(-2.0) - stats.norm.cdf(-5.0)  # P(β < B0, β inside [-1, 3])
    c = res.estimate.collision
    assert abs(c.p - truth) < 4 * c.se
    assert res.estimate.n_episodes == 5000
    # Success: the direct estimate carries the huge weights of the success region (β up
    # to 3 under a proposal centred near 0.3); the complement does not, and both are
    # unbiased for P(success, β in [-1, 3]).
    direct, comp = res.estimate.success, res.estimate.success_complement
    s_truth = stats.norm.cdf(3.0) - stats.norm.cdf(-2.0)  # P(B0 <= β <= 3)
    assert abs(comp.p - s_truth) < 4 * comp.se
    assert abs(direct.p - s_truth) < 4 * direct.se
    assert comp.se < direct.se / 5
    assert c.pareto_k < 0.7 < res.estimate.pareto_k
    assert res.n_adaptation == 1000 * res.n_iter
    assert res.estimate.n_episodes_total == 5000 + res.n_adaptation
    assert res.p_nat_mass_outside == pytest.approx(stats.norm.cdf(-5) + stats.norm.sf(3))
    assert isinstance(res.proposal, TruncNormal) and res.proposal.mu == res.mu
    assert res.betas.shape == res.outcomes.shape == res.log_w.shape == (5000,)
    np.testing.assert_allclose(res.log_w, log_weights(res.betas, P_NAT, res.proposal))


def test_ce_with_the_spec_rule_finds_the_worst_beta_and_stops():
    res = cross_entropy_search(worst_at(0.3), P_NAT, mu0=1.5, n_per_iter=1000, seed=1)
    assert res.converged and res.n_iter <= 6
    assert res.mu == pytest.approx(0.3, abs=0.05)
    assert len(res.elite_thresholds) == len(res.elite_sizes) == res.n_iter
    assert all(s == 100 for s in res.elite_sizes)
    # Thresholds drop as the proposal centres on the worst β.
    assert res.elite_thresholds[-1] < res.elite_thresholds[0]


def test_weighted_and_unweighted_elite_means_match_their_targets():
    # β ~ q = N(0.5, 0.5²), reward = β: the elite is β < γ (the 10 % quantile of q).
    q = Normal(0.5, 0.5)
    b = q.sample(200_000, random_state=2)
    lw = log_weights(b, P_NAT, q)
    mu_w, gamma, elite = elite_mean(b, b, lw, 0.1, weighted=True)
    mu_u, gamma_u, elite_u = elite_mean(b, b, lw, 0.1, weighted=False)
    assert gamma == gamma_u and elite.size == 20_000
    assert gamma == pytest.approx(0.5 + 0.5 * stats.norm.ppf(0.1), abs=0.01)
    # Weighted: the naturalistic conditional mean E_pnat[β | β < γ] (the CE update);
    # unweighted (the authors' code): the proposal's E_q[β | β < γ], further in the tail.
    assert mu_w == pytest.approx(_cond_mean_below(1.5, 0.5, gamma), abs=0.01)
    assert mu_u == pytest.approx(_cond_mean_below(0.5, 0.5, gamma), abs=0.01)
    assert mu_w > mu_u + 0.08


def test_unweighted_elite_drifts_past_the_failure_region():
    kw = dict(mu0=1.5, seed=3, failure_level=0.0, n_per_iter=500, n_final=500)
    weighted = cross_entropy_search(crash_below, P_NAT, **kw)
    unweighted = cross_entropy_search(crash_below, P_NAT, weighted_elite=False, **kw)
    # Unweighted, the update E_q[β | fail] ignores p_nat: it settles mid-way in the
    # failure window [-1, B0] of the truncated proposal, far from E_pnat[β | fail].
    assert weighted.mu == pytest.approx(_cond_mean_below(1.5, 0.5, B0), abs=0.05)
    assert unweighted.mu < weighted.mu - 0.4
    # Without the bound there is no fixed point: each update is E_q[β | β < B0] < μ_k,
    # so μ creeps down for all 10 iterations.
    free = cross_entropy_search(crash_below, P_NAT, weighted_elite=False, bounds=None, **kw)
    assert not free.converged and free.n_iter == 10
    assert np.all(np.diff(free.mu_path) < 0) and free.mu < weighted.mu - 0.6
    free_w = cross_entropy_search(crash_below, P_NAT, bounds=None, **kw)
    assert free_w.converged and free_w.mu == pytest.approx(weighted.mu, abs=0.05)


def test_failure_level_caps_the_elite_once_failures_are_common():
    q = Normal(0.3, 0.5)
    b = q.sample(1000, random_state=4)
    r, _ = crash_below(b)
    lw = log_weights(b, P_NAT, q)
    _, level, elite = elite_mean(b, r, lw, 0.1, failure_level=0.0)
    assert elite.size == int((b < B0).sum()) > 100
    assert level < 0
    _, _, elite10 = elite_mean(b, r, lw, 0.1)
    assert elite10.size == 100


def test_same_seed_same_result_and_other_seed_differs():
    kw = dict(mu0=1.5, n_per_iter=300, n_final=400, failure_level=0.0)
    a = cross_entropy_search(crash_below, P_NAT, seed=11, **kw)
    b = cross_entropy_search(crash_below, P_NAT, seed=11, **kw)
    c = cross_entropy_search(crash_below, P_NAT, seed=12, **kw)
    assert a.mu_path == b.mu_path
    assert a.estimate.to_dict() == b.estimate.to_dict()
    np.testing.assert_array_equal(a.betas, b.betas)
    assert a.mu_path != c.mu_path


def test_max_iter_zero_estimates_from_mu0_and_callback_and_json():
    calls = []
    res = cross_entropy_search(
        crash_below,
        P_NAT,
        mu0=0.4,
        max_iter=0,
        n_final=300,
        seed=5,
        bounds=None,
        on_iteration=lambda k, mu, lvl: calls.append(k),
    )
    assert res.mu_path == (0.4,) and res.n_adaptation == 0 and not res.converged
    assert isinstance(res.proposal, Normal) and res.p_nat_mass_outside == 0.0
    assert calls == []
    res = cross_entropy_search(
        crash_below,
        P_NAT,
        mu0=5.0,
        max_iter=3,
        n_per_iter=200,
        n_final=200,
        seed=5,
        tol=0.0,
        on_iteration=lambda k, mu, lvl: calls.append(k),
    )
    assert res.mu_path[0] == 3.0  # mu0 clipped into the bounds
    assert calls == [0, 1, 2] and res.n_adaptation == 600
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    assert d["n_iter"] == 3 and d["estimate"]["n_episodes_total"] == 800
    assert d["proposal"].startswith("truncnormal:")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(sigma=-0.5), "sigma"),
        (dict(sigma=0.0), "sigma"),
        (dict(elite_frac=0.0), "elite_frac"),
        (dict(elite_frac=1.0), "elite_frac"),
        (dict(n_per_iter=1), "n_per_iter"),
        (dict(n_final=1), "n_final"),
        (dict(max_iter=-1), "max_iter"),
        (dict(tol=-1.0), "tol"),
        (dict(bounds=(3.0, -1.0)), "bounds"),
        (dict(mu0=math.nan), "mu0"),
    ],
)
def test_bad_parameters(kwargs, match):
    args = dict(mu0=1.5, n_per_iter=50, n_final=50, seed=0) | kwargs
    with pytest.raises(InputError, match=match):
        cross_entropy_search(crash_below, P_NAT, **args)


@pytest.mark.parametrize(
    ("run", "match"),
    [
        (lambda b: (np.zeros(b.size - 1), np.ones(b.size, int)), "rewards for"),
        (lambda b: (np.full(b.size, np.nan), np.ones(b.size, int)), "non-finite"),
        (lambda b: (np.zeros(b.size), np.full(b.size, "crash")), "unknown outcome"),
        (lambda b: np.zeros(b.size), "tuple"),
    ],
)
def test_bad_run_episodes(run, match):
    with pytest.raises(InputError, match=match):
        cross_entropy_search(run, P_NAT, mu0=1.5, n_per_iter=20, n_final=20, seed=0)


def test_elite_outside_p_nat_support_is_an_error():
    from isgmt_data.density import Uniform

    p_nat = Uniform(2.0, 3.0)
    q = Uniform(-1.0, 3.0)
    b = np.linspace(-1.0, 1.9, 50)
    with pytest.raises(InputError, match="zero density at every elite"):
        elite_mean(b, b, log_weights(b, p_nat, q), 0.1)
