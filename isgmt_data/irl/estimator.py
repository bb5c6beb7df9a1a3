"""Batched maximum-entropy IRL estimator of each vehicle's aggressiveness β.

Model (SPEC §3). At decision ``d`` of vehicle ``v = vehicle[d]`` the driver picks
candidate ``k`` among the valid ones with probability::

    p(k | d) ∝ exp(λ · (R1_dk + β_v · R2_dk))

Candidate 0 is the observed choice. Per vehicle, with a weak normal prior
``N(μ0, σ0²)`` on β (``prior=(μ0, σ0)``; ``None`` for none)::

    ℓ_v(β)   = Σ_d [λ(R1_d0 + βR2_d0) − logsumexp_k λ(R1_dk + βR2_dk)] − (β − μ0)² / 2σ0²
    ℓ_v'(β)  = λ Σ_d (R2_d0 − E_p[R2_d]) − (β − μ0) / σ0²
    ℓ_v''(β) = −λ² Σ_d Var_p[R2_d] − 1 / σ0²  ≤ 0

so ℓ_v is concave and its maximiser over ``[β_min, β_max]`` is unique. All vehicles
are solved at once: one safeguarded Newton iteration evaluates the softmax of the whole
flat decision array and reduces per vehicle with :func:`numpy.bincount`; the loop runs
over iterations only, never over vehicles.

On measured tracks (``observation="gaussian"``, chosen by ``"auto"`` when the features'
misses say the tracks are noisy) candidate 0 is not known to be the choice: each
decision's likelihood is ``Σ_k N(r_dk; 0, Σ)·p(k | d)`` over the candidates' misses ``r``
of the observed stretch, with Σ estimated by EM (see :class:`MaxEntBetaEstimator`).

The shared rationality scale λ is, unless given, the maximiser of the profile
(penalised) log-likelihood ``Σ_v max_β ℓ_v(β; λ)`` over ``log λ``, bias-corrected by a
split-panel jackknife over the two halves of each vehicle's decisions (see
:class:`MaxEntBetaEstimator` and ``docs/irl.md``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from isgmt_data.behaviour import BETA_MAX, BETA_MIN
from isgmt_data.errors import InputError
from isgmt_data.irl.types import DecisionFeatures

__all__ = ["MaxEntBetaEstimator", "R2_SPREAD_TOL", "loglik_curves"]

#: Two candidates whose R2 differ by less than this (absolute, reward units) count as
#: equal: below it R2 carries no information about β (rounding noise of the features).
R2_SPREAD_TOL = 1e-9


def _relative_transposed(x: np.ndarray, valid: np.ndarray, fill: float, block: int = 4096) -> np.ndarray:
    """``where(valid, x − x[:, :1], fill)`` of a tall ``(n, k)`` array, transposed to a
    C-contiguous ``(k, n)`` one, computed in cache-sized blocks (≈ 3× faster than whole-
    array temporaries followed by one strided copy)."""
    out = np.empty(x.shape[::-1], dtype=np.float64)
    for a in range(0, x.shape[0], block):
        xb = x[a : a + block]
        out[:, a : a + block] = np.where(valid[a : a + block], xb - xb[:, :1], fill).T
    return out


class _Decisions:
    """Flat decision arrays prepared once for repeated likelihood evaluations.

    R1 and R2 are stored relative to the observed candidate (``R1_dk − R1_d0`` and
    ``c_dk = R2_dk − R2_d0``): a per-decision constant does not change the softmax, and
    then the observed logit is 0, the observed term of the gradient vanishes and
    ``Var_p[R2] = E_p[c²] − E_p[c]²`` is computed from small, already-centred numbers.
    Invalid candidates get ``R1 = -inf`` (zero probability) and ``c = 0`` (so that
    products with zero probabilities stay finite). Shapes are candidate-major,
    ``(n_candidates, n_decisions)``.
    """

    __slots__ = ("r1", "c", "r1_gap", "c_abs", "vehicle", "n_vehicles", "w")

    def __init__(
        self,
        r1: np.ndarray,
        r2: np.ndarray,
        valid: np.ndarray,
        vehicle: np.ndarray,
        n_vehicles: int,
        w: np.ndarray | None = None,
    ):
        # Stored candidate-major, shape (n_candidates, n_decisions): reductions over the
        # few candidates become elementwise operations on long contiguous rows, which is
        # several times faster than numpy's reduce along a short last axis.
        # R1 is also stored relative to the observed candidate: then the observed logit is
        # exactly 0, the normaliser is ≥ 1 (never underflows) and, while no logit can
        # exceed ~600 (checked per block from the two bounds below), the softmax needs
        # no max-shift, saving two of its passes.
        self.r1 = _relative_transposed(r1, valid, -np.inf)
        self.c = _relative_transposed(r2, valid, 0.0)
        self.r1_gap = self.r1.max(axis=0)  # ≥ 0: the largest R1 advantage over candidate 0
        self.c_abs = np.maximum(self.c.max(axis=0), -self.c.min(axis=0))
        self.vehicle = vehicle
        self.n_vehicles = n_vehicles
        # observation weights p(track | k) / max_k p(track | k), candidate-major (K, n),
        # 0 at invalid candidates; None: the observed candidate 0 is the choice, exactly
        self.w = w

    def subset(self, rows: np.ndarray | None = None, *, with_r1: bool = True, with_obs: bool = True) -> _Decisions:
        """The decisions ``rows`` (all when None; ``with_r1=False``: without R1, for
        callers that hold ``λ·R1`` themselves; ``with_obs=False``: without the
        observation weights, i.e. as if candidate 0 were known to be the choice)."""
        out = object.__new__(_Decisions)
        rows = slice(None) if rows is None else rows
        out.r1 = self.r1[:, rows] if with_r1 else None
        out.c = self.c[:, rows]
        out.r1_gap, out.c_abs = self.r1_gap[rows], self.c_abs[rows]
        out.vehicle = self.vehicle[rows]
        out.n_vehicles = self.n_vehicles
        out.w = self.w[:, rows] if (with_obs and self.w is not None) else None
        return out

    def with_weights(self, w: np.ndarray | None) -> _Decisions:
        """The same decisions with other observation weights (K, n) (None: exact choices)."""
        out = self.subset()
        out.w = w
        return out


#: Below this median miss of the nearest candidate [m/s] (the larger of its end-speed and
#: mean-speed misses) the tracks count as exact: a synthetic recording's own drivers miss
#: by the CSV's rounding, a few 1e-4 m/s (the median: a track cut at the image border
#: off its driver's 0.2-s schedule misses by up to 0.35 m/s), tracks measured at 2–5 cm
#: by ≈ 0.02–0.03 m/s. ``observation="auto"`` then takes the nearest candidate as the choice.
EXACT_MISS = 5e-3


def observation_weights(residual: np.ndarray, valid: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Gaussian observation weights of every candidate, candidate-major, shape (K, n).

    ``w_dk = exp(−½ r_dkᵀ Σ⁻¹ r_dk) / max_j exp(−½ r_djᵀ Σ⁻¹ r_dj)`` with ``r`` the
    candidate's miss of the observed stretch (``DecisionFeatures.residual``: end speed,
    mean speed [m/s]) and ``Σ`` the 2 × 2 covariance of the miss of the true candidate
    [m²/s²]; 0 at invalid candidates. Each row's largest weight is 1, so that the
    weighted normaliser of a decision cannot underflow (the common factor cancels from
    every β and λ derivative).
    """
    prec = np.linalg.inv(np.asarray(cov, dtype=np.float64))
    r = np.asarray(residual, dtype=np.float64)
    m = np.einsum("nki,ij,nkj->nk", r, prec, r)
    m = np.where(valid, m, np.inf)
    m -= m.min(axis=1, keepdims=True)
    return np.ascontiguousarray(np.exp(-0.5 * m).T)


#: Decisions per block in :func:`_evaluate`: a block's arrays (≈ 9 × 8192 × 8 B each)
#: stay in the CPU cache across the softmax's passes, which is ≈ 2× faster than passes
#: over the whole flat array.
_BLOCK = 8192


