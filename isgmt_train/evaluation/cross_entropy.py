"""Cross-entropy search for an importance-sampling proposal of β, then the final estimate.

SPEC §4 / paper §"Evaluating the Ego Policy": the proposal is ``N(μ, σ²)`` with σ fixed
(0.5); each iteration runs ``n_per_iter`` episodes (1000), takes the elite = the lowest
``elite_frac`` (10 %) episode rewards, and moves μ to the elite mean; it stops when
``|Δμ| < tol`` (0.01) or after ``max_iter`` (10) iterations. Then ``n_final`` (5000)
episodes from the last proposal give the :class:`~isgmt_train.evaluation.estimates.
ISEstimate`, whose ``n_episodes_total`` counts the adaptation episodes too.

Two departures from the authors' code, both standard CE-IS practice (Rubinstein &
Kroese; OpenTURNS, TUM ERA):

- The elite mean is **weighted by the likelihood ratio** ``p_nat/q_k``. The CE update
  minimises the cross-entropy to the *naturalistic* distribution conditioned on the
  elite event, ``argmin_μ KL(p_nat(·|elite) ‖ N(μ, σ²))``, whose sample version is the
  weighted mean. The unweighted mean (``weighted_elite=False``, kept for ablations)
  targets ``q_k(·|elite)`` instead and drifts further into the tail each iteration.
- Optional ``failure_level``: the multilevel-CE cap. Once at least ``elite_frac · n``
  episodes have a reward ≤ that level (i.e. the failure event itself is no longer
  rare under ``q_k``), the elite is *all* of them, so μ converges to the naturalistic
  mean of the failure region instead of drifting on. ``None`` (default) is SPEC's rule.

With ``bounds`` (default the β support ``(-1, 3)``) the proposal is the normal truncated
to the bounds (exact density in the weights) and μ is kept inside them: the simulator's
social policy is only defined there. The estimate then refers to the β range; the mass of
``p_nat`` outside it (0 for a KDE on that support) is reported as
``CEResult.p_nat_mass_outside``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from isgmt_data._validate import check_finite, check_int
from isgmt_data.behaviour import BETA_MAX, BETA_MIN
from isgmt_data.density.distributions import Normal, TruncNormal
from isgmt_data.errors import InputError
from isgmt_train.evaluation.estimates import (
    ISEstimate,
    estimate,
    log_weights,
    outcome_codes,
)

__all__ = ["CEResult", "cross_entropy_search", "elite_mean", "make_proposal"]

RunEpisodes = Callable[[np.ndarray], tuple[Any, Any]]


def make_proposal(mu: float, sigma: float, bounds: tuple[float, float] | None = None) -> Any:
    """The CE proposal density: ``N(mu, sigma²)``, truncated to ``bounds`` if given.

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


