"""Cross-entropy search for an importance-sampling proposal of β that finds the ego's failures.

The rare-event CE method (Rubinstein & Kroese 2004; Kroese, Taimre & Botev 2011, ch. 13)
as SPEC §4 sets it, with the caller's ``run_episodes(betas) -> (criticality, outcome)``:

- **Event**: the ego's failure (collision or timeout) by default; ``event="collision"``
  or ``"timeout"`` target one outcome. The outcome decides what is an event; the
  criticality score (larger = closer to failure) only ranks the episodes on the way.
- **Multilevel rule** (``rule="multilevel"``, default): at iteration t the level is
  ``γ_t = min(failure_level, the ρ-quantile of the score from the top)`` and the elite is
  every episode with a score ≥ γ_t. Event episodes count as at or above
  ``failure_level``, the others as below it, whatever their score says.
- **Update**: the elite is weighted by the likelihood ratio ``w = p_nat/q_t`` (``q_t`` the
  whole sampling density, defensive part included) and the proposal refitted to it: the
  weighted mean for the single Gaussian, weighted EM for the mixture. The fixed point is
  ``p_nat`` conditioned on the event, the best proposal of its family.
- **Stop** when ``γ_t`` reached ``failure_level`` *and* every mean moved by no more than
  its own standard error (``stop_reason = "settled"``), or at ``max_iter``
  (``"iteration cap"``). The paper's rule (``rule="paper"``) stops when ``|Δμ| < tol``
  (``"|dmu| < tol"``).
- **Families**: ``"gaussian"``, ``N(μ, σ²)`` of fixed σ (the paper's), or ``"mixture"``,
  ``components`` Gaussians of the same fixed σ whose means and weights EM fits, so that
  separate failure modes (aggressive traffic → collisions, over-cooperative → deadlocks)
  each get a component. Both sample from ``(1 − α)·family + α·p_nat``: the defensive
  component bounds every weight by ``1/α``.
- **The paper's rule** (``rule="paper"``): elite = the ``⌈ρ·n⌉`` lowest episode rewards,
  stop at ``|Δμ| < tol``. It needs the rewards: ``run_episodes`` then returns a third
  array, the episode reward (the simulator's runner always does). On the simulator's
  rewards a collision's return overlaps a timeout's, so this rule does not isolate
  failures; it stays for comparison with the paper's tables.

Then ``n_final`` fresh episodes from the final proposal give the
:class:`~isgmt_train.evaluation.estimates.ISEstimate` (its ``n_episodes_total`` counts the
CE episodes). :func:`repeat_cross_entropy_search` runs many independent searches at once
(one array row each) for studies on analytic toys; :func:`cross_entropy_search` is its
one-row case, so both are the same code.

With ``bounds`` (default the β support ``(-1, 3)``) every component is truncated to the
bounds (the defensive one too: ``p_nat`` restricted to them), with exact densities in
the weights: the simulator's social policy is only defined there. The estimate then
refers to the β range; ``CEResult.p_nat_mass_outside`` is the mass it cannot reach.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import special

from isgmt_data._validate import check_finite, check_int
from isgmt_data.behaviour import BETA_MAX, BETA_MIN
from isgmt_data.density.distributions import Mixture, Normal, TruncNormal
from isgmt_data.errors import InputError
from isgmt_train.evaluation.estimates import ISEstimate, estimate, outcome_codes
from isgmt_train.sim.outcomes import COLLISION, SUCCESS, TIMEOUT

__all__ = [
    "EVENTS",
    "FAMILIES",
    "RULES",
    "STOP_REASONS",
    "CEResult",
    "CEStudy",
    "cross_entropy_search",
    "make_proposal",
    "repeat_cross_entropy_search",
]

#: Outcome codes of each CE target event.
EVENTS: dict[str, tuple[int, ...]] = {
    "failure": (COLLISION, TIMEOUT), "collision": (COLLISION,), "timeout": (TIMEOUT,),
}
#: Proposal families.
FAMILIES: tuple[str, ...] = ("gaussian", "mixture")
#: Elite and stopping rules: SPEC §4's multilevel rule and the paper's reward rule.
RULES: tuple[str, ...] = ("multilevel", "paper")
#: Why a search stopped.
STOP_REASONS: tuple[str, ...] = ("settled", "|dmu| < tol", "iteration cap")

RunEpisodes = Callable[[np.ndarray], tuple[Any, ...]]
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
#: EM sweeps per CE iteration (started from the previous fit, so few are needed).
_EM_SWEEPS = 10
#: A mixture component whose share of the weighted elite falls below this is dropped.
_MIN_COMPONENT_SHARE = 1e-3
#: Smoothed update of the mixture's component weights, ``π_t = a·π̂_t + (1 − a)·π_{t−1}``
#: (Rubinstein & Kroese 2004, §3.5, who advise a in [0.4, 0.9]). With a few elite
#: episodes per mode, the fitted shares are noisy; unsmoothed, a mode that drew a low
#: share is sampled less at the next iteration and drifts further down (the two-sided
#: toy at 100 episodes per iteration kept both modes in 97.4 % of searches, 98.8 %
#: smoothed). The means are not smoothed: they must walk to the failure region.
_PI_SMOOTHING = 0.7


def make_proposal(mu: float, sigma: float, bounds: tuple[float, float] | None = None) -> Any:
    """One Gaussian CE component: ``N(mu, sigma²)``, truncated to ``bounds`` if given.

    Parameters
    ----------
    mu, sigma : float
        Location and scale (β units), ``sigma > 0``.
    bounds : (float, float) or None
        β range; None for the untruncated normal.

    Returns
    -------
    Normal or TruncNormal
    """
    if bounds is None:
        return Normal(mu, sigma)
    return TruncNormal(mu, sigma, bounds[0], bounds[1])


class _Restricted:
    """``p_nat`` restricted to ``[lo, hi]`` and renormalised: the defensive component
    under bounds (the simulator cannot run a β outside them)."""

    def __init__(self, base: Any, lo: float, hi: float, mass: float) -> None:
        self.base, self.lo, self.hi, self.mass = base, lo, hi, mass
        self._log_mass = math.log(mass)
        self.support = (lo, hi)

    @property
    def spec(self) -> str:
        return f"restricted({getattr(self.base, 'spec', type(self.base).__name__)},[{self.lo!r},{self.hi!r}])"

    def logpdf(self, x: Any) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        inside = (x >= self.lo) & (x <= self.hi)
        return np.where(inside, np.asarray(self.base.logpdf(x), np.float64) - self._log_mass, -np.inf)

    def pdf(self, x: Any) -> np.ndarray:
        return np.exp(self.logpdf(x))

    def cdf(self, x: Any) -> np.ndarray:
        c = np.asarray(self.base.cdf(np.clip(np.asarray(x, np.float64), self.lo, self.hi)), np.float64)
        c0 = float(np.asarray(self.base.cdf(np.array([self.lo])))[0])
        return np.clip((c - c0) / self.mass, 0.0, 1.0)

    def sample(self, n_samples: int = 1, random_state: Any = None) -> np.ndarray:
        rng = np.random.default_rng(random_state)
        out = np.empty(0)
        while out.size < n_samples:  # rejection; the mass inside is ≥ 1 − 1e-3 in practice
            need = n_samples - out.size
            d = np.asarray(self.base.sample(int(need / self.mass) + 8, random_state=rng), np.float64)
            out = np.concatenate([out, d[(d >= self.lo) & (d <= self.hi)]])
        return out[:n_samples]

    def mean(self) -> float:
        b = self.sample(20_000, random_state=0)
        return float(b.mean())

    def std(self) -> float:
        return float(self.sample(20_000, random_state=0).std())


def _mass_outside(p_nat: Any, bounds: tuple[float, float] | None) -> float:
    """``P_nat(β ∉ bounds)``; nan if ``p_nat`` has no ``cdf``."""
    if bounds is None:
        return 0.0
    if not hasattr(p_nat, "cdf"):
        return math.nan
    c = np.asarray(p_nat.cdf(np.array(bounds)), dtype=np.float64)
    return float(min(max(c[0] + 1.0 - c[1], 0.0), 1.0))


def _defensive(p_nat: Any, bounds: tuple[float, float] | None, outside: float) -> Any:
    """The defensive component: ``p_nat``, restricted to ``bounds`` when it has mass outside."""
    if bounds is None or not outside > 1e-12 or not math.isfinite(outside):
        return p_nat
    return _Restricted(p_nat, bounds[0], bounds[1], 1.0 - outside)


# ---------------------------------------------------------------------------------------
# Settings


@dataclass(frozen=True)
class _Settings:
    sigma: float
    rho: float
    max_iter: int
    n_per_iter: int
    n_final: int
    family: str
    components: int
    alpha: float
    rule: str
    event: str
    failure_level: float
    tol: float
    weighted: bool
    bounds: tuple[float, float] | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "sigma": self.sigma, "rho": self.rho, "max_iter": self.max_iter,
            "n_per_iter": self.n_per_iter, "n_final": self.n_final, "family": self.family,
            "components": self.components, "alpha": self.alpha, "rule": self.rule,
            "event": self.event, "failure_level": self.failure_level, "tol": self.tol,
            "weighted_elite": self.weighted,
            "bounds": None if self.bounds is None else list(self.bounds),
        }


def _settings(p_nat, sigma, rho, max_iter, n_per_iter, n_final, family, components, alpha, rule,
              event, failure_level, tol, weighted, bounds) -> _Settings:
    if not hasattr(p_nat, "logpdf") or not hasattr(p_nat, "sample"):
        raise InputError(f"p_nat must be a density with logpdf and sample, got {type(p_nat).__name__}")
    sigma = check_finite("sigma", sigma)
    if sigma <= 0:
        raise InputError(f"sigma must be > 0, got {sigma}")
    rho = check_finite("rho", rho)
    if not 0 < rho < 1:
        raise InputError(f"rho must lie in (0, 1), got {rho}")
    if family not in FAMILIES:
        raise InputError(f"family must be one of {FAMILIES}, got {family!r}")
    if rule not in RULES:
        raise InputError(f"rule must be one of {RULES}, got {rule!r}")
    if event not in EVENTS:
        raise InputError(f"event must be one of {tuple(EVENTS)}, got {event!r}")
    components = check_int("components", components, 1) if family == "mixture" else 1
    alpha = check_finite("alpha", alpha)
    if not 0 <= alpha < 1:
        raise InputError(f"alpha must lie in [0, 1), got {alpha}")
    tol = check_finite("tol", tol)
    if tol < 0:
        raise InputError(f"tol must be >= 0, got {tol}")
    if bounds is not None:
        if len(bounds) != 2:
            raise InputError(f"bounds must be (lo, hi) or None, got {bounds!r}")
        lo, hi = check_finite("bounds[0]", bounds[0]), check_finite("bounds[1]", bounds[1])
        if not lo < hi:
            raise InputError(f"bounds must have lo < hi, got {bounds!r}")
        bounds = (lo, hi)
    return _Settings(
        sigma=sigma, rho=rho, max_iter=check_int("max_iter", max_iter, 0),
        n_per_iter=check_int("n_per_iter", n_per_iter, 2), n_final=check_int("n_final", n_final, 2),
        family=family, components=components, alpha=alpha, rule=rule, event=event,
        failure_level=check_finite("failure_level", failure_level), tol=tol, weighted=bool(weighted),
        bounds=bounds,
    )


# ---------------------------------------------------------------------------------------
# The proposal (1 − α) Σ_k π_k N_trunc(μ_k, σ²) + α p_def, for R searches at once


def _logsumexp_last(x: np.ndarray, keepdims: bool = False) -> np.ndarray:
    """``log Σ exp`` over the last (short) axis; -inf where every term is -inf.

    Pairwise ``logaddexp``: scipy's logsumexp and reductions over a length-2 axis cost a
    study most of its time.
    """
    out = x[..., 0]
    for k in range(1, x.shape[-1]):  # the few components, pairwise
        out = np.logaddexp(out, x[..., k])
    return out[..., None] if keepdims else out


def _is_event(codes: np.ndarray, event: str) -> np.ndarray:
    out = np.zeros(codes.shape, bool)
    for c in EVENTS[event]:  # one or two codes, not a per-episode loop
        out |= codes == c
    return out


class _Proposals:
    """Parameters of R proposals: means ``mu`` (R, K), component weights ``pi`` (R, K)."""

    def __init__(self, s: _Settings, p_def: Any, mu: np.ndarray, pi: np.ndarray) -> None:
        self.s, self.p_def, self.mu, self.pi = s, p_def, mu, pi

    def _log_mass(self, mu: np.ndarray) -> np.ndarray:
        if self.s.bounds is None:
            return np.zeros_like(mu)
        lo, hi = self.s.bounds
        a, b = (lo - mu) / self.s.sigma, (hi - mu) / self.s.sigma
        # log(Φ(b) − Φ(a)) without cancellation on either side of the mean
        upper = a > 0
        aa, bb = np.where(upper, -b, a), np.where(upper, -a, b)
        return special.log_ndtr(bb) + np.log1p(-np.exp(special.log_ndtr(aa) - special.log_ndtr(bb)))

    def component_logpdf(self, beta: np.ndarray, mu: np.ndarray | None = None) -> np.ndarray:
        """``log N_trunc(β; μ_k, σ²)``, shape (R, n, K), for ``beta`` (R, n)."""
        mu = self.mu if mu is None else mu
        z = (beta[:, :, None] - mu[:, None, :]) / self.s.sigma
        out = -0.5 * z * z - math.log(self.s.sigma) - _LOG_SQRT_2PI - self._log_mass(mu)[:, None, :]
        if self.s.bounds is not None:
            lo, hi = self.s.bounds
            out = np.where(((beta >= lo) & (beta <= hi))[:, :, None], out, -np.inf)
        return out

    def logpdf(self, beta: np.ndarray, log_p_def: np.ndarray) -> np.ndarray:
        """``log q(β)`` of the whole proposal (defensive part included), shape (R, n)."""
        with np.errstate(divide="ignore"):
            lpi = np.log(self.pi)[:, None, :]
            parts = [self.component_logpdf(beta) + lpi + math.log1p(-self.s.alpha)]
            if self.s.alpha > 0:
                parts.append((log_p_def + math.log(self.s.alpha))[:, :, None])
        return _logsumexp_last(np.concatenate(parts, axis=2))

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` draws from each of the R proposals, shape (R, n)."""
        R, K = self.mu.shape
        u = rng.random((R, n))
        defensive = u < self.s.alpha
        # component index by inverse CDF of π, per row
        v = rng.random((R, n))
        if K == 1:
            mu = np.broadcast_to(self.mu, (R, n))
        else:
            cum = np.cumsum(self.pi, axis=1)
            k = np.minimum((v[:, :, None] > cum[:, None, :]).sum(axis=2), K - 1)
            mu = np.take_along_axis(self.mu, k, axis=1)
        e = rng.random((R, n))
        if self.s.bounds is None:
            out = mu + self.s.sigma * special.ndtri(e)
        else:
            lo, hi = self.s.bounds
            a, b = special.ndtr((lo - mu) / self.s.sigma), special.ndtr((hi - mu) / self.s.sigma)
            out = np.clip(mu + self.s.sigma * special.ndtri(a + e * (b - a)), lo, hi)
        n_def = int(defensive.sum())
        if n_def:
            out[defensive] = np.asarray(self.p_def.sample(n_def, random_state=rng), np.float64)
        return out

    def density(self, row: int) -> tuple[Any, Any]:
        """``(fitted, proposal)`` density objects of one row: the family part, and the
        whole sampling density with the defensive component."""
        live = self.pi[row] > 0
        comps = [make_proposal(float(m), self.s.sigma, self.s.bounds) for m in self.mu[row][live]]
        fitted = comps[0] if len(comps) == 1 else Mixture(comps, self.pi[row][live])
        if self.s.alpha == 0:
            return fitted, fitted
        return fitted, Mixture([fitted, self.p_def], [1.0 - self.s.alpha, self.s.alpha])


