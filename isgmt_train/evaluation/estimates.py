"""Importance-sampling estimates of the ego's outcome rates under the naturalistic density.

Episodes are run with β drawn from a proposal ``q`` (a CE proposal, a training mixture,
…); each carries the likelihood ratio ``w = p_nat(β) / q(β)``. For an outcome ``A``
(success, collision, timeout) the estimate is the plain, unbiased IS mean

    p̂_A = (1/n) Σ_i w_i · 1[outcome_i = A],     se = std(w · 1[A], ddof=1) / √n,

which is what eq. (5) of the paper computes. Weights are kept in log space until the
last step, scaled by their maximum, so a ratio of two tiny densities never under- or
overflows on the way.

Self-normalised weights (``Σ w f / Σ w``) are *not* used for these rates: for a rare
event the ratio estimator is biased by O(1/n) and its error bar is wrong exactly where
it matters (an authors' defect). :func:`self_normalized_mean` exists separately, for
expectations of bounded quantities (e.g. the mean episode reward) where that trade-off
is acceptable.

Diagnostics reported with every estimate (SPEC §4): standard errors, 90 % / 95 % normal
confidence intervals clipped to ``[0, 1]``, the relative half-width at 90 % (the
NADE/D2RL accuracy criterion ≤ 0.3), the effective sample size ``(Σw)² / Σw²``, the
largest weight's share ``max w / Σw``, the Pareto-k̂ of the weight tail (PSIS), and the
raw (unweighted) rates under the proposal with Wilson 95 % intervals.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from scipy import special, stats

from isgmt_data.errors import InputError
from isgmt_train.sim.outcomes import OUTCOME_CODES, OUTCOMES

__all__ = [
    "ESS_FRACTION_LIMIT",
    "KHAT_LIMIT",
    "OUTCOMES",
    "OUTCOME_CODES",
    "ISEstimate",
    "RateEstimate",
    "effective_sample_size",
    "estimate",
    "log_weights",
    "log_weights_per_vehicle",
    "max_weight_share",
    "outcome_codes",
    "pareto_khat",
    "self_normalized_mean",
    "summarize_over_seeds",
    "wilson_interval",
]


#: Pareto k̂ above which an interval is not to be trusted (PSIS).
KHAT_LIMIT = 0.7
#: ESS / n below which no interval of the sample is to be trusted.
ESS_FRACTION_LIMIT = 0.01

_Z90 = float(special.ndtri(0.95))  # two-sided 90 %: 1.6449
_Z95 = float(special.ndtri(0.975))  # two-sided 95 %: 1.9600


# ---------------------------------------------------------------------------------------
# Likelihood ratios


def _betas_1d(beta: Any, name: str = "beta") -> np.ndarray:
    try:
        b = np.asarray(beta, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be an array of numbers") from None
    if b.ndim != 1:
        raise InputError(f"{name} must be 1-D (n_episodes,), got shape {b.shape}")
    if b.size == 0:
        raise InputError(f"{name} is empty: need at least one episode")
    if not np.isfinite(b).all():
        bad = int(np.flatnonzero(~np.isfinite(b))[0])
        raise InputError(f"{name} has a non-finite value at index {bad}: {b[bad]}")
    return b


def _ratio(b: np.ndarray, p_nat: Any, q: Any) -> np.ndarray:
    lp = np.asarray(p_nat.logpdf(b), dtype=np.float64)
    lq = np.asarray(q.logpdf(b), dtype=np.float64)
    if lp.shape != b.shape or lq.shape != b.shape:
        raise InputError(
            f"logpdf returned shapes {lp.shape} / {lq.shape} for {b.shape[0]} values of beta"
        )
    impossible = ~(lq > -np.inf)
    if impossible.any():
        i = int(np.flatnonzero(impossible)[0])
        raise InputError(
            f"beta[{i}] = {b[i]} has zero density under the proposal {_name(q)}, so it cannot "
            f"have been drawn from it; pass the density the episodes were sampled from"
        )
    if np.isnan(lp).any():
        raise InputError(f"p_nat {_name(p_nat)} returned NaN log densities")
    # p_nat = 0 (outside its support) gives log w = -inf, i.e. weight 0: that is correct.
    return lp - lq


def _name(d: Any) -> str:
    return str(getattr(d, "spec", type(d).__name__))


def log_weights(beta: Any, p_nat: Any, q: Any) -> np.ndarray:
    """Log likelihood ratios ``log p_nat(β) − log q(β)`` of scenario-level β draws.

    Parameters
    ----------
    beta : array-like of shape (n_episodes,)
        The β of each episode (dimensionless), drawn from ``q``.
    p_nat : Density
        Naturalistic density of β (anything with ``logpdf``: KDE or closed form).
    q : Density
        The density the βs were drawn from (proposal or training distribution).

    Returns
    -------
    ndarray of shape (n_episodes,)
        ``log w``; ``-inf`` where ``p_nat`` is 0 (weight 0).

    Raises
    ------
    InputError
        Empty or non-finite β, or a β where ``q`` has zero density (it cannot have been
        drawn from ``q``).
    """
    return _ratio(_betas_1d(beta), p_nat, q)


def log_weights_per_vehicle(betas: Any, appeared: Any, p_nat: Any, q: Any) -> np.ndarray:
    """Log likelihood ratio of per-vehicle β draws: the sum over the vehicles that appeared.

    In the per-vehicle mode (SPEC §4) each spawned vehicle draws its own β i.i.d. from
    ``q``, so an episode's ratio is the product of the vehicles' ratios. Only vehicles
    that actually appeared enter it: an empty slot drew nothing, so it contributes
    nothing (the authors' code let empty slots' placeholder β = 0 into the product).

    Parameters
    ----------
    betas : array-like of shape (n_episodes, n_slots)
        β per vehicle slot (dimensionless). Entries of absent slots are ignored (they may
        hold anything, NaN included).
    appeared : array-like of bool, shape (n_episodes, n_slots)
        True where the slot's vehicle was spawned in the episode.
    p_nat, q : Density
        Naturalistic and sampling densities (``logpdf``).

    Returns
    -------
    ndarray of shape (n_episodes,)
        ``Σ_{appeared} (log p_nat(β) − log q(β))``; 0 for an episode with no vehicle.

    Raises
    ------
    InputError
        Shape mismatch, empty input, a non-finite β in a slot that appeared, or a β with
        zero proposal density.
    """
    b = np.asarray(betas, dtype=np.float64)
    m = np.asarray(appeared)
    if b.ndim != 2 or b.shape[0] == 0:
        raise InputError(f"betas must have shape (n_episodes >= 1, n_slots), got {b.shape}")
    if m.shape != b.shape:
        raise InputError(f"appeared has shape {m.shape}, betas {b.shape}: they must match")
    if m.dtype != np.bool_:
        if not np.isin(m, (0, 1)).all():
            raise InputError("appeared must be a boolean mask (True where a vehicle spawned)")
        m = m.astype(bool)
    out = np.zeros(b.size)
    flat = m.ravel()
    if flat.any():
        present = b.ravel()[flat]
        if not np.isfinite(present).all():
            raise InputError("betas has a non-finite value in a slot marked as appeared")
        out[flat] = _ratio(present, p_nat, q)
    # Absent slots hold exactly 0, so the row sum is the sum over present vehicles.
    return out.reshape(b.shape).sum(axis=1)


# ---------------------------------------------------------------------------------------
# Weight diagnostics


def _log_w_1d(log_w: Any) -> np.ndarray:
    try:
        lw = np.asarray(log_w, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("log_w must be an array of numbers") from None
    if lw.ndim != 1:
        raise InputError(f"log_w must be 1-D (n_episodes,), got shape {lw.shape}")
    if lw.size == 0:
        raise InputError("log_w is empty: need at least one episode")
    if np.isnan(lw).any() or (lw == np.inf).any():
        bad = int(np.flatnonzero(np.isnan(lw) | (lw == np.inf))[0])
        raise InputError(f"log_w[{bad}] = {lw[bad]}: log weights must be finite or -inf")
    if not (lw > -np.inf).any():
        raise InputError("every weight is 0 (log_w = -inf): p_nat has no mass at any sample")
    return lw


def effective_sample_size(log_w: Any) -> float:
    """Kish effective sample size ``(Σw)² / Σw²`` of importance weights.

    Parameters
    ----------
    log_w : array-like of shape (n,)
        Log weights (finite or ``-inf``).

    Returns
    -------
    float
        In ``[1, n]``; ``n`` for equal weights.
    """
    lw = _log_w_1d(log_w)
    return float(np.exp(2.0 * special.logsumexp(lw) - special.logsumexp(2.0 * lw)))


def max_weight_share(log_w: Any) -> float:
    """Share of the largest weight in the total, ``max w / Σw``.

    Parameters
    ----------
    log_w : array-like of shape (n,)

    Returns
    -------
    float
        In ``[1/n, 1]``; near 1 means one episode carries the whole estimate.
    """
    lw = _log_w_1d(log_w)
    return float(np.exp(lw.max() - special.logsumexp(lw)))


def _gpd_shape(x: np.ndarray) -> float:
    """Shape ξ of a generalised Pareto fitted to sorted exceedances ``x`` (ascending, > 0).

    Zhang & Stephens (2009, Technometrics 51:316) empirical-Bayes estimate: the profile
    likelihood of ``θ = −ξ/σ`` is averaged over a quasi-grid of θ values, then ξ is the
    profile maximiser at the posterior mean θ, and finally shrunk toward 0.5 with the
    weak prior of Vehtari et al. (PSIS, weight 10 pseudo-observations), as PSIS does.
    """
    n = x.size
    m = 30 + int(math.sqrt(n))
    j = np.arange(1, m + 1, dtype=np.float64)
    first_quartile = x[max(int(n / 4 + 0.5) - 1, 0)]
    theta = 1.0 / x[-1] + (1.0 - np.sqrt(m / (j - 0.5))) / (3.0 * first_quartile)
    xi = np.log1p(-theta[:, None] * x[None, :]).mean(axis=1)
    # Profile log-likelihood of each θ (σ = −ξ/θ).
    ll = n * (np.log(-theta / xi) - xi - 1.0)
    post = np.exp(ll - special.logsumexp(ll))
    keep = post >= 10 * np.finfo(float).eps
    post = post[keep] / post[keep].sum()
    theta_hat = float(post @ theta[keep])
    xi_hat = float(np.log1p(-theta_hat * x).mean())
    return (n * xi_hat + 10 * 0.5) / (n + 10)


def pareto_khat(log_w: Any) -> float:
    """Pareto-k̂ of the right tail of importance weights (PSIS diagnostic).

    A generalised Pareto distribution is fitted to the exceedances of the largest
    ``M = ⌈min(n/5, 3√n)⌉`` weights over the next one (Vehtari, Simpson, Gelman, Yao &
    Gabry, "Pareto smoothed importance sampling"). Reading: k̂ < 0.5 the weights have a
    finite variance and the normal CI is trustworthy; 0.5–0.7 usable but slow; > 0.7 the
    estimate is unreliable (the variance is infinite or nearly so).

    Parameters
    ----------
    log_w : array-like of shape (n,)
        Log weights.

    Returns
    -------
    float
        k̂; ``nan`` when the tail has fewer than 5 distinct weights (n < 25, or ties);
        ``-inf`` when the top ``M + 1`` weights are all equal (a flat tail, e.g. the
        all-ones weights of ``q = p_nat``).
    """
    lw = _log_w_1d(log_w)
    n = lw.size
    m = int(math.ceil(min(0.2 * n, 3.0 * math.sqrt(n))))
    if m < 5 or m >= n:
        return math.nan
    order = np.sort(lw - lw.max())
    # Weights below float's smallest normal count as 0: the threshold never goes lower.
    cutoff = max(float(order[-m - 1]), math.log(np.finfo(float).tiny))
    tail = order[order > cutoff]
    if tail.size == 0:
        return -math.inf  # the top M+1 weights are equal: a flat, bounded tail
    if tail.size < 5:
        return math.nan  # ties leave too few distinct tail weights to fit
    return _gpd_shape(np.exp(tail) - math.exp(cutoff))


def wilson_interval(k: Any, n: Any, z: float = _Z95) -> tuple[np.ndarray, np.ndarray]:
    """Wilson score interval of a binomial proportion ``k/n``.

    Parameters
    ----------
    k : int or array-like of int
        Successes, ``0 ≤ k ≤ n``.
    n : int or array-like of int
        Trials, ``n ≥ 1``.
    z : float, default 1.96
        Normal quantile (1.96 for 95 %).

    Returns
    -------
    (lo, hi) : ndarrays broadcast from ``k`` and ``n``
        Bounds in ``[0, 1]``.
    """
    k = np.asarray(k, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    if np.any(n < 1) or np.any(k < 0) or np.any(k > n):
        raise InputError(f"wilson_interval needs 0 <= k <= n and n >= 1, got k={k}, n={n}")
    p = k / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * np.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    # The bounds are exactly 0 at k = 0 and 1 at k = n; rounding would leave ~1e-20.
    lo = np.where(k == 0, 0.0, np.clip(centre - half, 0.0, 1.0))
    hi = np.where(k == n, 1.0, np.clip(centre + half, 0.0, 1.0))
    return lo, hi


# ---------------------------------------------------------------------------------------
# Outcomes


def outcome_codes(outcomes: Any) -> np.ndarray:
    """Outcome codes (1 success, 2 collision, 3 timeout) from strings or integer codes.

    Parameters
    ----------
    outcomes : array-like of shape (n,)
        ``"success"`` / ``"collision"`` / ``"timeout"`` (case-insensitive), or the codes
        1 / 2 / 3 of the simulator.

    Returns
    -------
    ndarray of int8, shape (n,)

    Raises
    ------
    InputError
        Any other value (including 0, "running": an unfinished episode has no outcome).
    """
    arr = np.asarray(outcomes)
    if arr.ndim != 1:
        raise InputError(f"outcomes must be 1-D (n_episodes,), got shape {arr.shape}")
    if arr.size == 0:
        raise InputError("outcomes is empty: need at least one episode")
    if arr.dtype.kind in "iu":
        codes = arr.astype(np.int64)
        bad = ~np.isin(codes, (1, 2, 3))
    elif arr.dtype.kind in "USO":
        names = np.char.lower(arr.astype(str))
        codes = np.zeros(arr.size, np.int64)
        for name, c in OUTCOME_CODES.items():  # three names, not a per-episode loop
            codes[names == name] = c
        bad = codes == 0
    else:
        raise InputError(
            f"outcomes must be strings {OUTCOMES} or integer codes 1/2/3, got dtype {arr.dtype}"
        )
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        bad_value = arr[i].item() if isinstance(arr[i], np.generic) else arr[i]  # object arrays hold str
        raise InputError(
            f"unknown outcome {bad_value!r} at episode {i}; expected one of {OUTCOMES} "
            f"or the codes 1/2/3 (0 = still running is not an outcome)"
        )
    return codes.astype(np.int8)


# ---------------------------------------------------------------------------------------
# The estimate


def _json_float(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


@dataclass(frozen=True)
class RateEstimate:
    """IS estimate of one outcome's naturalistic rate, with its uncertainty.

    Attributes
    ----------
    p : float
        Unbiased IS estimate ``mean(w · 1[outcome])``. Not clipped: with unnormalised
        weights it can exceed 1 by chance; the intervals are clipped.
    se : float
        Standard error ``std(w · 1, ddof=1) / √n``.
    sd : float
        Per-episode standard deviation ``std(w · 1, ddof=1)`` of the weighted indicator:
        the paper's "±" (for ``w = 1`` the Bernoulli ``√(p(1−p))``), not an uncertainty of
        ``p``.
    ci90, ci95 : (float, float)
        Normal intervals ``p ± z·se`` clipped to ``[0, 1]``.
    rel_half_width90 : float
        ``z₀.₉₅ · se / p`` (inf when ``p = 0``); ≤ 0.3 is the usual accuracy target.
    raw : float
        Unweighted fraction of episodes with this outcome under the proposal.
    raw_ci95 : (float, float)
        Wilson 95 % interval of ``raw``.
    n_events : int
        Episodes with this outcome.
    pareto_k : float
        Pareto-k̂ of the tail of ``w · 1[outcome]`` (the weights that actually enter this
        rate; nan with no events or too few). A proposal aimed at failures can give a
        good k̂ here and a bad one for the weights as a whole.
    """

    p: float
    se: float
    sd: float
    ci90: tuple[float, float]
    ci95: tuple[float, float]
    rel_half_width90: float
    raw: float
    raw_ci95: tuple[float, float]
    n_events: int
    pareto_k: float

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict; non-finite numbers become ``None``."""
        d = asdict(self)
        for key in ("p", "se", "sd", "rel_half_width90", "raw", "pareto_k"):
            d[key] = _json_float(d[key])
        for key in ("ci90", "ci95", "raw_ci95"):
            d[key] = [_json_float(v) for v in d[key]]
        d["n_events"] = int(d["n_events"])
        return d