def elite_mean(
    betas: Any,
    reward: Any,
    log_w: Any,
    elite_frac: float = 0.1,
    failure_level: float | None = None,
    weighted: bool = True,
) -> tuple[float, float, np.ndarray]:
    """One CE update: the (likelihood-ratio-weighted) mean β of the lowest-reward episodes.

    Parameters
    ----------
    betas : array-like of shape (n,)
        β of each episode (drawn from the current proposal ``q_k``).
    reward : array-like of shape (n,)
        Episode reward of the ego (lower = worse).
    log_w : array-like of shape (n,)
        ``log p_nat(β) − log q_k(β)``.
    elite_frac : float, default 0.1
        The elite is the ``⌈elite_frac · n⌉`` lowest rewards (ties broken by draw order,
        which is random).
    failure_level : float, optional
        If at least that many rewards are ≤ ``failure_level``, the elite is all of them
        (multilevel-CE cap, see the module docstring).
    weighted : bool, default True
        Weight the elite by ``p_nat/q_k`` (the CE update); False: plain mean (the
        authors' code, kept for comparison).

    Returns
    -------
    (mu, threshold, elite) : (float, float, ndarray of int)
        New mean (β units), the elite's largest reward (the level γ_k), elite indices.

    Raises
    ------
    InputError
        Shapes differ, ``elite_frac`` outside (0, 1), or every elite weight is 0 (the
        proposal sits where ``p_nat`` has no mass).
    """
    b = np.asarray(betas, dtype=np.float64)
    r = np.asarray(reward, dtype=np.float64)
    lw = np.asarray(log_w, dtype=np.float64)
    if not (b.ndim == 1 and b.shape == r.shape == lw.shape and b.size > 0):
        raise InputError(
            f"betas, reward and log_w must be 1-D of one length >= 1, got "
            f"{b.shape}, {r.shape}, {lw.shape}"
        )
    if not np.isfinite(r).all():
        raise InputError("episode rewards must be finite")
    if not 0 < elite_frac < 1:
        raise InputError(f"elite_frac must lie in (0, 1), got {elite_frac}")
    n_elite = max(1, math.ceil(elite_frac * b.size))
    order = np.argsort(r, kind="stable")
    elite = order[:n_elite]
    if failure_level is not None:
        failed = np.flatnonzero(r <= failure_level)
        if failed.size >= n_elite:
            elite = failed
    threshold = float(r[elite].max())
    if not weighted:
        return float(b[elite].mean()), threshold, elite
    lwe = lw[elite]
    if not (lwe > -np.inf).any():
        raise InputError(
            "p_nat has zero density at every elite beta: the proposal lies outside the "
            "support of p_nat; start the search (mu0) inside it"
        )
    w = np.exp(lwe - lwe.max())
    return float(w @ b[elite] / w.sum()), threshold, elite