def _initial(s: _Settings, mu0: Any, R: int) -> tuple[np.ndarray, np.ndarray]:
    m0 = np.atleast_1d(np.asarray(mu0, dtype=np.float64)).reshape(-1)
    if m0.size == 0 or not np.isfinite(m0).all():
        raise InputError(f"mu0 must be a finite number (or one per mixture component), got {mu0!r}")
    K = s.components
    if m0.size == 1:
        # spread the components around mu0: identical components would never separate
        m0 = m0[0] + s.sigma * (np.linspace(-1.0, 1.0, K) if K > 1 else np.zeros(1))
    elif m0.size != K:
        raise InputError(f"mu0 has {m0.size} means for {K} components")
    if s.bounds is not None:
        m0 = np.clip(m0, *s.bounds)
    return np.tile(m0, (R, 1)), np.full((R, K), 1.0 / K)


# ---------------------------------------------------------------------------------------
# One CE iteration


def _elite(s: _Settings, score: np.ndarray, events: np.ndarray, reward: np.ndarray | None):
    """Elite mask (R, n) and the level of each row (score units; reward units for "paper")."""
    R, n = score.shape
    n_elite = max(1, math.ceil(s.rho * n))
    if s.rule == "paper":
        order = np.argsort(reward, axis=1, kind="stable")[:, :n_elite]
        elite = np.zeros((R, n), bool)
        np.put_along_axis(elite, order, True, axis=1)
        level = np.take_along_axis(reward, order[:, -1:], axis=1)[:, 0]
        return elite, level, np.zeros(R, bool)
    g = s.failure_level
    below = np.nextafter(g, -np.inf)
    sc = np.where(events, np.maximum(score, g), np.minimum(score, below))
    top = -np.partition(-sc, n_elite - 1, axis=1)[:, n_elite - 1]  # the ⌈ρn⌉-th largest
    level = np.minimum(top, g)
    return sc >= level[:, None], level, level >= g


