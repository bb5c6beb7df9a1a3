"""IS estimates: unbiasedness, variance reduction, diagnostics, intervals, bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import integrate, stats

from isgmt_data.density import Normal
from isgmt_data.errors import InputError
from isgmt_train.evaluation import (
    OUTCOME_CODES,
    OUTCOMES,
    ISEstimate,
    effective_sample_size,
    estimate,
    log_weights,
    log_weights_per_vehicle,
    max_weight_share,
    outcome_codes,
    pareto_khat,
    self_normalized_mean,
    summarize_over_seeds,
    wilson_interval,
)

P_NAT = Normal(1.5, 0.5)


def _fail_outcomes(beta: np.ndarray, b0: float) -> np.ndarray:
    """Analytic ego: collision iff β < b0, otherwise success."""
    return np.where(beta < b0, "collision", "success")


def test_log_weights_are_log_ratio_of_the_densities():
    q = Normal(0.5, 0.5)
    b = np.linspace(-1, 3, 9)
    want = np.log(stats.norm.pdf(b, 1.5, 0.5) / stats.norm.pdf(b, 0.5, 0.5))
    np.testing.assert_allclose(log_weights(b, P_NAT, q), want, rtol=1e-12)


def test_is_estimate_is_unbiased_and_its_intervals_cover():
    # failure iff β < 0.5 under N(1.5, 0.5²): p = Φ(-2) ≈ 0.02275, proposal N(0.5, 0.5²).
    truth = stats.norm.cdf(-2.0)
    q = Normal(0.5, 0.5)
    reps, n = 400, 500
    betas = q.sample(reps * n, random_state=1).reshape(reps, n)
    lw = log_weights(betas.ravel(), P_NAT, q).reshape(reps, n)
    ests = [estimate(_fail_outcomes(b, 0.5), w) for b, w in zip(betas, lw, strict=True)]
    p = np.array([e.collision.p for e in ests])
    se_of_mean = p.std(ddof=1) / math.sqrt(reps)
    assert abs(p.mean() - truth) < 4 * se_of_mean
    # The within-run standard error matches the spread across runs.
    se = np.array([e.collision.se for e in ests])
    assert se.mean() == pytest.approx(p.std(ddof=1), rel=0.15)
    lo95 = np.array([e.collision.ci95[0] for e in ests])
    hi95 = np.array([e.collision.ci95[1] for e in ests])
    lo90 = np.array([e.collision.ci90[0] for e in ests])
    hi90 = np.array([e.collision.ci90[1] for e in ests])
    cover95 = np.mean((lo95 <= truth) & (truth <= hi95))
    cover90 = np.mean((lo90 <= truth) & (truth <= hi90))
    assert 0.92 <= cover95 <= 0.98
    assert 0.86 <= cover90 <= 0.94
    # Success is the complement on every draw; its IS estimate is unbiased for 1 - p too.
    s = np.array([e.success.p for e in ests])
    assert abs(s.mean() - (1 - truth)) < 4 * s.std(ddof=1) / math.sqrt(reps)


def test_variance_reduction_against_naive_monte_carlo_on_a_rare_event():
    b0 = 1.5 + 0.5 * stats.norm.ppf(1e-3)  # P_nat(β < b0) = 1e-3
    truth = 1e-3
    reps, n = 200, 1000
    q = Normal(b0 - 0.15, 0.5)  # near the conditional mean of the failure region
    bq = q.sample(reps * n, random_state=2).reshape(reps, n)
    lwq = log_weights(bq.ravel(), P_NAT, q).reshape(reps, n)
    is_p = np.array(
        [estimate(_fail_outcomes(b, b0), w).collision.p for b, w in zip(bq, lwq, strict=True)]
    )
    bn = P_NAT.sample(reps * n, random_state=3).reshape(reps, n)
    mc_p = np.array([estimate(_fail_outcomes(b, b0), np.zeros(n)).collision.p for b in bn])
    var_is, var_mc = is_p.var(ddof=1), mc_p.var(ddof=1)
    assert abs(is_p.mean() - truth) < 4 * is_p.std(ddof=1) / math.sqrt(reps)
    # Naive MC has var p(1-p)/n; IS with a proposal on the failure region beats it by >50x.
    assert var_mc == pytest.approx(truth * (1 - truth) / n, rel=0.3)
    assert var_mc / var_is > 50
    one = estimate(_fail_outcomes(bq[0], b0), lwq[0])
    assert one.collision.rel_half_width90 < 0.3  # the NADE/D2RL accuracy target at n=1000


def test_per_vehicle_log_weight_ignores_absent_slots():
    q = Normal(1.0, 0.8)
    betas = np.array([[0.2, 1.1, 0.0, 0.0], [2.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    appeared = np.array([[True, True, False, False], [True, False, False, False], [False] * 4])
    per = P_NAT.logpdf(betas.ravel()) - q.logpdf(betas.ravel())
    want = (per.reshape(betas.shape) * appeared).sum(axis=1)
    got = log_weights_per_vehicle(betas, appeared, P_NAT, q)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert got[2] == 0.0
    # Whatever the empty slots hold (0, the authors' placeholder, or NaN) does not matter.
    junk = np.where(appeared, betas, np.nan)
    np.testing.assert_allclose(log_weights_per_vehicle(junk, appeared, P_NAT, q), want)
    # The authors' defect (empty slots at β = 0 in the product) would give another answer.
    with_empty = per.reshape(betas.shape).sum(axis=1)
    assert not np.allclose(with_empty, want)


def test_per_vehicle_bad_input():
    with pytest.raises(InputError, match="appeared"):
        log_weights_per_vehicle(np.zeros((2, 3)), np.ones((2, 2), bool), P_NAT, P_NAT)
    with pytest.raises(InputError, match="non-finite"):
        log_weights_per_vehicle(np.full((1, 2), np.nan), np.ones((1, 2), bool), P_NAT, P_NAT)
    with pytest.raises(InputError):
        log_weights_per_vehicle(np.zeros((0, 3)), np.zeros((0, 3), bool), P_NAT, P_NAT)


def test_ess_and_max_share_on_hand_made_weights():
    assert effective_sample_size(np.zeros(4)) == pytest.approx(4.0)
    assert max_weight_share(np.zeros(4)) == pytest.approx(0.25)
    lw = np.log([1.0, 2.0, 3.0, 4.0])
    assert effective_sample_size(lw) == pytest.approx(100.0 / 30.0)
    assert max_weight_share(lw) == pytest.approx(0.4)
    # Invariant to the weights' scale, and stable far outside exp's range.
    assert effective_sample_size(lw + 800.0) == pytest.approx(100.0 / 30.0)
    assert max_weight_share(lw - 800.0) == pytest.approx(0.4)
    one = np.array([0.0, -np.inf, -np.inf, -np.inf])
    assert effective_sample_size(one) == pytest.approx(1.0)
    assert max_weight_share(one) == pytest.approx(1.0)


def test_wilson_interval_known_values():
    # Textbook values (Newcombe 1998, Table I / Agresti & Coull 1998).
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))
    lo, hi = wilson_interval(50, 100)
    assert (lo, hi) == (pytest.approx(0.4038, abs=1e-4), pytest.approx(0.5962, abs=1e-4))
    lo, hi = wilson_interval(10, 10)
    assert hi == 1.0 and lo == pytest.approx(0.7225, abs=1e-4)
    with pytest.raises(InputError):
        wilson_interval(3, 2)


@pytest.mark.parametrize("xi", [0.2, 0.7])
def test_pareto_khat_recovers_the_tail_shape(xi):
    x = stats.genpareto.rvs(xi, size=20000, random_state=np.random.default_rng(4))
    k = pareto_khat(np.log(x))
    assert k == pytest.approx(xi, abs=0.12)
    # Against scipy's maximum-likelihood fit of the same tail exceedances.
    m = int(math.ceil(min(0.2 * x.size, 3 * math.sqrt(x.size))))
    s = np.sort(x)
    mle = stats.genpareto.fit(s[-m:] - s[-m - 1], floc=0)[0]
    assert k == pytest.approx(mle, abs=0.1)


def test_pareto_khat_edge_cases():
    assert pareto_khat(np.zeros(100)) == -math.inf  # all-equal weights: bounded tail
    assert math.isnan(pareto_khat(np.log(np.arange(1.0, 21.0))))  # n < 25: no fit


def test_estimate_fields_counts_and_json():
    rng = np.random.default_rng(5)
    codes = rng.choice([1, 2, 3], size=300, p=[0.6, 0.3, 0.1])
    names = np.asarray(OUTCOMES)[codes - 1]
    # Plain Monte Carlo (q = p_nat): every weight 1, the IS rate equals the raw rate.
    e = estimate(codes, np.zeros(codes.size), n_adaptation=700)
    assert isinstance(e, ISEstimate)
    for j, name in enumerate(OUTCOMES, start=1):
        r = e.rate(name)
        assert r.n_events == int((codes == j).sum())
        assert r.p == pytest.approx(r.raw) == pytest.approx(np.mean(codes == j))
        ind = (codes == j).astype(float)
        assert r.se == pytest.approx(ind.std(ddof=1) / math.sqrt(codes.size))
        assert r.ci95[0] == pytest.approx(r.p - 1.959964 * r.se, abs=1e-6)
        assert r.rel_half_width90 == pytest.approx(1.644854 * r.se / r.p, rel=1e-5)
        assert r.raw_ci95 == tuple(float(v) for v in wilson_interval(r.n_events, codes.size))
    comp = e.success_complement
    assert comp.p == pytest.approx(e.success.p) and comp.se == pytest.approx(e.success.se)
    assert comp.n_events == e.success.n_events and comp.raw == e.success.raw
    assert estimate(codes, np.zeros(300), covered_mass=0.9).success_complement.p == (
        pytest.approx(e.success.p - 0.1)
    )
    assert e.ess == pytest.approx(300.0) and e.max_weight_share == pytest.approx(1 / 300)
    assert e.mean_weight == pytest.approx(1.0)
    assert (e.n_episodes, e.n_episodes_total) == (300, 1000)
    # Strings, upper case included, and codes give the same estimate.
    assert estimate(np.char.upper(names), np.zeros(300)).timeout == e.timeout
    d = json.loads(json.dumps(e.to_dict(), allow_nan=False))
    assert set(OUTCOMES) <= set(d) and d["n_episodes_total"] == 1000 and "notes" in d


def test_intervals_are_clipped_to_unit_interval_and_zero_rate_is_json_safe():
    # One heavy-weight collision among 20 episodes: the normal CI would go below 0.
    lw = np.zeros(20)
    lw[0] = math.log(5.0)
    codes = np.ones(20, int)
    codes[0] = 2
    e = estimate(codes, lw)
    assert e.collision.p == pytest.approx(0.25)
    assert e.collision.p - 1.96 * e.collision.se < 0
    assert e.collision.ci95[0] == 0.0 and 0 < e.collision.ci95[1] <= 1
    assert e.timeout.p == 0 and math.isinf(e.timeout.rel_half_width90)
    assert e.to_dict()["timeout"]["rel_half_width90"] is None
    json.dumps(e.to_dict(), allow_nan=False)


def test_outcome_codes_round_trip_through_the_simulators_names():
    from isgmt_train.sim.outcomes import OUTCOME_NAMES, outcome_names

    codes = np.array([1, 3, 2, 2, 1], np.int8)
    np.testing.assert_array_equal(outcome_codes(outcome_names(codes)), codes)
    assert [OUTCOME_NAMES[OUTCOME_CODES[n]] for n in OUTCOMES] == list(OUTCOMES)
    np.testing.assert_array_equal(outcome_codes(["success", "timeout", "collision"]), [1, 3, 2])
    with pytest.raises(InputError, match="running"):
        outcome_codes(outcome_names(np.array([0, 1])))


@pytest.mark.parametrize(
    ("outcomes", "log_w", "match"),
    [
        (["success", "crash"], [0.0, 0.0], "unknown outcome 'crash'"),
        ([1, 0], [0.0, 0.0], "running"),
        ([1, 4], [0.0, 0.0], "unknown outcome"),
        ([], [], "empty"),
        (["success"], [0.0], "at least 2"),
        (["success", "collision"], [0.0], "log_w has 1"),
        (["success", "collision"], [0.0, np.nan], "finite or -inf"),
        (["success", "collision"], [0.0, np.inf], "finite or -inf"),
        (["success", "collision"], [-np.inf, -np.inf], "every weight is 0"),
        ([1.5, 2.0], [0.0, 0.0], "dtype"),
    ],
)
def test_estimate_bad_input(outcomes, log_w, match):
    with pytest.raises(InputError, match=match):
        estimate(np.asarray(outcomes), np.asarray(log_w, float))


def test_estimate_rejects_negative_adaptation_and_bad_betas():
    with pytest.raises(InputError, match="n_adaptation"):
        estimate([1, 2], [0.0, 0.0], n_adaptation=-1)
    with pytest.raises(InputError, match="covered_mass"):
        estimate([1, 2], [0.0, 0.0], covered_mass=0.0)
    with pytest.raises(InputError, match="empty"):
        log_weights([], P_NAT, P_NAT)
    with pytest.raises(InputError, match="non-finite"):
        log_weights([0.0, np.nan], P_NAT, P_NAT)
    from isgmt_data.density import Uniform

    with pytest.raises(InputError, match="zero density under the proposal"):
        log_weights([3.5], P_NAT, Uniform(-1, 3))


def test_summarize_over_seeds_reports_spread_across_seeds():
    rng = np.random.default_rng(6)
    ests = []
    for _ in range(5):
        codes = rng.choice([1, 2, 3], size=200, p=[0.7, 0.2, 0.1])
        ests.append(estimate(codes, rng.normal(0, 0.3, 200), n_adaptation=100))
    s = summarize_over_seeds(ests)
    vals = np.array([e.collision.p for e in ests])
    assert s["collision"]["mean"] == pytest.approx(vals.mean())
    assert s["collision"]["std"] == pytest.approx(vals.std(ddof=1))
    assert s["collision"]["sem"] == pytest.approx(vals.std(ddof=1) / math.sqrt(5))
    assert s["n_seeds"] == 5 and s["n_episodes_total"] == 5 * 300
    assert "across seeds" in s["spread"] and "Bernoulli" in s["spread"]
    json.dumps(s, allow_nan=False)
    assert summarize_over_seeds(ests[:1])["success"]["std"] == 0.0
    with pytest.raises(InputError):
        summarize_over_seeds([])
    with pytest.raises(InputError):
        summarize_over_seeds([ests[0], {"p": 0.1}])


def test_self_normalized_mean_of_a_bounded_quantity():
    q = Normal(0.8, 0.7)
    b = q.sample(20000, random_state=7)
    lw = log_weights(b, P_NAT, q)
    f = np.clip(b, -1, 3)  # bounded
    truth = integrate.quad(lambda x: np.clip(x, -1, 3) * stats.norm.pdf(x, 1.5, 0.5), -6, 9)[0]
    m, se = self_normalized_mean(f, lw)
    assert abs(m - truth) < 4 * se
    # Any constant in the log weights cancels.
    assert self_normalized_mean(f, lw + 123.0)[0] == pytest.approx(m)
    with pytest.raises(InputError):
        self_normalized_mean(f[:-1], lw)


def test_per_episode_sd_is_the_papers_plus_minus():
    rng = np.random.default_rng(3)
    codes = rng.choice([1, 2, 3], size=4000, p=[0.8, 0.15, 0.05])
    e = estimate(codes, np.zeros(codes.size))  # plain Monte Carlo: w = 1
    for name, p in (("collision", 0.15), ("timeout", 0.05)):
        r = e.rate(name)
        assert r.sd == pytest.approx(r.se * math.sqrt(codes.size))
        # for w = 1 it is the Bernoulli sqrt(p(1-p)) the paper's tables show as "±"
        assert r.sd == pytest.approx(math.sqrt(r.p * (1 - r.p)), rel=1e-3)
        assert r.sd == pytest.approx(math.sqrt(p * (1 - p)), rel=0.05)
    assert e.to_dict()["collision"]["sd"] == pytest.approx(e.collision.sd)


def test_warnings_flag_heavy_tails_and_a_tiny_ess():
    rng = np.random.default_rng(4)
    n = 5000
    codes = np.where(rng.random(n) < 0.3, 2, 1)
    calm = estimate(codes, np.zeros(n))
    assert calm.warnings() == [] and calm.to_dict()["trustworthy"] is True
    # generalised-Pareto weights of shape 1.2 on the collisions: infinite variance
    lw = np.where(codes == 2, np.log(stats.genpareto(1.2).rvs(n, random_state=5) + 1e-3), 0.0)
    heavy = estimate(codes, lw)
    assert heavy.collision.pareto_k > 0.7
    w = heavy.warnings()
    assert any(s.startswith("CR: Pareto") for s in w)
    d = heavy.to_dict()
    assert d["warnings"] == w and d["trustworthy"] is False
    # one weight dominating: ESS/n < 1 %
    lw = np.zeros(n)
    lw[0] = 30.0
    tiny = estimate(codes, lw)
    assert tiny.ess < 0.01 * n and any(s.startswith("ESS") for s in tiny.warnings())


def test_summary_over_seeds_keeps_the_per_episode_plus_minus():
    ests = [estimate(np.where(np.random.default_rng(s).random(500) < 0.2, 2, 1), np.zeros(500))
            for s in range(3)]
    out = summarize_over_seeds(ests)
    assert out["collision"]["mean_sd_within"] == pytest.approx(np.mean([e.collision.sd for e in ests]))
    lo, hi = out["collision"]["ci90_of_mean"]
    half = stats.t.ppf(0.95, 2) * out["collision"]["sem"]
    assert (hi - lo) / 2 == pytest.approx(half) and lo < out["collision"]["mean"] < hi
    assert "mean_sd_within" in out["spread"]