@dataclass(frozen=True, eq=False)
class CEResult:
    """Outcome of :func:`cross_entropy_search`.

    Attributes
    ----------
    mu_path : tuple of float
        ``(μ0, μ1, …, μ_K)``, β units; the last is the final proposal's mean.
    sigma : float
        The fixed proposal scale (β units).
    proposal : Normal or TruncNormal
        The final proposal ``N(μ_K, σ²)`` (truncated to ``bounds`` if given).
    elite_thresholds : tuple of float
        Per CE iteration, the largest elite reward (the level γ_k).
    elite_sizes : tuple of int
        Per CE iteration, the number of elite episodes.
    elite_ess : tuple of float
        Per CE iteration, the effective sample size of the elite weights (1 means one
        episode decided the update).
    converged : bool
        ``|Δμ| < tol`` was reached before ``max_iter``.
    n_adaptation : int
        Episodes spent in CE iterations.
    estimate : ISEstimate
        From the ``n_final`` episodes of the final proposal only (its ``n_episodes_total``
        includes ``n_adaptation``).
    bounds : (float, float) or None
    p_nat_mass_outside : float
        ``P_nat(β ∉ bounds)``: naturalistic mass the proposal cannot reach (0 without
        bounds), so the estimate is of ``P(outcome, β ∈ bounds)``.
    betas, outcomes, log_w : ndarray of shape (n_final,)
        The final episodes (β, outcome code, log weight), for plots and re-analysis.
    """

    mu_path: tuple[float, ...]
    sigma: float
    proposal: Any
    elite_thresholds: tuple[float, ...]
    elite_sizes: tuple[int, ...]
    elite_ess: tuple[float, ...]
    converged: bool
    n_adaptation: int
    estimate: ISEstimate
    bounds: tuple[float, float] | None
    p_nat_mass_outside: float
    betas: np.ndarray = field(repr=False)
    outcomes: np.ndarray = field(repr=False)
    log_w: np.ndarray = field(repr=False)

    @property
    def mu(self) -> float:
        """Mean of the final proposal (β units)."""
        return self.mu_path[-1]

    @property
    def n_iter(self) -> int:
        """CE iterations run."""
        return len(self.elite_thresholds)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able summary (no per-episode arrays)."""
        return {
            "mu_path": [float(m) for m in self.mu_path],
            "mu": float(self.mu),
            "sigma": float(self.sigma),
            "proposal": str(getattr(self.proposal, "spec", self.proposal)),
            "elite_thresholds": [float(t) for t in self.elite_thresholds],
            "elite_sizes": [int(s) for s in self.elite_sizes],
            "elite_ess": [float(s) for s in self.elite_ess],
            "n_iter": self.n_iter,
            "converged": bool(self.converged),
            "n_adaptation": int(self.n_adaptation),
            "bounds": None if self.bounds is None else [float(v) for v in self.bounds],
            "p_nat_mass_outside": float(self.p_nat_mass_outside),
            "estimate": self.estimate.to_dict(),
        }


def _mass_outside(p_nat: Any, bounds: tuple[float, float] | None) -> float:
    """``P_nat(β ∉ bounds)``; nan if ``p_nat`` has no ``cdf``."""
    if bounds is None:
        return 0.0
    if not hasattr(p_nat, "cdf"):
        return math.nan
    c = np.asarray(p_nat.cdf(np.array(bounds)), dtype=np.float64)
    return float(min(max(c[0] + 1.0 - c[1], 0.0), 1.0))


def _run(run_episodes: RunEpisodes, betas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    out = run_episodes(betas)
    if not (isinstance(out, tuple) and len(out) == 2):
        raise InputError("run_episodes must return a tuple (episode_reward, outcome)")
    reward = np.asarray(out[0], dtype=np.float64)
    if reward.shape != betas.shape:
        raise InputError(f"run_episodes returned {reward.shape} rewards for {betas.size} betas")
    if not np.isfinite(reward).all():
        raise InputError("run_episodes returned non-finite episode rewards")
    codes = outcome_codes(out[1])
    if codes.shape != betas.shape:
        raise InputError(f"run_episodes returned {codes.shape} outcomes for {betas.size} betas")
    return reward, codes


def cross_entropy_search(
    run_episodes: RunEpisodes,
    p_nat: Any,
    mu0: float,
    sigma: float = 0.5,
    n_per_iter: int = 1000,
    elite_frac: float = 0.1,
    tol: float = 0.01,
    max_iter: int = 10,
    n_final: int = 5000,
    seed: Any = None,
    bounds: tuple[float, float] | None = (BETA_MIN, BETA_MAX),
    *,
    failure_level: float | None = None,
    weighted_elite: bool = True,
    on_iteration: Callable[[int, float, float], None] | None = None,
) -> CEResult:
    """Find a CE proposal ``N(μ, σ²)`` for the ego's failures, then estimate its rates.

    Parameters
    ----------
    run_episodes : callable ``(betas (n,)) -> (episode_reward (n,), outcome (n,))``
        Runs one episode per β (the simulator with the ego policy; in tests an analytic
        function). Outcomes as strings or codes 1/2/3. It should be deterministic given
        its input or seeded by the caller: this function only controls the β draws.
    p_nat : Density
        Naturalistic density of β (``logpdf``; ``cdf`` for ``p_nat_mass_outside``).
    mu0 : float
        Initial proposal mean (β units), e.g. ``p_nat.mean()`` or the previous
        iteration's μ (Algorithm 1). Clipped into ``bounds``.
    sigma : float, default 0.5
        Fixed proposal standard deviation (β units), > 0.
    n_per_iter : int, default 1000
        Episodes per CE iteration (≥ 2).
    elite_frac : float, default 0.1
        Fraction of lowest-reward episodes forming the elite, in (0, 1).
    tol : float, default 0.01
        Stop when ``|μ_{k+1} − μ_k| < tol`` (β units), ≥ 0.
    max_iter : int, default 10
        At most this many CE iterations (0: estimate directly from ``N(mu0, σ²)``).
    n_final : int, default 5000
        Episodes from the final proposal for the estimate (``N_s``, ≥ 2).
    seed : int, Generator or None
        Seeds every β draw (``numpy.random.default_rng(seed)``): same seed and a
        deterministic ``run_episodes`` give the same result.
    bounds : (float, float) or None, default (-1, 3)
        β range: the proposal is truncated to it and μ kept inside it. None: untruncated.
    failure_level : float, optional
        Multilevel-CE cap on the elite level (see the module docstring); e.g. the reward
        below which an episode is a collision. None: SPEC's lowest-``elite_frac`` rule.
    weighted_elite : bool, default True
        Likelihood-ratio-weighted elite mean (correct CE); False reproduces the authors'
        unweighted update, for ablations only.
    on_iteration : callable ``(k, mu_new, threshold) -> None``, optional
        Called after each CE iteration (progress bars, logging).

    Returns
    -------
    CEResult

    Raises
    ------
    InputError
        Bad parameters (σ ≤ 0, elite_frac ∉ (0, 1), bounds with lo ≥ hi, …), or
        ``run_episodes`` returning the wrong shapes, non-finite rewards or unknown
        outcomes.
    """
    if not hasattr(p_nat, "logpdf"):
        raise InputError(f"p_nat must be a density with logpdf, got {type(p_nat).__name__}")
    sigma = check_finite("sigma", sigma)
    if sigma <= 0:
        raise InputError(f"sigma must be > 0, got {sigma}")
    mu = check_finite("mu0", mu0)
    n_per_iter = check_int("n_per_iter", n_per_iter, 2)
    max_iter = check_int("max_iter", max_iter, 0)
    n_final = check_int("n_final", n_final, 2)
    tol = check_finite("tol", tol)
    if tol < 0:
        raise InputError(f"tol must be >= 0, got {tol}")
    elite_frac = check_finite("elite_frac", elite_frac)
    if not 0 < elite_frac < 1:
        raise InputError(f"elite_frac must lie in (0, 1), got {elite_frac}")
    if failure_level is not None:
        failure_level = check_finite("failure_level", failure_level)
    if bounds is not None:
        if len(bounds) != 2:
            raise InputError(f"bounds must be (lo, hi) or None, got {bounds!r}")
        lo, hi = check_finite("bounds[0]", bounds[0]), check_finite("bounds[1]", bounds[1])
        if not lo < hi:
            raise InputError(f"bounds must have lo < hi, got {bounds!r}")
        bounds = (lo, hi)
        mu = min(max(mu, lo), hi)
    outside = _mass_outside(p_nat, bounds)

    rng = np.random.default_rng(seed)
    path = [mu]
    thresholds: list[float] = []
    sizes: list[int] = []
    elite_ess: list[float] = []
    converged = False
    for k in range(max_iter):
        q = make_proposal(mu, sigma, bounds)
        betas = q.sample(n_per_iter, random_state=rng)
        reward, _ = _run(run_episodes, betas)
        lw = log_weights(betas, p_nat, q)
        new_mu, level, elite = elite_mean(
            betas, reward, lw, elite_frac, failure_level, weighted=weighted_elite
        )
        if bounds is not None:
            new_mu = min(max(new_mu, bounds[0]), bounds[1])
        lwe = lw[elite]
        we = np.exp(lwe - lwe.max()) if weighted_elite else np.ones(elite.size)
        elite_ess.append(float(we.sum() ** 2 / (we @ we)))
        thresholds.append(level)
        sizes.append(int(elite.size))
        step = abs(new_mu - mu)
        mu = new_mu
        path.append(mu)
        if on_iteration is not None:
            on_iteration(k, mu, level)
        if step < tol:
            converged = True
            break

    q = make_proposal(mu, sigma, bounds)
    betas = q.sample(n_final, random_state=rng)
    _, codes = _run(run_episodes, betas)
    lw = log_weights(betas, p_nat, q)
    n_adapt = len(thresholds) * n_per_iter
    return CEResult(
        mu_path=tuple(float(m) for m in path),
        sigma=sigma,
        proposal=q,
        elite_thresholds=tuple(thresholds),
        elite_sizes=tuple(sizes),
        elite_ess=tuple(elite_ess),
        converged=converged,
        n_adaptation=n_adapt,
        estimate=estimate(
            codes,
            lw,
            n_adaptation=n_adapt,
            covered_mass=1.0 - outside if 0.0 <= outside < 1.0 else 1.0,
        ),
        bounds=bounds,
        p_nat_mass_outside=outside,
        betas=betas,
        outcomes=codes,
        log_w=lw,
    )