def _update(s: _Settings, props: _Proposals, beta: np.ndarray, v: np.ndarray):
    """Refit the family to the elite weights ``v`` (R, n): new means, weights, SEs (R, K)."""
    total = v.sum(axis=1)
    if not (total > 0).all():
        raise InputError(
            "p_nat has zero density at every elite beta: the proposal lies outside the "
            "support of p_nat; start the search (mu0) inside it"
        )
    mu, pi = props.mu.copy(), props.pi.copy()
    if s.family == "gaussian":
        resp = np.ones(beta.shape + (1,))
    else:
        for _ in range(_EM_SWEEPS):
            with np.errstate(divide="ignore"):
                lr = props.component_logpdf(beta, mu) + np.log(pi)[:, None, :]
            lr = lr - _logsumexp_last(lr, keepdims=True)
            resp = np.nan_to_num(np.exp(lr))
            vk = (v[:, :, None] * resp).sum(axis=1)
            pi_new = vk / total[:, None]
            pi_new = np.where(pi_new < _MIN_COMPONENT_SHARE, 0.0, pi_new)
            pi_new /= pi_new.sum(axis=1, keepdims=True)
            mu_new = np.where(vk > 0, (v[:, :, None] * resp * beta[:, :, None]).sum(axis=1)
                              / np.where(vk > 0, vk, 1.0), mu)
            done = np.abs(mu_new - mu).max() < 1e-6 and np.abs(pi_new - pi).max() < 1e-6
            mu, pi = mu_new, pi_new
            if done:
                break
        with np.errstate(divide="ignore"):
            lr = props.component_logpdf(beta, mu) + np.log(pi)[:, None, :]
        resp = np.nan_to_num(np.exp(lr - _logsumexp_last(lr, keepdims=True)))
    vr = v[:, :, None] * resp
    vk = vr.sum(axis=1)
    safe = np.where(vk > 0, vk, 1.0)
    mu_new = np.where(vk > 0, (vr * beta[:, :, None]).sum(axis=1) / safe, mu)
    # delta-method SE of a weighted mean: √(Σ v² (β − μ̂)²) / Σ v
    se = np.sqrt((vr**2 * (beta[:, :, None] - mu_new[:, None, :]) ** 2).sum(axis=1)) / safe
    ess = vk**2 / np.maximum((vr**2).sum(axis=1), 1e-300)
    if s.bounds is not None:
        mu_new = np.clip(mu_new, *s.bounds)
    if s.family == "gaussian":
        pi = np.ones_like(pi)
    return mu_new, pi, se, ess