def _blocks(dec: _Decisions, beta: np.ndarray, lam: float, lam_r1: np.ndarray):
    """The outputs of :func:`_decision_stats` (empty, per decision) and its blocks.

    Each block is ``(s, c, z, safe)``: the slice of decisions, their ``c``, the logits
    ``z = λ·R1 + λβ·c`` (a fresh array, free to overwrite) and whether ``exp(z)`` cannot
    overflow (no shift needed, ``z_d0 = 0``).
    """
    n_dec = dec.c.shape[1]
    coef = (lam * beta)[dec.vehicle]

    def gen():
        for a in range(0, n_dec, _BLOCK):  # blocks of decisions, not vehicles
            s = slice(a, a + _BLOCK)
            c = dec.c[:, s]
            z = c * coef[s]
            z += lam_r1[:, s]
            yield s, c, z, float(np.max(lam * dec.r1_gap[s] + np.abs(coef[s]) * dec.c_abs[s])) < 600.0

    return np.empty(n_dec), np.empty(n_dec), np.empty(n_dec), gen()


def _decision_stats(
    dec: _Decisions, beta: np.ndarray, lam: float, lam_r1: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per decision: ``log p(0 | d)``, ``E_p[c_d]`` and ``Var_p[c_d]`` at each vehicle's β
    (``c = R2 − R2_0``), shape (n_decisions,) each; see :func:`_evaluate`.

    With observation weights ``w`` (``dec.w``): ``log Σ_k w_k p(k | d)``, ``E_p[c] − E_q[c]``
    and ``Var_p[c] − Var_q[c]`` with ``q_k ∝ w_k p(k | d)`` the posterior of the choice
    given the track (so that the β score is ``−λ·`` the second either way)."""
    if dec.w is not None:
        return _decision_stats_soft(dec, beta, lam, lam_r1)
    ll_d, mean_c, var_c, blocks = _blocks(dec, beta, lam, lam_r1)
    for s, c, z, safe in blocks:
        if safe:  # exp cannot overflow: no shift needed (z_d0 = 0)
            np.exp(z, out=z)  # z now holds the unnormalised probabilities
            norm = z.sum(axis=0)
            ll_d[s] = -np.log(norm)
        else:
            zmax = z.max(axis=0)
            z -= zmax
            np.exp(z, out=z)
            norm = z.sum(axis=0)
            ll_d[s] = -zmax - np.log(norm)
        # Moments of c in place (as fast as a stored c² and without its memory).
        z *= c
        m1 = z.sum(axis=0) / norm
        z *= c
        mean_c[s] = m1
        var_c[s] = z.sum(axis=0) / norm - m1 * m1
    return ll_d, mean_c, var_c


def _decision_stats_soft(
    dec: _Decisions, beta: np.ndarray, lam: float, lam_r1: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_decision_stats` under the observation weights ``dec.w`` (the choice itself
    unknown): the likelihood of the track is summed over the candidates."""
    ll_d, mean_c, var_c, blocks = _blocks(dec, beta, lam, lam_r1)
    for s, c, z, safe in blocks:
        w = dec.w[:, s]
        if safe:
            # exp cannot overflow and, as every logit is > −600 and the largest weight is
            # 1, Σ w·exp(z) > 1e-261 cannot underflow: no shifts needed
            e = np.exp(z)
            norm = e.sum(axis=0)
            eq = e * w
            norm_q = eq.sum(axis=0)
            ll_d[s] = np.log(norm_q) - np.log(norm)
        else:
            zmax = z.max(axis=0)
            e = np.exp(z - zmax)
            norm = e.sum(axis=0)
            with np.errstate(divide="ignore"):
                zq = z + np.log(w)
            zqmax = zq.max(axis=0)
            eq = np.exp(zq - zqmax)
            norm_q = eq.sum(axis=0)
            ll_d[s] = (zqmax + np.log(norm_q)) - (zmax + np.log(norm))
        ec = e * c
        eqc = eq * c
        mp = ec.sum(axis=0) / norm
        mq = eqc.sum(axis=0) / norm_q
        vp = (ec * c).sum(axis=0) / norm - mp * mp
        vq = (eqc * c).sum(axis=0) / norm_q - mq * mq
        mean_c[s] = mp - mq
        var_c[s] = vp - vq
    return ll_d, mean_c, var_c


def _evaluate(
    dec: _Decisions, beta: np.ndarray, lam: float, lam_r1: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Data log-likelihood, gradient and Fisher information of every vehicle at ``beta``.

    Parameters
    ----------
    dec : _Decisions
    beta : ndarray of shape (n_vehicles,)
    lam : float
        Rationality scale λ > 0.
    lam_r1 : ndarray of shape (n_candidates, n_decisions), optional
        ``λ · dec.r1`` when the caller has it (saves one pass per Newton iteration).

    Notes
    -----
    The logits are ``z_dk = λ(R1_dk − R1_d0) + λβ(R2_dk − R2_d0)``, so ``z_d0 = 0`` and
    ``log p(0 | d) = −log Σ_k exp(z_dk)``.

    Returns
    -------
    loglik, grad, info : ndarray of shape (n_vehicles,)
        ``Σ_d log p(0 | d)``, its derivative in β and ``λ² Σ_d Var_p[R2_d]`` (no prior).
        With observation weights (``dec.w``): ``Σ_d log Σ_k w_dk p(k | d)``, its
        derivative and the observed information ``λ² Σ_d (Var_p − Var_q)[R2_d]``
        (Louis' formula: the choice model's information less what the unknown choice
        takes away; it can be < 0 away from the maximum).
    """
    if lam_r1 is None:
        lam_r1 = lam * dec.r1
    ll_d, mean_c, var_c = _decision_stats(dec, beta, lam, lam_r1)
    n = dec.n_vehicles
    ll = np.bincount(dec.vehicle, weights=ll_d, minlength=n)
    grad = -lam * np.bincount(dec.vehicle, weights=mean_c, minlength=n)
    # exact choices: a variance, clipped against rounding; soft: a difference of two
    if dec.w is None:
        var_c = np.maximum(var_c, 0.0)
    info = lam * lam * np.bincount(dec.vehicle, weights=var_c, minlength=n)
    return ll, grad, info


def support_information(
    dec: _Decisions,
    lam: float,
    bounds: tuple[float, float],
    n_grid: int = 17,
    threshold: float | None = None,
    vehicles: np.ndarray | None = None,
) -> np.ndarray:
    """Least data Fisher information ``λ² Σ_d Var_p[R2_d]`` over a grid of β (per vehicle).

    Parameters
    ----------
    dec : _Decisions
    lam : float
        Rationality scale λ > 0.
    bounds : (float, float)
        Support of β; the grid has ``n_grid`` evenly spaced points on it, ends included.
    n_grid : int
    threshold : float, optional
        Stop evaluating a vehicle once its information falls below this at some grid
        point (the ends come first, where choices are most deterministic and the
        information is usually least); its value is then that first value below.
    vehicles : ndarray of shape (n_vehicles,), bool, optional
        Evaluate only these vehicles (the others get ``inf``).

    Returns
    -------
    ndarray of shape (n_vehicles,)
        [1/β²]. A function of the candidate sets only (not of the choices).
    """
    # decisions whose R2 is the same for every candidate add nothing (Var = 0): skip them
    # (most decisions of real traffic: no partner the choice affects)
    informative = dec.c.max(axis=0) - dec.c.min(axis=0) > R2_SPREAD_TOL
    wanted = np.ones(dec.n_vehicles, bool) if vehicles is None else np.asarray(vehicles, bool)
    rows = np.nonzero(informative & wanted[dec.vehicle])[0]
    out = np.full(dec.n_vehicles, np.inf)
    has = np.bincount(dec.vehicle[rows], minlength=dec.n_vehicles) > 0
    out[wanted & ~has] = 0.0
    grid = np.linspace(bounds[0], bounds[1], n_grid)
    grid = np.r_[grid[0], grid[-1], grid[1:-1]]
    sub = None
    for b in grid:  # grid points, not vehicles
        if len(rows) == 0:
            break
        if sub is None or len(rows) < sub.c.shape[1]:  # re-gather only when vehicles dropped out
            # the choice model's information (without the observation weights): a
            # function of the candidate sets, never of the tracks
            sub = dec.subset(rows, with_obs=False)
            lam_r1 = lam * sub.r1
            live = np.bincount(sub.vehicle, minlength=dec.n_vehicles) > 0
        _, _, info = _evaluate(sub, np.full(dec.n_vehicles, b), lam, lam_r1)
        np.minimum(out, np.where(live, info, np.inf), out=out)
        if threshold is not None:
            rows = rows[out[dec.vehicle[rows]] >= threshold]
    return out


#: Decisions per block in :func:`loglik_curves`: a block's logits (candidates × grid ×
#: decisions, ≈ 17 × 201 × 256 × 8 B ≈ 7 MB) stay small.
_CURVE_BLOCK = 256


def loglik_curves(dec: _Decisions, lam: float, grid: np.ndarray) -> np.ndarray:
    """Data log-likelihood of every vehicle at every β of a grid, all at once.

    Parameters
    ----------
    dec : _Decisions
        Prepared decision arrays (``vehicle`` non-decreasing).
    lam : float
        Rationality scale λ > 0.
    grid : ndarray of shape (n_grid,)
        β values (dimensionless).

    Returns
    -------
    ndarray of shape (n_vehicles, n_grid)
        ``ℓ_v(β_g) − max_g ℓ_v(β_g)`` (no prior term): each row's maximum is 0. Decisions
        whose R2 is the same for every candidate add a constant in β and are skipped, so
        a vehicle without informative decisions gets a flat row of zeros. One-sided
        curves (the maximum on a grid end) are kept as they are.

    Notes
    -----
    Batched over vehicles and grid: the logits of a block of decisions are evaluated at
    every grid point in one broadcast ``(n_candidates, n_grid, n_block)`` array and
    reduced per vehicle with :func:`numpy.add.reduceat` (decisions are sorted by
    vehicle); the only loop is over blocks of decisions.
    """
    grid = np.asarray(grid, dtype=np.float64)
    n_grid = grid.size
    out = np.zeros((dec.n_vehicles, n_grid))
    informative = dec.c.max(axis=0) - dec.c.min(axis=0) > R2_SPREAD_TOL
    rows = np.flatnonzero(informative)
    if rows.size == 0:
        return out
    sub = dec.subset(rows)
    # float32 logits: exp is about twice as fast, and a decision's log-likelihood keeps
    # ~1e-6 relative accuracy (the curves are stored as float32 anyway)
    lam_r1 = (lam * sub.r1).astype(np.float32)
    c32 = sub.c.astype(np.float32)
    lam_grid = (lam * grid)[None, :, None].astype(np.float32)
    big = float(lam * np.max(np.abs(grid)))
    with np.errstate(divide="ignore"):
        log_w = None if sub.w is None else np.log(sub.w).astype(np.float32)
    n_dec = rows.size
    for a in range(0, n_dec, _CURVE_BLOCK):  # blocks of decisions, not vehicles
        s = slice(a, a + _CURVE_BLOCK)
        z = c32[:, None, s] * lam_grid
        z += lam_r1[:, None, s]
        if log_w is not None:  # the track's likelihood summed over the candidates
            zq = z + log_w[:, None, s]
            zq_max = zq.max(axis=0)
            zq -= zq_max
            np.exp(zq, out=zq)
            ll_obs = zq_max + np.log(zq.sum(axis=0, dtype=np.float64))
        # the observed logit is 0, so log p(observed) = −logsumexp_k z_k; the max-shift
        # is needed only where a logit could overflow float32 (> 80)
        if float(np.max(lam * sub.r1_gap[s] + big * sub.c_abs[s])) < 80.0:
            np.exp(z, out=z)
            ll = -np.log(z.sum(axis=0, dtype=np.float64))
        else:
            zmax = z.max(axis=0)
            z -= zmax
            np.exp(z, out=z)
            ll = -(zmax + np.log(z.sum(axis=0, dtype=np.float64)))  # (n_grid, n_block)
        if log_w is not None:
            ll = ll + ll_obs
        veh = sub.vehicle[s]
        starts = np.flatnonzero(np.r_[True, veh[1:] != veh[:-1]])
        out[veh[starts]] += np.add.reduceat(ll, starts, axis=1).T
    out -= out.max(axis=1, keepdims=True)
    return out


class BetaSolution:
    """Result of :func:`solve_betas` for one λ (plain arrays of shape (n_vehicles,)).

    Attributes
    ----------
    beta : β̂ (MAP under the prior, within the bounds).
    loglik : data log-likelihood at β̂ (no prior term).
    objective : ``loglik`` plus the prior's log-density up to a constant (what β̂ maximises).
    info : observed information at β̂ including the prior's precision.
    grad : derivative of ``objective`` at β̂ (≈ 0 in the interior).
    converged : bool; see :class:`MaxEntBetaEstimator`.
    at_bound : bool; β̂ is a bound of the support.
    n_iter : number of Newton iterations used.
    """

    __slots__ = ("beta", "loglik", "objective", "info", "grad", "converged", "at_bound", "n_iter")

    def __init__(self, **kw: Any) -> None:
        for k, v in kw.items():
            setattr(self, k, v)


#: Grid points of the support on which :func:`solve_betas` starts each vehicle under the
#: observation model (spacing 0.25 on [−1, 3]).
_SOFT_GRID = 17


def solve_betas(
    dec: _Decisions,
    lam: float,
    *,
    bounds: tuple[float, float] = (BETA_MIN, BETA_MAX),
    prior: tuple[float, float] | None = None,
    beta0: np.ndarray | None = None,
    max_iter: int = 50,
    tol: float = 1e-8,
) -> BetaSolution:
    """β̂ of every vehicle for a fixed λ by safeguarded, projected Newton (batched).

    Per vehicle a bracket ``[lo, hi]`` of the maximiser is kept (the objective is
    concave, so the sign of its derivative tells on which side the maximiser lies). A
    Newton step is clipped to the bounds and accepted when it lands inside the bracket or
    on a bound not yet evaluated; otherwise the bracket is bisected. This converges for
    every vehicle, including flat (saturated) likelihoods and maximisers on a bound.

    Parameters
    ----------
    dec : _Decisions
        Prepared decision arrays.
    lam : float
        Rationality scale λ > 0.
    bounds : (float, float)
        Support ``[β_min, β_max]``.
    prior : (mean, sd) or None
        Weak normal prior on β.
    beta0 : ndarray of shape (n_vehicles,), optional
        Starting point (warm start); the prior mean or the centre of the bounds otherwise.
    max_iter : int
        Newton iterations at most.
    tol : float
        Convergence threshold on |Δβ|.

    Returns
    -------
    BetaSolution
    """
    lo_b, hi_b = float(bounds[0]), float(bounds[1])
    n = dec.n_vehicles
    if prior is None:
        mu0, prec0 = 0.0, 0.0
    else:
        mu0, prec0 = float(prior[0]), 1.0 / float(prior[1]) ** 2
    if beta0 is None:
        start = mu0 if prior is not None else 0.5 * (lo_b + hi_b)
        beta = np.full(n, min(max(start, lo_b), hi_b))
    else:
        beta = np.clip(np.asarray(beta0, dtype=float), lo_b, hi_b)
    lo = np.full(n, lo_b)
    hi = np.full(n, hi_b)
    lo_tested = np.zeros(n, bool)
    hi_tested = np.zeros(n, bool)
    if dec.w is not None:
        # Summed over the candidates, the likelihood is no longer concave (a vehicle can
        # have a second mode at the collision wall near β = −1): start each vehicle at the
        # best point of a grid and keep it within the neighbouring grid points
        grid = np.linspace(lo_b, hi_b, _SOFT_GRID)
        best = np.full(n, -np.inf)
        at = np.zeros(n, np.int64)
        # decisions whose R2 is the same for every candidate add a constant in β
        g_dec = dec.subset(np.flatnonzero(dec.c.max(axis=0) - dec.c.min(axis=0) > R2_SPREAD_TOL))
        g_lam_r1 = lam * g_dec.r1
        for i, b in enumerate(grid):  # grid points, not vehicles
            ll_g, _, _ = _evaluate(g_dec, np.full(n, b), lam, g_lam_r1)
            obj = ll_g - 0.5 * prec0 * (b - mu0) ** 2
            better = obj > best
            best = np.where(better, obj, best)
            at = np.where(better, i, at)
        beta = grid[at]
        lo, hi = grid[np.maximum(at - 1, 0)], grid[np.minimum(at + 1, _SOFT_GRID - 1)]
        # interior neighbours are worse than the start: never land on them
        lo_tested, hi_tested = at > 0, at < _SOFT_GRID - 1
    active = np.ones(n, bool)
    converged = np.zeros(n, bool)
    n_iter = 0
    sub, n_in_sub = dec, n
    lam_r1 = lam * dec.r1
    # Statistics of each vehicle's last evaluation. A converged vehicle's final Newton
    # step is < tol, so they hold at β̂ to that accuracy (objective to O(tol²)), which
    # spares a last pass over all decisions.
    ll_at = np.zeros(n)
    g_at = np.zeros(n)
    h_at = np.zeros(n)
    for n_iter in range(1, max_iter + 1):  # noqa: B007 (n_iter is reported)
        ll_data, g_data, h_data = _evaluate(sub, beta, lam, lam_r1)
        ll_at = np.where(active, ll_data, ll_at)
        g_at = np.where(active, g_data, g_at)
        h_at = np.where(active, h_data, h_at)
        g = g_data - prec0 * (beta - mu0)
        h = h_data + prec0
        # Bracket update (only for active vehicles; converged ones are frozen).
        up = active & (g > 0)
        down = active & (g < 0)
        lo = np.where(up, beta, lo)
        lo_tested |= up
        hi = np.where(down, beta, hi)
        hi_tested |= down
        # A bound with the derivative pointing outward is the constrained maximiser.
        done_bound = active & (((beta >= hi_b) & (g >= 0)) | ((beta <= lo_b) & (g <= 0)))
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(h > 0, g / h, np.sign(g) * np.inf)
        cand = np.clip(beta + np.nan_to_num(step, nan=0.0), lo_b, hi_b)
        inside = (cand > lo) & (cand < hi)
        on_open_bound = ((cand == lo) & ~lo_tested) | ((cand == hi) & ~hi_tested)
        # A Newton step below tol is accepted as is: it may round onto the bracket end.
        tiny = np.abs(cand - beta) < tol
        ok = inside | on_open_bound | tiny
        new = np.where(ok, cand, 0.5 * (lo + hi))
        new = np.where(active & ~done_bound, new, beta)
        delta = np.abs(new - beta)
        newly = active & (done_bound | (delta < tol) | (hi - lo < tol))
        converged |= newly
        beta = new
        active &= ~newly
        if not active.any():
            break
        # Only decisions of still-active vehicles are evaluated next time; re-cut the
        # subset when it has shrunk enough to pay for the copy.
        n_active = int(active.sum())
        if n_active < 0.6 * n_in_sub:
            rows = np.flatnonzero(active[sub.vehicle])
            sub, lam_r1, n_in_sub = sub.subset(rows, with_r1=False), lam_r1[:, rows], n_active
    if active.any():  # not converged within max_iter: report the statistics at β
        ll_at, g_at, h_at = _evaluate(dec, beta, lam, lam_r1 if sub is dec else None)
    prior_term = -0.5 * prec0 * (beta - mu0) ** 2
    return BetaSolution(
        beta=beta,
        loglik=ll_at,
        objective=ll_at + prior_term,
        # (the soft likelihood's observed information can dip below 0 at a bound)
        info=np.maximum(h_at, 0.0) + prec0,
        grad=g_at - prec0 * (beta - mu0),
        converged=converged,
        at_bound=(beta <= lo_b) | (beta >= hi_b),
        n_iter=n_iter,
    )


def _check_params(est: MaxEntBetaEstimator) -> None:
    """Validate the constructor parameters from one table (sklearn style)."""

    def _pair(x: Any) -> bool:
        return isinstance(x, tuple | list) and len(x) == 2 and all(np.isfinite(x))

    table: list[tuple[str, Callable[[Any], bool], str]] = [
        (
            "lam",
            lambda x: x is None or (np.isscalar(x) and np.isfinite(x) and x > 0),
            "None or a number > 0",
        ),
        ("beta_bounds", lambda x: _pair(x) and x[0] < x[1], "a pair (low, high) with low < high"),
        (
            "prior",
            lambda x: x is None or (_pair(x) and x[1] > 0),
            "None or a pair (mean, sd) with sd > 0",
        ),
        ("max_iter", lambda x: isinstance(x, int | np.integer) and x >= 1, "an integer >= 1"),
        ("tol", lambda x: np.isscalar(x) and x > 0, "a number > 0"),
        (
            "lambda_bounds",
            lambda x: _pair(x) and 0 < x[0] < x[1],
            "a pair (low, high) with 0 < low < high",
        ),
        ("min_information", lambda x: np.isscalar(x) and x >= 0, "a number >= 0"),
        ("information_at", lambda x: x in ("support", "estimate"), "'support' or 'estimate'"),
        ("lambda_method", lambda x: x in ("jackknife", "profile"), "'jackknife' or 'profile'"),
        ("observation", lambda x: x in ("auto", "nearest", "gaussian"), "'auto', 'nearest' or 'gaussian'"),
        (
            "observation_cov",
            lambda x: x is None or (np.shape(x) == (2, 2) and np.all(np.isfinite(x))
                                    and np.all(np.linalg.eigvalsh(np.asarray(x, float)) > 0)),
            "None or a positive definite 2 x 2 covariance [m²/s²]",
        ),
        ("max_em", lambda x: isinstance(x, int | np.integer) and x >= 1, "an integer >= 1"),
    ]
    for name, ok, expected in table:
        value = getattr(est, name)
        try:
            good = bool(ok(value))
        except (TypeError, ValueError):
            good = False
        if not good:
            raise InputError(f"MaxEntBetaEstimator: {name} must be {expected}, got {value!r}")


def _lambda_efficient_scores(
    dec: _Decisions, beta: np.ndarray, lam: float, info_beta: np.ndarray, prior: tuple[float, float] | None
) -> tuple[np.ndarray, float]:
    """Each vehicle's efficient score for λ and the profile's observed information.

    With the relative utilities ``w_k = (R1_k − R1_0) + β·(R2_k − R2_0)`` and ``c_k =
    R2_k − R2_0`` of each decision and its choice probabilities ``p`` at (λ, β_v):
    ``∂ log p(0|d)/∂λ = −E_p[w]``, ``∂/∂β = −λ·E_p[c]``, and the observed information
    ``I_λλ = Σ Var_p[w]``, ``I_λβ = Σ (E_p[c] + λ·Cov_p[w, c])``, ``I_ββ`` = ``info_beta``.

    Parameters
    ----------
    dec : _Decisions
    beta : ndarray of shape (n_vehicles,)
        β of each vehicle (NaN taken as 0: such a vehicle's decisions carry no β).
    lam : float
        λ at which the scores are taken.
    info_beta : ndarray of shape (n_vehicles,)
        ``I_ββ`` with the prior's precision (``beta_se_ ** -2``).
    prior : (mean, sd) or None
        The β prior, whose gradient joins the β score.

    Returns
    -------
    score : ndarray of shape (n_vehicles,)
        ``S̃_v = S_λ,v − I_λβ,v / I_ββ,v · S_β,v`` (the λ score with the part β explains
        removed; at an interior β̂ the correction is zero).
    info : float
        ``Σ_v (I_λλ,v − I_λβ,v² / I_ββ,v)``: the profile likelihood's information in λ.
    """
    n = dec.n_vehicles
    beta = np.nan_to_num(np.asarray(beta, dtype=np.float64), nan=0.0)
    s_l, s_b, i_ll, i_lb = (np.zeros(n) for _ in range(4))
    coef = beta[dec.vehicle]

    def moments(z: np.ndarray, w: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, ...]:
        z = z - z.max(axis=0)
        pz = np.exp(z)
        pz /= pz.sum(axis=0)
        mw = (pz * w).sum(axis=0)
        mc = (pz * c).sum(axis=0)
        return mw, mc, (pz * w * w).sum(axis=0) - mw * mw, (pz * w * c).sum(axis=0) - mw * mc

    for a in range(0, dec.c.shape[1], _BLOCK):  # blocks of decisions, not vehicles
        sl = slice(a, a + _BLOCK)
        c = dec.c[:, sl]
        valid = np.isfinite(dec.r1[:, sl])
        w = np.where(valid, dec.r1[:, sl], 0.0) + coef[sl] * c
        z = np.where(valid, lam * w, -np.inf)
        mw, mc, var_w, cov_wc = moments(z, w, c)
        if dec.w is not None:
            # the choice unknown: the observed candidate's terms become expectations under
            # the posterior q ∝ w_obs·p, and the information loses Var_q (Louis' formula)
            with np.errstate(divide="ignore"):
                qw, qc, qvar_w, qcov_wc = moments(z + np.log(dec.w[:, sl]), w, c)
            mw, mc, var_w, cov_wc = mw - qw, mc - qc, var_w - qvar_w, cov_wc - qcov_wc
        veh = dec.vehicle[sl]
        s_l += np.bincount(veh, weights=-mw, minlength=n)
        s_b += np.bincount(veh, weights=-lam * mc, minlength=n)
        i_ll += np.bincount(veh, weights=np.maximum(var_w, 0.0) if dec.w is None else var_w, minlength=n)
        i_lb += np.bincount(veh, weights=mc + lam * cov_wc, minlength=n)
    if prior is not None:
        s_b -= (beta - float(prior[0])) / float(prior[1]) ** 2
    ok = np.isfinite(info_beta) & (info_beta > 0)
    ratio = np.where(ok, i_lb / np.where(ok, info_beta, 1.0), 0.0)
    return s_l - ratio * s_b, float(np.sum(i_ll - ratio * i_lb))


def _profile_lambda(
    dec: _Decisions, kw: dict, lo: float, hi: float, beta0: np.ndarray | None, xatol: float = 1e-3
) -> tuple[float, np.ndarray]:
    """λ̂ maximising the profile log-likelihood over ``log λ ∈ [lo, hi]`` and its β̂'s."""
    from scipy.optimize import minimize_scalar

    state: dict[str, Any] = {"beta": beta0}

    def neg_profile(log_lam: float) -> float:
        sol = solve_betas(dec, math.exp(log_lam), beta0=state["beta"], **kw)
        state["beta"] = sol.beta
        return -float(sol.objective.sum())

    res = minimize_scalar(neg_profile, bounds=(lo, hi), method="bounded", options={"xatol": xatol})
    lam = math.exp(float(res.x))
    return lam, solve_betas(dec, lam, beta0=state["beta"], **kw).beta


def _posterior_moment(dec: _Decisions, beta: np.ndarray, lam: float, residual: np.ndarray) -> np.ndarray:
    """Mean over decisions of ``Σ_k q_dk r_dk r_dkᵀ`` (2 × 2) [m²/s²]: the EM update of the
    observation covariance, ``q ∝ w_obs · p(k | d)`` the posterior of the choice."""
    n_dec = dec.c.shape[1]
    out = np.zeros((2, 2))
    coef = (lam * np.nan_to_num(beta, nan=0.0))[dec.vehicle]
    for a in range(0, n_dec, _BLOCK):  # blocks of decisions, not vehicles
        s = slice(a, a + _BLOCK)
        with np.errstate(divide="ignore"):
            z = lam * dec.r1[:, s] + coef[s] * dec.c[:, s] + np.log(dec.w[:, s])
        z -= z.max(axis=0)
        q = np.exp(z)
        q /= q.sum(axis=0)
        r = residual[s]  # (n, K, 2)
        out += np.einsum("kn,nki,nkj->ij", q, r, r)
    return out / max(n_dec, 1)


class MaxEntBetaEstimator:
    """Per-vehicle aggressiveness β by maximum-entropy IRL, all vehicles at once.

    Parameters
    ----------
    lam : float or None, default None
        Rationality scale λ > 0 shared by all vehicles. ``None``: estimated by pooled
        (profile) maximum likelihood.
    beta_bounds : (float, float), default (-1, 3)
        Support of β (SPEC §3). β̂ is the maximiser within it.
    prior : (float, float) or None, default (1.0, 2.0)
        ``(mean, sd)`` of a weak normal prior on β; ``None`` for bounds only. The prior
        makes β̂ the posterior mode: it matters only for vehicles with little
        information (shrinkage factor ``1/(1 + σ0²·I)`` towards the mean, ≈ 1% at a
        standard error of 0.2) and gives a finite answer where the likelihood has no
        finite maximiser (the observed candidate has the largest R2 at every decision, so
        ℓ grows without end as β → ∞). Without a prior such vehicles sit on a bound and
        vehicles whose R2 never varies get ``beta = nan``, ``beta_se = inf``.
    max_iter : int, default 50
        Newton iterations at most (per λ).
    tol : float, default 1e-8
        Convergence threshold on the Newton step |Δβ|.
    lambda_bounds : (float, float), default (1e-2, 1e4)
        Search interval of λ when it is estimated.
    min_information : float, default 1.0
        Least data Fisher information ``λ² Σ_d Var_p[R2_d]`` [1/β²] for a vehicle to
        count as identifiable. 1.0 means the data alone pin β down to a standard error
        of at most 1 (a quarter of the support's width); below it β̂ is mostly the prior.
        0 keeps every vehicle whose R2 varies.
    information_at : {"support", "estimate"}, default "support"
        Where that information is taken. ``"support"``: its least value over a grid of
        the support (17 points), i.e. whatever its β, the vehicle's situations pin it
        down. This depends on the candidate sets only, never on which candidates were
        chosen, so selecting vehicles by it does not select on their estimation errors.
        ``"estimate"``: at β̂, which does: a vehicle whose β̂ landed where the information
        is high gets selected, and a kinked likelihood (a collision wall near β = −1)
        shows a huge information at a β̂ that can be far off.
    lambda_method : {"jackknife", "profile"}, default "jackknife"
        How λ is estimated when ``lam`` is None. ``"profile"``: maximiser of the profile
        log-likelihood ``Σ_v max_β ℓ_v(β; λ)`` over log λ. It is biased upwards by
        O(1/T) (T decisions per vehicle; fitting one β per vehicle makes the drivers look
        more rational than they are: +5–15% at 5–20 decisions). ``"jackknife"``: the
        split-panel jackknife ``2·λ̂ − (λ̂_first + λ̂_second)/2`` over the first and
        second half of each vehicle's decisions, which removes that leading bias (three
        profile fits instead of one).

    observation : {"auto", "nearest", "gaussian"}, default "auto"
        How the chosen candidate is read from the track. ``"nearest"``: the candidate
        whose committed stretch ends nearest the observed one (candidate 0) is the
        choice, exactly. ``"gaussian"``: the track is a noisy observation of the
        candidates: the miss ``r_dk`` of every candidate
        (:attr:`DecisionFeatures.residual`: end speed, mean speed [m/s]) is weighed by a
        Gaussian ``N(r; 0, Σ)`` and the likelihood of a decision is ``Σ_k N(r_dk; 0, Σ)·
        p(k | d)``, summed over the candidates. ``"auto"``: ``"gaussian"`` when the
        features carry residuals whose nearest candidates miss by more than
        :data:`EXACT_MISS` (median), ``"nearest"`` otherwise (exact
        tracks: a synthetic recording's own drivers, or features without residuals).
    observation_cov : ndarray of shape (2, 2) or None, default None
        ``Σ`` [m²/s²] for ``"gaussian"``. None: estimated from the data by maximum
        likelihood, alternating with λ and β (EM in Σ: the mean of ``q_dk r_dk r_dkᵀ``
        over decisions and candidates, ``q`` the posterior of the choice; λ̂ and β̂ by
        the profile at each Σ) until Σ changes by < 1 % or ``max_em`` rounds.
    max_em : int, default 8
        Rounds of that alternation at most.

    Attributes
    ----------
    lambda_ : float
        λ used (given or estimated).
    lambda_se_ : float
        Standard error of λ̂ from the curvature of the profile log-likelihood in log λ
        at λ̂ (delta method; for the jackknife estimate it is the profile's, slightly
        optimistic); ``nan`` when λ was given.
    beta_ : ndarray of shape (n_vehicles,)
        β̂ of each vehicle (dimensionless).
    beta_se_ : ndarray of shape (n_vehicles,)
        ``1 / sqrt(I)``, ``I`` = observed information at β̂ including the prior's
        precision (the same formula at a bound, where it is only indicative).
    identifiable_ : ndarray of shape (n_vehicles,), bool
        R2 differs between the valid candidates of at least one of the vehicle's
        decisions (by more than :data:`R2_SPREAD_TOL`), so its data carry information
        about β, and that information reaches ``min_information``.
    information_ : ndarray of shape (n_vehicles,)
        Data Fisher information at β̂ (without the prior's precision) [1/β²].
    support_information_ : ndarray of shape (n_vehicles,)
        Least data Fisher information over the grid of the support [1/β²] of the
        identifiable vehicles (``information_at="support"``); NaN for the others (their
        evaluation stops at the first grid point below ``min_information``).
    finite_root_ : ndarray of shape (n_vehicles,), bool
        The likelihood alone has a finite maximiser: at some decision the observed
        candidate is not the one with the largest R2, and at some decision not the one
        with the smallest. False marks the no-root cases (β̂ from prior/bounds only).
    at_bound_ : ndarray of shape (n_vehicles,), bool
        β̂ equals a bound of ``beta_bounds``.
    converged_ : ndarray of shape (n_vehicles,), bool
        The Newton step fell below ``tol`` within ``max_iter`` iterations, in the
        interior, or β̂ is on a bound with the derivative pointing out of the support
        (then the bound is the constrained maximiser, which also counts as converged).
    n_decisions_ : ndarray of shape (n_vehicles,), int64
    log_likelihood_ : float
        Data log-likelihood Σ_v ℓ_v(β̂_v; λ) (no prior term).
    vehicle_log_likelihood_ : ndarray of shape (n_vehicles,)
    n_iter_ : int
        Newton iterations of the final β solve.
    observation_ : str
        ``"nearest"`` or ``"gaussian"``: the observation model used.
    observation_cov_ : ndarray of shape (2, 2) or None
        ``Σ`` used (given or estimated) [m²/s²]; None with ``"nearest"``.
    observation_em_ : list of dict
        Per round of the Σ estimation: λ̂ (profile), Σ before the round (rounded).
    n_lambda_evals_ : int
        Profile evaluations used to estimate λ (0 when given).

    Examples
    --------
    >>> from isgmt_data.synth import sample_decision_features
    >>> feats = sample_decision_features(np.array([0.0, 1.0, 2.0]), lam=10.0, seed=0)
    >>> est = MaxEntBetaEstimator(lam=10.0).fit(feats)
    >>> est.beta_.shape
    (3,)
    """

    def __init__(
        self,
        lam: float | None = None,
        beta_bounds: tuple[float, float] = (BETA_MIN, BETA_MAX),
        prior: tuple[float, float] | None = (1.0, 2.0),
        max_iter: int = 50,
        tol: float = 1e-8,
        lambda_bounds: tuple[float, float] = (1e-2, 1e4),
        min_information: float = 1.0,
        lambda_method: str = "jackknife",
        information_at: str = "support",
        observation: str = "auto",
        observation_cov: np.ndarray | None = None,
        max_em: int = 8,
    ) -> None:
        self.lam = lam
        self.beta_bounds = beta_bounds
        self.prior = prior
        self.max_iter = max_iter
        self.tol = tol
        self.lambda_bounds = lambda_bounds
        self.min_information = min_information
        self.lambda_method = lambda_method
        self.information_at = information_at
        self.observation = observation
        self.observation_cov = observation_cov
        self.max_em = max_em

    # ------------------------------------------------------------------ fitting
    def fit(self, features: DecisionFeatures) -> MaxEntBetaEstimator:
        """Estimate λ (unless given) and β̂ of every vehicle.

        Parameters
        ----------
        features : DecisionFeatures
            Candidate rewards of all decisions (candidate 0 observed).

        Returns
        -------
        self

        Raises
        ------
        InputError
            No vehicles, no decisions, or a non-finite R1/R2 at a valid candidate.
        """
        _check_params(self)
        dec = self._prepare(features)
        n_dec = features.decisions_per_vehicle().astype(np.int64)
        kw = dict(
            bounds=tuple(self.beta_bounds),
            prior=None if self.prior is None else tuple(self.prior),
            max_iter=int(self.max_iter),
            tol=float(self.tol),
        )
        self._jackknife = None
        self.observation_, self.observation_cov_, self.observation_em_ = "nearest", None, []
        if self._soft(features):
            dec = self._observe(dec, features, kw)
        if self.lam is None:
            lam, lam_se, n_evals, beta0 = self._fit_lambda(dec, kw)
        else:
            lam, lam_se, n_evals, beta0 = float(self.lam), math.nan, 0, None
        sol = solve_betas(dec, lam, beta0=beta0, **kw)

        # c = R2 − R2_obs with 0 at invalid candidates, so its max/min over all
        # candidates are those over the valid ones (c_0 = 0 is always valid).
        cmax, cmin = dec.c.max(axis=0), dec.c.min(axis=0)
        nv = features.n_vehicles
        r2_varies = np.bincount(dec.vehicle, weights=cmax - cmin > R2_SPREAD_TOL, minlength=nv) > 0
        n_not_max = np.bincount(dec.vehicle, weights=cmax > R2_SPREAD_TOL, minlength=nv)
        n_not_min = np.bincount(dec.vehicle, weights=cmin < -R2_SPREAD_TOL, minlength=nv)
        finite_root = (n_not_max > 0) & (n_not_min > 0)

        beta = sol.beta.copy()
        with np.errstate(divide="ignore"):
            se = 1.0 / np.sqrt(sol.info)
        if self.prior is None:
            # Nothing pins β down: say so rather than report an arbitrary number.
            beta[~r2_varies] = np.nan
            se[~r2_varies] = np.inf
        info_data = sol.info - (0.0 if self.prior is None else 1.0 / float(self.prior[1]) ** 2)
        info_data = np.maximum(info_data, 0.0)
        identifiable = r2_varies & (info_data >= float(self.min_information))
        info_support = np.full(nv, np.nan)
        if self.information_at == "support" and identifiable.any():
            # β̂ lies in the support, so the least information over it is at most the
            # information at β̂: only the vehicles that pass there need the grid
            least = support_information(dec, lam, self.beta_bounds, vehicles=identifiable,
                                        threshold=float(self.min_information))
            identifiable &= least >= float(self.min_information)
            info_support[identifiable] = least[identifiable]

        self._features = features
        self._decisions = dec
        self.lambda_ = lam
        self.lambda_se_ = lam_se
        self.beta_ = beta
        self.beta_se_ = se
        self.identifiable_ = identifiable
        self.finite_root_ = finite_root & r2_varies
        self.information_ = info_data
        self.support_information_ = info_support
        self.at_bound_ = sol.at_bound
        self.converged_ = sol.converged
        self.n_decisions_ = n_dec
        self.vehicle_log_likelihood_ = sol.loglik
        self.log_likelihood_ = float(sol.loglik.sum())
        self.n_iter_ = int(sol.n_iter)
        self.n_lambda_evals_ = n_evals
        return self

    @staticmethod
    def _prepare(features: DecisionFeatures) -> _Decisions:
        if not isinstance(features, DecisionFeatures):
            raise InputError(
                f"MaxEntBetaEstimator.fit expects DecisionFeatures, got {type(features).__name__}; "
                "build them with isgmt_data.irl.build_features"
            )
        if features.n_vehicles == 0:
            raise InputError(
                "no vehicles to fit: the features hold 0 vehicles; check the vehicle selection"
            )
        if features.n_decisions == 0:
            raise InputError(
                f"no decision points for any of the {features.n_vehicles} vehicles; "
                "the tracks are too short or have no interaction partners"
            )
        r1 = np.asarray(features.r1, dtype=float)
        r2 = np.asarray(features.r2, dtype=float)
        valid = np.asarray(features.valid, dtype=bool)
        finite = bool(np.isfinite(r1).all() and np.isfinite(r2).all())  # the common case: no mask
        bad = None if finite else valid & ~(np.isfinite(r1) & np.isfinite(r2))
        if bad is not None and bad.any():
            d, k = np.argwhere(bad)[0]
            v = int(features.vehicle[d])
            raise InputError(
                f"non-finite R1/R2 in {int(bad.sum())} valid candidate(s), first at decision {d}, "
                f"candidate {k} (recordingId {int(features.recording_id[v])}, trackId "
                f"{int(features.track_id[v])}); mark such candidates invalid"
            )
        vehicle = np.asarray(features.vehicle, dtype=np.int64)
        return _Decisions(r1, r2, valid, vehicle, features.n_vehicles)

    def _soft(self, features: DecisionFeatures) -> bool:
        """Whether the choices are read through the Gaussian observation model."""
        if self.observation == "nearest":
            return False
        if features.residual is None:
            if self.observation == "gaussian":
                raise InputError("observation='gaussian' needs features with residuals (build_features)")
            return False
        if self.observation == "gaussian":
            return True
        miss = np.abs(features.residual[:, 0, :]).max(axis=-1)
        return bool(np.median(miss) > EXACT_MISS)

    def _observe(self, dec: _Decisions, features: DecisionFeatures, kw: dict) -> _Decisions:
        """The decisions with observation weights; Σ given or estimated (EM, see the class)."""
        res = np.asarray(features.residual, dtype=np.float64)
        valid = np.asarray(features.valid, dtype=bool)
        self.observation_ = "gaussian"
        if self.observation_cov is not None:
            cov = np.asarray(self.observation_cov, dtype=np.float64)
            self.observation_cov_ = cov
            return dec.with_weights(observation_weights(res, valid, cov))
        # start: the nearest candidates' misses (an underestimate: the nearest of several
        # candidates is nearer than the true one), doubled; a floor keeps Σ invertible
        miss = res[:, 0, :]
        floor = (0.1 * EXACT_MISS) ** 2 * np.eye(2)
        cov = 2.0 * (miss.T @ miss) / len(miss) + floor
        lam = None if self.lam is None else float(self.lam)
        beta0 = None
        lo, hi = (math.log(x) for x in self.lambda_bounds)
        for _ in range(int(self.max_em)):
            d = dec.with_weights(observation_weights(res, valid, cov))
            if self.lam is None:
                lam, beta0 = _profile_lambda(d, kw, lo, hi, beta0)
                # later rounds move λ̂ little: search near it
                lo, hi = max(lo, math.log(lam / 4.0)), min(hi, math.log(lam * 4.0))
            else:
                beta0 = solve_betas(d, lam, beta0=beta0, **kw).beta
            new = _posterior_moment(d, beta0, lam, res) + floor
            self.observation_em_.append({"lambda": round(lam, 4), "cov": np.round(cov, 8).tolist()})
            change = float(np.max(np.abs(new - cov)) / np.max(np.abs(cov)))
            cov = new
            if change < 0.01:
                break
        self.observation_cov_ = cov
        return dec.with_weights(observation_weights(res, valid, cov))

    def _fit_lambda(self, dec: _Decisions, kw: dict) -> tuple[float, float, int, np.ndarray]:
        """λ̂: profile maximum likelihood over log λ, optionally split-panel jackknifed."""
        from scipy.optimize import minimize_scalar

        lo, hi = (math.log(x) for x in self.lambda_bounds)
        evals = [0]

        def profile_argmax(d: _Decisions, a: float, b: float) -> tuple[float, Callable[[float], float]]:
            state: dict[str, Any] = {"beta": None}

            def neg_profile(log_lam: float) -> float:
                sol = solve_betas(d, math.exp(log_lam), beta0=state["beta"], **kw)
                # Warm start: neighbouring λ's have nearby β̂'s, saving Newton iterations.
                state["beta"] = sol.beta
                evals[0] += 1
                return -float(sol.objective.sum())

            res = minimize_scalar(
                neg_profile, bounds=(a, b), method="bounded", options={"xatol": 1e-6}
            )
            return float(res.x), neg_profile

        log_lam, neg_profile = profile_argmax(dec, lo, hi)
        lam = math.exp(log_lam)
        if self.lambda_method == "jackknife":
            # Split-panel jackknife (Dhaene & Jochmans 2015): the incidental-parameter
            # bias of the profile MLE is O(1/T) in the decisions per vehicle T, so
            # 2·λ̂(all) − mean(λ̂(first halves), λ̂(second halves)) cancels it.
            n_dec = np.bincount(dec.vehicle, minlength=dec.n_vehicles)
            first = np.r_[0, np.cumsum(n_dec)[:-1]]
            order = np.argsort(dec.vehicle, kind="stable")
            rank = np.empty(len(order), np.int64)
            rank[order] = np.arange(len(order)) - np.repeat(first, n_dec)
            early = rank < n_dec[dec.vehicle] / 2.0
            # The half-data maxima lie near the full one: search λ̂/4 … 4λ̂ (fewer evaluations).
            near = (max(lo, log_lam - math.log(4.0)), min(hi, log_lam + math.log(4.0)))
            halves = [
                math.exp(profile_argmax(dec.subset(np.flatnonzero(m)), *near)[0]) for m in (early, ~early)
            ]
            lam_j = 2.0 * lam - 0.5 * (halves[0] + halves[1])
            # Keep the plain profile estimate when the correction is not sensible (tiny data).
            if np.isfinite(lam_j) and 0.5 * lam <= lam_j <= 2.0 * lam:
                # what robust_lambda_se needs to linearise 2·λ̂ − mean(halves)
                self._jackknife = {"profile": lam, "halves": halves, "early": early}
                lam = float(min(max(lam_j, self.lambda_bounds[0]), self.lambda_bounds[1]))
                log_lam = math.log(lam)
        # Curvature of the (full-data) profile in log λ by central differences → se(log λ).
        h = 1e-2
        f0 = neg_profile(log_lam)
        fp = neg_profile(log_lam + h)
        fm = neg_profile(log_lam - h)
        curv = (fp - 2 * f0 + fm) / h**2
        lam_se = lam / math.sqrt(curv) if curv > 0 else math.inf
        beta0 = solve_betas(dec, lam, **kw).beta  # warm start for the caller's final solve
        return lam, lam_se, evals[0], beta0

    def loglik_curves(self, grid: np.ndarray) -> np.ndarray:
        """Each vehicle's data log-likelihood on a β grid at the fitted λ.

        Parameters
        ----------
        grid : ndarray of shape (n_grid,)
            β values (dimensionless), e.g. :data:`isgmt_data.irl.types.CURVE_GRID`.

        Returns
        -------
        ndarray of shape (n_vehicles, n_grid)
            See :func:`loglik_curves`: rows with maximum 0, flat zeros for vehicles
            whose decisions carry no information on β.
        """
        if not hasattr(self, "beta_"):
            raise InputError("MaxEntBetaEstimator is not fitted yet; call fit(features) first")
        return loglik_curves(self._decisions, self.lambda_, grid)

    def robust_beta_se(self, block: int = 10) -> np.ndarray:
        """Standard errors of β̂ that stay honest when consecutive decisions are correlated.

        A cluster-robust (sandwich) estimator over blocks of ``block`` consecutive
        decisions of a vehicle: ``se = √(Σ_b S_b²) / I``, where ``S_b`` is the sum of the
        per-decision scores ``∂ log p(0 | d)/∂β`` at β̂ over block ``b`` and ``I`` the
        observed information (with the prior's precision, as ``beta_se_``). Decisions of
        one block may depend on each other arbitrarily (a driver who keeps its choice for
        several 0.2-s decisions); blocks are taken as independent. With independent
        decisions it agrees with ``beta_se_`` up to noise.

        Parameters
        ----------
        block : int, default 10
            Decisions per block (10 = 2 s at one decision every 0.2 s); should exceed
            the length over which choices stay correlated.

        Returns
        -------
        ndarray of shape (n_vehicles,)
            Robust standard error of β̂ (NaN where β̂ is NaN). Like ``beta_se_`` it is
            only indicative at a bound of the support.
        """
        if not hasattr(self, "beta_"):
            raise InputError("MaxEntBetaEstimator is not fitted yet; call fit(features) first")
        if not (isinstance(block, int | np.integer) and block >= 1):
            raise InputError(f"block must be an integer >= 1, got {block!r}")
        dec, lam = self._decisions, self.lambda_
        beta = np.nan_to_num(self.beta_, nan=0.0)
        _, mean_c, _ = _decision_stats(dec, beta, lam, lam * dec.r1)
        score = -lam * mean_c  # ∂ log p(0 | d) / ∂β per decision
        veh = dec.vehicle
        n = dec.n_vehicles
        n_dec = np.bincount(veh, minlength=n)
        rank = np.arange(veh.size) - np.repeat(np.r_[0, np.cumsum(n_dec)[:-1]], n_dec)
        blk = rank // int(block)
        # decisions are sorted by vehicle and time: blocks are contiguous runs
        new = np.r_[True, (veh[1:] != veh[:-1]) | (blk[1:] != blk[:-1])]
        sums = np.bincount(np.cumsum(new) - 1, weights=score)
        meat = np.bincount(veh[new], weights=sums**2, minlength=n)
        n_blocks = np.bincount(veh[new], minlength=n)
        # small-sample correction G/(G−1) (CR1): the scores are taken at β̂, fitted to
        # the same blocks, which makes Σ S_b² too small by about that factor
        corr = n_blocks / np.maximum(n_blocks - 1, 1)
        info = self.beta_se_ ** -2.0
        out = np.sqrt(meat * corr) / info
        out[np.isnan(self.beta_)] = np.nan
        self.robust_blocks_ = n_blocks
        return out

    def robust_beta_interval(self, block: int = 10, level: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
        """Central interval of β from :meth:`robust_beta_se` with Student-t quantiles.

        With G blocks per vehicle the sandwich variance has about G − 1 degrees of
        freedom, so ``β̂ ± t_{G−1}(level)·se`` (a vehicle of a single block gets the
        normal quantile and its naive-looking interval).

        Returns
        -------
        lower, upper : ndarray of shape (n_vehicles,)
        """
        from scipy.stats import t as student_t

        se = self.robust_beta_se(block)
        if not 0 < level < 1:
            raise InputError(f"level must lie in (0, 1), got {level!r}")
        blocks = self.robust_blocks_
        df = np.where(blocks > 1, blocks - 1, np.inf).astype(float)
        q = student_t.ppf(0.5 + level / 2, df)
        return self.beta_ - q * se, self.beta_ + q * se

    def robust_lambda_se(self) -> float:
        """Standard error of λ̂ that stays honest when a driver's decisions are correlated.

        λ̂ is a function of sums over vehicles, so its cluster-robust (sandwich) variance
        takes each **vehicle** as one independent cluster, with any dependence between its
        decisions allowed: ``var = G/(G−1) · Σ_v ψ_v²`` over the G vehicles with
        decisions, ``ψ_v`` the vehicle's influence on λ̂. For the profile estimate
        ``ψ_v = S̃_v / Ĩ`` (:func:`_lambda_efficient_scores`: the vehicle's λ score with
        the part β explains removed, and the profile's information); for the split-panel
        jackknife ``2·λ̂ − ½(λ̂₁ + λ̂₂)`` it is the same combination of the full fit's and
        the two halves' influences, each at its own estimate. With independent
        decisions it agrees with the model-based ``lambda_se_`` up to noise; with a
        choice kept for ``m`` decisions the model-based one is about √m too small.

        Returns
        -------
        float
            Robust standard error of λ̂ (dimensionless, as λ); NaN when λ was given, not
            estimated, or fewer than two vehicles carry decisions.
        """
        if not hasattr(self, "beta_"):
            raise InputError("MaxEntBetaEstimator is not fitted yet; call fit(features) first")
        if self.lam is not None:
            return math.nan
        dec = self._decisions
        prior = None if self.prior is None else tuple(self.prior)
        jk = self._jackknife
        if jk is None:
            score, info = _lambda_efficient_scores(dec, self.beta_, self.lambda_, self.beta_se_ ** -2.0, prior)
            psi = score / info
        else:
            kw = dict(bounds=tuple(self.beta_bounds), prior=prior, max_iter=int(self.max_iter), tol=float(self.tol))
            parts = []
            for lam_p, rows in ((jk["profile"], None), (jk["halves"][0], np.flatnonzero(jk["early"])),
                                (jk["halves"][1], np.flatnonzero(~jk["early"]))):
                d = dec if rows is None else dec.subset(rows)
                sol = solve_betas(d, lam_p, **kw)
                info_bb = sol.info  # with the prior's precision, as beta_se_
                score, info = _lambda_efficient_scores(d, sol.beta, lam_p, info_bb, prior)
                parts.append(score / info)
            psi = 2.0 * parts[0] - 0.5 * (parts[1] + parts[2])
        used = self.n_decisions_ > 0
        g = int(used.sum())
        if g < 2 or not np.isfinite(psi[used]).all():
            return math.nan
        # each part's influences sum to ~0 at its estimate; centring keeps the residue out
        pv = psi[used] - psi[used].mean()
        return float(math.sqrt(g / (g - 1) * float(np.sum(pv**2))))

    # ------------------------------------------------------------------ output
    def to_frame(self):
        """Per-vehicle results as a pandas DataFrame (one row per vehicle).

        Returns
        -------
        pandas.DataFrame
            Columns ``recordingId``, ``trackId`` (int64), ``class`` (string), ``beta``,
            ``beta_se`` (float64), ``n_decisions`` (int64), ``identifiable``,
            ``converged``, ``finite_root``, ``at_bound`` (bool).
        """
        import pandas as pd

        if not hasattr(self, "beta_"):
            raise InputError("MaxEntBetaEstimator is not fitted yet; call fit(features) first")
        f = self._features
        return pd.DataFrame(
            {
                "recordingId": np.asarray(f.recording_id, dtype=np.int64),
                "trackId": np.asarray(f.track_id, dtype=np.int64),
                "class": pd.array(
                    np.asarray(f.vehicle_class, dtype=object).astype(str), dtype="string"
                ),
                "beta": self.beta_.astype(np.float64),
                "beta_se": self.beta_se_.astype(np.float64),
                "n_decisions": self.n_decisions_.astype(np.int64),
                "identifiable": self.identifiable_.astype(bool),
                "converged": self.converged_.astype(bool),
                "finite_root": self.finite_root_.astype(bool),
                "at_bound": self.at_bound_.astype(bool),
            }
        )

    def settings(self) -> dict[str, Any]:
        """Plain-data description of the estimator's settings (for provenance)."""
        return {
            "estimator": "MaxEntBetaEstimator",
            "lam": self.lam,
            "beta_bounds": list(self.beta_bounds),
            "prior": None if self.prior is None else list(self.prior),
            "max_iter": int(self.max_iter),
            "tol": float(self.tol),
            "lambda_bounds": list(self.lambda_bounds),
            "min_information": float(self.min_information),
            "information_at": self.information_at,
            "lambda_method": self.lambda_method,
            # the model used and its Σ [m²/s²] once fitted, the requested ones before
            "observation": getattr(self, "observation_", self.observation),
            "observation_cov": None if getattr(self, "observation_cov_", self.observation_cov) is None
            else np.round(np.asarray(getattr(self, "observation_cov_", self.observation_cov)), 8).tolist(),
        }