@dataclass(frozen=True)
class ISEstimate:
    """Naturalistic outcome rates of an ego policy from importance-weighted episodes.

    Attributes
    ----------
    success, collision, timeout : RateEstimate
        One per outcome (see :class:`RateEstimate`), each the direct ``mean(w · 1[A])``.
    success_complement : RateEstimate
        ``covered_mass − p̂_collision − p̂_timeout`` with ``se = std(w · 1[not success]) /
        √n``: also unbiased (``E_q[w] = covered_mass``), and far more precise when the
        proposal sits on the failures (CE), because the heavy weights of the success
        region never enter it. Its raw fields are those of ``success``. Prefer it for
        reports of CE evaluations; compare both (they agree within their errors).
    ess : float
        Effective sample size ``(Σw)² / Σw²`` of the final episodes.
    max_weight_share : float
        ``max w / Σw``.
    pareto_k : float
        PSIS Pareto-k̂ of the weight tail (nan if too few episodes; -inf for a bounded,
        flat tail). < 0.5 good, > 0.7 unreliable.
    mean_weight : float
        ``mean(w)``; its expectation is 1 when ``q`` covers ``p_nat``'s support, so a value
        far from 1 flags a proposal that misses mass (or p_nat mass outside the β range).
    n_episodes : int
        Episodes behind the estimate (the final sample).
    n_episodes_total : int
        ``n_episodes`` plus the CE adaptation episodes spent finding the proposal: the
        cost to compare against naive Monte Carlo.

    The reported rates are ``success_complement`` (SR), ``collision`` (CR) and ``timeout``
    (TR); :meth:`warnings` says when their intervals are not to be trusted.
    """

    success: RateEstimate
    collision: RateEstimate
    timeout: RateEstimate
    success_complement: RateEstimate
    ess: float
    max_weight_share: float
    pareto_k: float
    mean_weight: float
    n_episodes: int
    n_episodes_total: int

    def rate(self, outcome: str) -> RateEstimate:
        """The :class:`RateEstimate` of ``outcome`` ("success", "collision", "timeout")."""
        if outcome not in OUTCOMES:
            raise InputError(f"unknown outcome {outcome!r}; expected one of {OUTCOMES}")
        return getattr(self, outcome)

    def warnings(self) -> list[str]:
        """Why the intervals of the reported rates are not to be trusted (empty: no reason).

        A reported rate (SR as the complement, CR, TR) whose weights ``w · 1[outcome]``
        have a Pareto k̂ above :data:`KHAT_LIMIT` (0.7): their variance is infinite or
        nearly so, and the normal interval is too narrow. And the whole sample when
        ``ESS / n`` is below :data:`ESS_FRACTION_LIMIT` (0.01): a few episodes decide it.
        """
        out = []
        for label, r in (("SR (complement)", self.success_complement), ("CR", self.collision),
                         ("TR", self.timeout)):
            if r.pareto_k > KHAT_LIMIT:
                out.append(f"{label}: Pareto k̂ = {r.pareto_k:.2f} > {KHAT_LIMIT}: its interval "
                           "is not to be trusted")
        if self.ess < ESS_FRACTION_LIMIT * self.n_episodes:
            out.append(f"ESS {self.ess:.1f} of {self.n_episodes} episodes (< {ESS_FRACTION_LIMIT:.0%}): "
                       "a few episodes decide every estimate; the intervals are not to be trusted")
        return out

    @property
    def failure(self) -> float:
        """IS estimate of the collision rate (the paper's failure metric φ̂)."""
        return self.collision.p

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (nested per outcome); non-finite numbers become ``None``.

        The ``notes`` entry states how the intervals were formed, so a reader of
        ``report.json`` need not look it up.
        """
        return {
            **{name: getattr(self, name).to_dict() for name in OUTCOMES},
            "success_complement": self.success_complement.to_dict(),
            "ess": _json_float(self.ess),
            "max_weight_share": _json_float(self.max_weight_share),
            "pareto_k": _json_float(self.pareto_k),
            "mean_weight": _json_float(self.mean_weight),
            "n_episodes": int(self.n_episodes),
            "n_episodes_total": int(self.n_episodes_total),
            "warnings": self.warnings(),
            "trustworthy": not self.warnings(),
            "notes": (
                "p: unbiased importance-sampling mean of w*1[outcome], w = p_nat/q (not "
                "self-normalised); se = std(w*1, ddof=1)/sqrt(n); sd = std(w*1, ddof=1), the "
                "per-episode spread the paper's tables show as '±'; ci90/ci95 = p -+ z*se "
                "clipped to [0, 1]; success_complement = covered_mass - p_collision - "
                "p_timeout, the reported success rate SR: unbiased too, and precise under "
                "failure-seeking proposals, where the direct success estimate carries the "
                "heavy weights of the success region; it differs from the direct one by "
                "sampling error (and by p_nat mass outside the proposal's reach); raw = "
                "unweighted rate under the proposal with a Wilson "
                "95% interval; n_episodes_total includes cross-entropy adaptation episodes"
            ),
        }


def estimate(
    outcomes: Any, log_w: Any, n_adaptation: int = 0, covered_mass: float = 1.0
) -> ISEstimate:
    """IS estimates of the success, collision and timeout rates under ``p_nat``.

    Parameters
    ----------
    outcomes : array-like of shape (n_episodes,)
        Outcome per episode: strings ``"success"``/``"collision"``/``"timeout"`` or the
        simulator's codes 1/2/3.
    log_w : array-like of shape (n_episodes,)
        ``log p_nat(β) − log q(β)`` per episode (:func:`log_weights`); all zeros for
        episodes drawn from ``p_nat`` itself (plain Monte Carlo).
    n_adaptation : int, default 0
        Episodes spent before these ones to find the proposal (CE iterations); only added
        to ``n_episodes_total``.
    covered_mass : float, default 1
        ``P_nat(β in the support of q)``; only used by ``success_complement``
        (``covered_mass − p̂_collision − p̂_timeout``). 1 when ``q`` covers ``p_nat``.

    Returns
    -------
    ISEstimate

    Raises
    ------
    InputError
        Empty, mismatched or fewer than 2 episodes, NaN / +inf log weights, all weights
        zero, unknown outcomes, negative ``n_adaptation``, ``covered_mass`` ∉ (0, 1].
    """
    codes = outcome_codes(outcomes)
    lw = _log_w_1d(log_w)
    if lw.shape != codes.shape:
        raise InputError(f"outcomes has {codes.size} episodes but log_w has {lw.size}")
    n = codes.size
    if n < 2:
        raise InputError("need at least 2 episodes for a standard error")
    if isinstance(n_adaptation, bool) or not isinstance(n_adaptation, (int, np.integer)):
        raise InputError(f"n_adaptation must be an integer >= 0, got {n_adaptation!r}")
    if n_adaptation < 0:
        raise InputError(f"n_adaptation must be >= 0, got {n_adaptation}")
    try:
        covered = float(covered_mass)
    except (TypeError, ValueError):
        raise InputError(f"covered_mass must be a number in (0, 1], got {covered_mass!r}") from None
    if not 0.0 < covered <= 1.0:
        raise InputError(f"covered_mass must lie in (0, 1], got {covered_mass!r}")

    # Work with w / e^c (c = max log w) and scale back at the end: no overflow on the way.
    c = float(lw.max())
    ws = np.exp(lw - c)
    scale = math.exp(c) if c < 709 else math.inf
    # Rows: success, collision, timeout, and "not success" (for the complement estimate).
    ind = codes[None, :] == np.array([1, 2, 3], np.int8)[:, None]
    ind = np.vstack([ind, ~ind[0]])
    terms = ws[None, :] * ind
    p = terms.mean(axis=1) * scale
    se = terms.std(axis=1, ddof=1) / math.sqrt(n) * scale
    counts = ind.sum(axis=1)
    w_lo, w_hi = wilson_interval(counts, n)
    with np.errstate(divide="ignore"):
        log_ind = np.log(ind)

    def rate(pj: float, sj: float, j: int) -> RateEstimate:
        rel = _Z90 * sj / pj if pj > 0 else math.inf
        lwj = lw + log_ind[j]
        return RateEstimate(
            p=pj,
            se=sj,
            sd=sj * math.sqrt(n),
            ci90=_clip01(pj - _Z90 * sj, pj + _Z90 * sj),
            ci95=_clip01(pj - _Z95 * sj, pj + _Z95 * sj),
            rel_half_width90=float(rel),
            raw=float(counts[j] / n),
            raw_ci95=(float(w_lo[j]), float(w_hi[j])),
            n_events=int(counts[j]),
            pareto_k=pareto_khat(lwj) if (lwj > -np.inf).any() else math.nan,
        )

    rates = {name: rate(float(p[j]), float(se[j]), j) for j, name in enumerate(OUTCOMES)}
    comp = rate(covered - float(p[3]), float(se[3]), 3)
    # The complement's raw fields describe the success episodes themselves.
    comp = replace(
        comp,
        raw=rates["success"].raw,
        raw_ci95=rates["success"].raw_ci95,
        n_events=rates["success"].n_events,
    )
    return ISEstimate(
        **rates,
        success_complement=comp,
        ess=effective_sample_size(lw),
        max_weight_share=max_weight_share(lw),
        pareto_k=pareto_khat(lw),
        mean_weight=float(ws.mean() * scale),
        n_episodes=n,
        n_episodes_total=n + int(n_adaptation),
    )


def _clip01(lo: float, hi: float) -> tuple[float, float]:
    return (min(max(lo, 0.0), 1.0), min(max(hi, 0.0), 1.0))


# ---------------------------------------------------------------------------------------
# Across seeds, and the self-normalised mean


def summarize_over_seeds(estimates: Sequence[ISEstimate]) -> dict[str, Any]:
    """Mean ± standard deviation across seeds of each rate (for the experiment tables).

    Parameters
    ----------
    estimates : sequence of ISEstimate
        One per seed (independent training + evaluation runs).

    Returns
    -------
    dict
        Per outcome (and ``success_complement``) ``{"mean", "std", "sem", "ci90_of_mean", "values",
        "mean_se_within", "mean_sd_within", "raw_mean"}``: the mean and
        sample std (ddof=1; 0 for one seed) across seeds of the IS estimates ``p``, the
        standard error of that mean (``std/√n_seeds``), its Student-t 90 % interval (None
        for one seed), the per-seed values, the
        average within-run standard error and the average per-episode "±" (``sd``). Also ``n_seeds``, the mean ESS, the summed
        episode counts and ``spread``, a sentence saying what the ± is.

    Raises
    ------
    InputError
        An empty sequence or an element that is not an ISEstimate.
    """
    ests = list(estimates)
    if not ests:
        raise InputError("summarize_over_seeds needs at least one ISEstimate")
    for i, e in enumerate(ests):
        if not isinstance(e, ISEstimate):
            raise InputError(f"element {i} is a {type(e).__name__}, not an ISEstimate")
    k = len(ests)
    out: dict[str, Any] = {"n_seeds": k}
    for name in (*OUTCOMES, "success_complement"):
        vals = np.array([getattr(e, name).p for e in ests])
        ses = np.array([getattr(e, name).se for e in ests])
        sds = np.array([getattr(e, name).sd for e in ests])
        raws = np.array([getattr(e, name).raw for e in ests])
        std = float(vals.std(ddof=1)) if k > 1 else 0.0
        sem = std / math.sqrt(k)
        t90 = float(stats.t.ppf(0.95, k - 1)) if k > 1 else math.nan
        out[name] = {
            "mean": float(vals.mean()),
            "std": std,
            "sem": sem,
            "ci90_of_mean": [float(vals.mean() - t90 * sem), float(vals.mean() + t90 * sem)]
            if k > 1 else None,
            "values": [float(v) for v in vals],
            "mean_se_within": float(ses.mean()),
            "mean_sd_within": float(sds.mean()),
            "raw_mean": float(raws.mean()),
        }
    out["ess_mean"] = float(np.mean([e.ess for e in ests]))
    out["n_episodes"] = int(sum(e.n_episodes for e in ests))
    out["n_episodes_total"] = int(sum(e.n_episodes_total for e in ests))
    out["spread"] = (
        "mean ± std across seeds (ddof=1) of the per-seed IS estimates; not the "
        "per-episode Bernoulli sqrt(p(1-p)) that the paper's tables report (that one is "
        "mean_sd_within); sem = std/sqrt(n_seeds) is the uncertainty of the mean"
    )
    return out


def self_normalized_mean(values: Any, log_w: Any) -> tuple[float, float]:
    """Self-normalised IS mean ``Σ w f / Σ w`` of a bounded per-episode quantity.

    Use it for expectations of bounded quantities (mean episode reward, mean episode
    length) where weights known only up to a constant are fine and the O(1/n) bias is
    small. Never use it for rare-event probabilities: the rates in :func:`estimate` are
    the unbiased ``mean(w · 1)``.

    Parameters
    ----------
    values : array-like of shape (n,)
        Finite per-episode values ``f`` (their unit).
    log_w : array-like of shape (n,)
        Log weights (any additive constant cancels).

    Returns
    -------
    (mean, se) : (float, float)
        The ratio estimate and its delta-method standard error
        ``√(Σ w²(f − mean)²) / Σ w``.
    """
    f = np.asarray(values, dtype=np.float64)
    lw = _log_w_1d(log_w)
    if f.shape != lw.shape:
        raise InputError(f"values has shape {f.shape}, log_w {lw.shape}: they must match")
    if not np.isfinite(f).all():
        raise InputError("values must be finite")
    w = np.exp(lw - lw.max())
    total = w.sum()
    mean = float(w @ f / total)
    se = float(math.sqrt(float((w * w) @ ((f - mean) ** 2))) / total)
    return mean, se