# ---------------------------------------------------------------------------------------
# The engine: R independent searches, one per row


def _call(run_episodes: RunEpisodes, betas: np.ndarray, one_row: bool, need_reward: bool):
    """Run the episodes of (A, n) betas; criticality, outcome codes, reward or None."""
    out = run_episodes(betas[0] if one_row else betas)
    if not (isinstance(out, tuple) and len(out) in (2, 3)):
        raise InputError("run_episodes must return a tuple (criticality, outcome[, episode_reward])")
    score = np.asarray(out[0], dtype=np.float64).reshape(-1)
    if score.size != betas.size:
        raise InputError(f"run_episodes returned {score.size} criticality scores for {betas.size} betas")
    if np.isnan(score).any():
        raise InputError("run_episodes returned NaN criticality scores")
    codes = outcome_codes(np.asarray(out[1]).reshape(-1))
    if codes.size != betas.size:
        raise InputError(f"run_episodes returned {codes.size} outcomes for {betas.size} betas")
    reward = None
    if need_reward:
        if len(out) != 3:
            raise InputError('rule="paper" needs the episode rewards: run_episodes must return '
                             "(criticality, outcome, episode_reward)")
        reward = np.asarray(out[2], dtype=np.float64).reshape(-1)
        if reward.size != betas.size or not np.isfinite(reward).all():
            raise InputError("run_episodes returned episode rewards of the wrong size or non-finite")
        reward = reward.reshape(betas.shape)
    return score.reshape(betas.shape), codes.reshape(betas.shape), reward


def _search(run_episodes, p_nat, mu0, s: _Settings, rng, R: int, one_row: bool, on_iteration=None):
    outside = _mass_outside(p_nat, s.bounds)
    p_def = _defensive(p_nat, s.bounds, outside)
    mu, pi = _initial(s, mu0, R)
    props = _Proposals(s, p_def, mu, pi)
    active = np.ones(R, bool)
    n_iter = np.zeros(R, np.int64)
    reached = np.zeros(R, bool)
    stop = np.full(R, "iteration cap", dtype=object)
    history: list[dict[str, Any]] = []
    # SE of each row's previous means: μ0 is given (SE 0), so the first step is tested
    # against the first fit's SE alone
    se_prev = np.zeros(mu.shape)

    def lw_of(beta: np.ndarray, pr: _Proposals) -> np.ndarray:
        lp = np.asarray(p_nat.logpdf(beta.ravel()), np.float64).reshape(beta.shape)
        ld = lp if p_def is p_nat else np.asarray(p_def.logpdf(beta.ravel()), np.float64).reshape(beta.shape)
        return lp - pr.logpdf(beta, ld)

    for t in range(s.max_iter):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        sub = _Proposals(s, p_def, props.mu[idx], props.pi[idx])
        beta = sub.sample(s.n_per_iter, rng)
        score, codes, reward = _call(run_episodes, beta, one_row, s.rule == "paper")
        lw = lw_of(beta, sub)
        events = _is_event(codes, s.event)
        elite, level, at_level = _elite(s, score, events, reward)
        if s.weighted:
            finite = np.where(elite, lw, -np.inf)
            top = finite.max(axis=1, keepdims=True)
            v = np.where(elite, np.exp(finite - np.where(np.isfinite(top), top, 0.0)), 0.0)
        else:
            v = elite.astype(np.float64)
        new_mu, new_pi, se, ess = _update(s, sub, beta, v)
        step = np.abs(new_mu - sub.mu)
        live = new_pi > 0
        if s.rule == "paper":
            done = np.where(live, step < s.tol, True).all(axis=1)
            reason = "|dmu| < tol"
        else:
            # settled: each step within its own SE, √(SE_t² + SE_{t−1}²) for two
            # independent fits (at the fixed point the step is that noise alone)
            done = at_level & np.where(live, step <= np.hypot(se, se_prev[idx]), True).all(axis=1)
            reason = "settled"
        if s.family == "mixture":
            new_pi = np.where(new_pi > 0, _PI_SMOOTHING * new_pi + (1.0 - _PI_SMOOTHING) * sub.pi, 0.0)
            new_pi /= new_pi.sum(axis=1, keepdims=True)
        se_prev[idx] = se
        props.mu[idx], props.pi[idx] = new_mu, new_pi
        n_iter[idx] += 1
        reached[idx] |= at_level
        stop[idx[done]] = reason
        active[idx[done]] = False
        if one_row:
            history.append({
                "mu": new_mu[0].copy(), "pi": new_pi[0].copy(), "se": se[0].copy(),
                "level": float(level[0]), "at_level": bool(at_level[0]),
                "elite_size": int(elite[0].sum()), "elite_ess": float(ess[0].sum()),
                "event_fraction": float(events[0].mean()),
            })
            if on_iteration is not None:
                m = new_mu[0][new_pi[0] > 0]
                on_iteration(t, float(m[0]) if m.size == 1 else tuple(float(x) for x in m),
                             float(level[0]))

    beta = props.sample(s.n_final, rng)
    _, codes, _ = _call(run_episodes, beta, one_row, False)
    lw = lw_of(beta, props)
    return {"props": props, "n_iter": n_iter, "stop": stop, "reached": reached, "history": history,
            "betas": beta, "codes": codes, "log_w": lw, "outside": outside}


# ---------------------------------------------------------------------------------------
# One search


@dataclass(frozen=True, eq=False)
class CEResult:
    """Outcome of :func:`cross_entropy_search`.

    Attributes
    ----------
    mu_path : tuple
        ``(μ0, μ1, …, μ_T)``, β units: floats for the Gaussian family; for the mixture,
        tuples of the component means (a dropped component keeps its last mean, with
        weight 0 in ``weights_path``).
    weights_path : tuple of tuple of float
        Component weights of the family part per iteration (``(1.0,)`` for the Gaussian).
    sigma : float
        The fixed component scale (β units).
    fitted : Density
        The family part of the final proposal (``N(μ, σ²)`` or the Gaussian mixture),
        without the defensive component: what CEIS adds to its training mixture.
    proposal : Density
        The whole final sampling density ``(1 − α)·fitted + α·p_nat`` (``fitted`` when α = 0),
        whose density is in the weights.
    elite_thresholds : tuple of float
        Per iteration, the level γ_t (score units; episode reward units for the paper's
        rule).
    at_failure_level : tuple of bool
        Per iteration, whether γ_t had reached ``failure_level`` (multilevel rule).
    elite_sizes : tuple of int
    elite_ess : tuple of float
        Per iteration, the effective sample size of the elite weights.
    mean_se : tuple of tuple of float
        Per iteration, the standard error of each updated mean (β units).
    event_fractions : tuple of float
        Per iteration, the raw fraction of event episodes under the proposal.
    stop_reason : str
        ``"settled"`` (level reached and means settled within their SE), ``"|dmu| < tol"``
        (the paper's rule) or ``"iteration cap"``.
    n_adaptation : int
        Episodes spent in CE iterations.
    estimate : ISEstimate
        From the ``n_final`` episodes of the final proposal only (its ``n_episodes_total``
        includes ``n_adaptation``).
    settings : dict
        σ, ρ, the cap, family, components, α, rule, event, failure level, tol, bounds.
    bounds : (float, float) or None
    p_nat_mass_outside : float
        ``P_nat(β ∉ bounds)``: the estimate is of ``P(outcome, β ∈ bounds)``.
    betas, outcomes, log_w : ndarray of shape (n_final,)
        The final episodes (β, outcome code, log weight), for plots and re-analysis.
    """

    mu_path: tuple[Any, ...]
    weights_path: tuple[tuple[float, ...], ...]
    sigma: float
    fitted: Any
    proposal: Any
    elite_thresholds: tuple[float, ...]
    at_failure_level: tuple[bool, ...]
    elite_sizes: tuple[int, ...]
    elite_ess: tuple[float, ...]
    mean_se: tuple[tuple[float, ...], ...]
    event_fractions: tuple[float, ...]
    stop_reason: str
    n_adaptation: int
    estimate: ISEstimate
    settings: dict[str, Any]
    bounds: tuple[float, float] | None
    p_nat_mass_outside: float
    betas: np.ndarray = field(repr=False)
    outcomes: np.ndarray = field(repr=False)
    log_w: np.ndarray = field(repr=False)

    @property
    def mu(self) -> float | tuple[float, ...]:
        """Mean of the final proposal's family part (β units): a float for the Gaussian,
        a tuple of the means of the live components for the mixture."""
        last = self.mu_path[-1]
        if isinstance(last, tuple):
            return tuple(m for m, w in zip(last, self.weights_path[-1], strict=True) if w > 0)
        return last

    @property
    def converged(self) -> bool:
        """The search stopped by its rule, not by the iteration cap."""
        return self.stop_reason != "iteration cap"

    @property
    def n_iter(self) -> int:
        """CE iterations run."""
        return len(self.elite_thresholds)

    def describe_stop(self) -> str:
        """One line saying why the search stopped (printed by the CLI)."""
        if self.stop_reason == "settled":
            return (f"CE stopped after {self.n_iter} iterations: the level reached the failure "
                    "level and the mean settled within its standard error")
        if self.stop_reason == "|dmu| < tol":
            return f"CE stopped after {self.n_iter} iterations: |Δμ| < {self.settings['tol']} (the paper's rule)"
        reached = any(self.at_failure_level)
        return (f"CE hit the iteration cap ({self.n_iter}) before settling; the level "
                f"{'had' if reached else 'had not'} reached the failure level")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able summary (no per-episode arrays)."""
        def m(x: Any) -> Any:
            return [float(v) for v in x] if isinstance(x, tuple) else float(x)

        mu = self.mu
        return {
            "mu_path": [m(x) for x in self.mu_path],
            "weights_path": [[float(w) for w in ws] for ws in self.weights_path],
            "mu": m(mu),
            "sigma": float(self.sigma),
            "fitted": str(getattr(self.fitted, "spec", self.fitted)),
            "proposal": str(getattr(self.proposal, "spec", self.proposal)),
            "elite_thresholds": [float(t) for t in self.elite_thresholds],
            "at_failure_level": [bool(a) for a in self.at_failure_level],
            "elite_sizes": [int(s) for s in self.elite_sizes],
            "elite_ess": [float(s) for s in self.elite_ess],
            "mean_se": [[float(v) for v in se] for se in self.mean_se],
            "event_fractions": [float(f) for f in self.event_fractions],
            "n_iter": self.n_iter,
            "stop_reason": self.stop_reason,
            "stop": self.describe_stop(),
            "converged": bool(self.converged),
            "n_adaptation": int(self.n_adaptation),
            "settings": dict(self.settings),
            "bounds": None if self.bounds is None else [float(v) for v in self.bounds],
            "p_nat_mass_outside": float(self.p_nat_mass_outside),
            "estimate": self.estimate.to_dict(),
        }


def cross_entropy_search(
    run_episodes: RunEpisodes,
    p_nat: Any,
    mu0: float | tuple[float, ...],
    *,
    n_per_iter: int = 1000,
    n_final: int = 5000,
    seed: Any = None,
    sigma: float = 0.5,
    rho: float = 0.1,
    max_iter: int = 10,
    family: str = "gaussian",
    components: int = 2,
    alpha: float = 0.1,
    event: str = "failure",
    failure_level: float = 1.0,
    rule: str = "multilevel",
    tol: float = 0.01,
    weighted_elite: bool = True,
    bounds: tuple[float, float] | None = (BETA_MIN, BETA_MAX),
    on_iteration: Callable[[int, Any, float], None] | None = None,
) -> CEResult:
    """Find a CE proposal for the ego's failures, then estimate its outcome rates.

    Parameters
    ----------
    run_episodes : callable ``(betas (n,)) -> (criticality (n,), outcome (n,)[, reward (n,)])``
        Runs one episode per β (the simulator with the ego policy, see
        :func:`~isgmt_train.evaluation.rollout.episode_runner`; in tests an analytic
        function). Criticality: larger is closer to the event, events at or above
        ``failure_level``. Outcomes as strings or codes 1/2/3. The third array, the
        episode reward, is needed by ``rule="paper"`` only. It should be deterministic
        given its input or seeded by the caller: this function only controls the β draws.
    p_nat : Density
        Naturalistic density of β (``logpdf``, ``sample``; ``cdf`` under ``bounds``).
    mu0 : float or tuple of float
        Initial mean (β units), e.g. ``p_nat.mean()`` or the previous round's μ. For the
        mixture, one per component, or one around which the components start
        ``σ·linspace(−1, 1, K)`` apart. Clipped into ``bounds``.
    n_per_iter : int, default 1000
        Episodes per CE iteration (≥ 2).
    n_final : int, default 5000
        Episodes from the final proposal for the estimate (``N_s``, ≥ 2).
    seed : int, Generator or None
        Seeds every β draw: same seed and a deterministic ``run_episodes``, same result.
    sigma : float, default 0.5
        Fixed standard deviation of every Gaussian component (β units), > 0.
    rho : float, default 0.1
        Elite fraction: the level is the ρ-quantile of the score from the top (the paper's
        rule: the ⌈ρn⌉ lowest rewards). In (0, 1).
    max_iter : int, default 10
        Iteration cap (0: estimate directly from the initial proposal).
    family : {"gaussian", "mixture"}, default "gaussian"
        Single Gaussian (the paper's) or a Gaussian mixture fitted by weighted EM.
    components : int, default 2
        Mixture components (``family="mixture"`` only).
    alpha : float, default 0.1
        Weight of the defensive ``p_nat`` component, in [0, 1); every weight ≤ 1/α.
    event : {"failure", "collision", "timeout"}, default "failure"
        Target event: not success (collision or timeout), or one outcome.
    failure_level : float, default 1.0
        Criticality of the event (the simulator's score gives events ≥ 1).
    rule : {"multilevel", "paper"}, default "multilevel"
        SPEC §4's multilevel rule, or the paper's (lowest-ρ rewards, stop at ``|Δμ| < tol``).
    tol : float, default 0.01
        Step tolerance of the paper's rule (β units).
    weighted_elite : bool, default True
        Weight the elite by ``p_nat/q_t`` (the CE update); False reproduces the authors'
        unweighted update, for ablations only.
    bounds : (float, float) or None, default (-1, 3)
        β range: every component is truncated to it and the means kept inside it.
    on_iteration : callable ``(t, mu, level) -> None``, optional
        Called after each CE iteration (progress bars).

    Returns
    -------
    CEResult

    Raises
    ------
    InputError
        Bad parameters, or ``run_episodes`` returning the wrong shapes, NaN scores, unknown
        outcomes, or no rewards under the paper's rule.
    """
    s = _settings(p_nat, sigma, rho, max_iter, n_per_iter, n_final, family, components, alpha,
                  rule, event, failure_level, tol, weighted_elite, bounds)
    rng = np.random.default_rng(seed)
    mu_init, pi_init = _initial(s, mu0, 1)
    out = _search(run_episodes, p_nat, mu0, s, rng, 1, True, on_iteration)
    props, hist = out["props"], out["history"]
    fitted, proposal = props.density(0)
    mixture = s.family == "mixture"

    def as_mu(row: np.ndarray) -> Any:
        return tuple(float(v) for v in row) if mixture else float(row[0])

    n_adapt = int(out["n_iter"][0]) * s.n_per_iter
    outside = out["outside"]
    lw, codes = out["log_w"][0], out["codes"][0]
    return CEResult(
        mu_path=(as_mu(mu_init[0]), *(as_mu(h["mu"]) for h in hist)),
        weights_path=(tuple(float(v) for v in pi_init[0]), *(tuple(float(v) for v in h["pi"]) for h in hist)),
        sigma=s.sigma,
        fitted=fitted,
        proposal=proposal,
        elite_thresholds=tuple(h["level"] for h in hist),
        at_failure_level=tuple(h["at_level"] for h in hist),
        elite_sizes=tuple(h["elite_size"] for h in hist),
        elite_ess=tuple(h["elite_ess"] for h in hist),
        mean_se=tuple(tuple(float(v) for v in h["se"]) for h in hist),
        event_fractions=tuple(h["event_fraction"] for h in hist),
        stop_reason=str(out["stop"][0]),
        n_adaptation=n_adapt,
        estimate=estimate(codes, lw, n_adaptation=n_adapt,
                          covered_mass=1.0 - outside if 0.0 <= outside < 1.0 else 1.0),
        settings=s.to_dict(),
        bounds=s.bounds,
        p_nat_mass_outside=outside,
        betas=out["betas"][0],
        outcomes=codes,
        log_w=lw,
    )


# ---------------------------------------------------------------------------------------
# Many searches at once (studies on analytic toys)


@dataclass(frozen=True, eq=False)
class CEStudy:
    """R independent CE searches and their final estimates, one entry per repetition.

    Attributes
    ----------
    mu : ndarray of shape (R, K)
        Final means of the family part (β units); K = 1 for the Gaussian.
    weights : ndarray of shape (R, K)
        Final component weights (0: the component was dropped).
    n_iter : ndarray of int, shape (R,)
    stop_reason : ndarray of str, shape (R,)
    reached_level : ndarray of bool, shape (R,)
        The level reached the failure level at some iteration.
    p, se, sd : dict of str to ndarray of shape (R,)
        Per ``"event"`` (the search's target) and per outcome (``"success"``,
        ``"collision"``, ``"timeout"``): the unbiased IS estimate ``mean(w·1)``, its
        standard error and the per-episode standard deviation of ``w·1`` (the paper's "±").
    n_final : int
    n_adaptation : ndarray of int, shape (R,)
        CE episodes of each repetition.
    settings : dict
    """

    mu: np.ndarray
    weights: np.ndarray
    n_iter: np.ndarray
    stop_reason: np.ndarray
    reached_level: np.ndarray
    p: dict[str, np.ndarray]
    se: dict[str, np.ndarray]
    sd: dict[str, np.ndarray]
    n_final: int
    n_adaptation: np.ndarray
    settings: dict[str, Any]

    @property
    def n_total(self) -> np.ndarray:
        """Episodes of each repetition, CE iterations included, shape (R,)."""
        return self.n_adaptation + self.n_final


def repeat_cross_entropy_search(
    run_episodes: RunEpisodes,
    p_nat: Any,
    mu0: float | tuple[float, ...],
    *,
    repetitions: int,
    n_per_iter: int = 1000,
    n_final: int = 5000,
    seed: Any = None,
    sigma: float = 0.5,
    rho: float = 0.1,
    max_iter: int = 10,
    family: str = "gaussian",
    components: int = 2,
    alpha: float = 0.1,
    event: str = "failure",
    failure_level: float = 1.0,
    rule: str = "multilevel",
    tol: float = 0.01,
    weighted_elite: bool = True,
    bounds: tuple[float, float] | None = (BETA_MIN, BETA_MAX),
) -> CEStudy:
    """``repetitions`` independent :func:`cross_entropy_search` runs, stepped together.

    The same algorithm, with every array one row per repetition, so that studies of
    bias and coverage over hundreds of repetitions take seconds on an analytic toy.

    Parameters
    ----------
    run_episodes : callable ``(betas (A, n)) -> (criticality (A, n), outcome (A, n)[, reward])``
        Elementwise in the β's: row a holds the episodes of one still-running repetition.
    repetitions : int
        R ≥ 1.
    p_nat, mu0, n_per_iter, n_final, seed, sigma, rho, max_iter, family, components, alpha,
    event, failure_level, rule, tol, weighted_elite, bounds
        As in :func:`cross_entropy_search`.

    Returns
    -------
    CEStudy
    """
    R = check_int("repetitions", repetitions, 1)
    s = _settings(p_nat, sigma, rho, max_iter, n_per_iter, n_final, family, components, alpha,
                  rule, event, failure_level, tol, weighted_elite, bounds)
    out = _search(run_episodes, p_nat, mu0, s, np.random.default_rng(seed), R, False)
    codes, lw = out["codes"], out["log_w"]
    if not np.isfinite(lw).any(axis=1).all():
        raise InputError("a repetition has every final weight 0: p_nat has no mass at its samples")
    w = np.exp(lw)
    ind = {"event": _is_event(codes, s.event),
           "success": codes == SUCCESS, "collision": codes == COLLISION, "timeout": codes == TIMEOUT}
    p, se, sd = {}, {}, {}
    for name, m in ind.items():
        terms = w * m
        p[name] = terms.mean(axis=1)
        sd[name] = terms.std(axis=1, ddof=1)
        se[name] = sd[name] / math.sqrt(s.n_final)
    props = out["props"]
    return CEStudy(mu=props.mu.copy(), weights=props.pi.copy(), n_iter=out["n_iter"],
                   stop_reason=out["stop"].astype(str), reached_level=out["reached"], p=p, se=se,
                   sd=sd, n_final=s.n_final, n_adaptation=out["n_iter"] * s.n_per_iter,
                   settings=s.to_dict())
