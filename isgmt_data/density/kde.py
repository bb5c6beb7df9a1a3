"""One-dimensional Gaussian kernel density estimate of β, with boundary correction.

:class:`GaussianKDE` follows the scikit-learn estimator shape (``__init__`` stores the
parameters, :meth:`GaussianKDE.fit` learns ``samples_``, ``weights_``, ``bandwidth_`` …
and returns ``self``). Without a support it is exactly the density of
:class:`scipy.stats.gaussian_kde` for the same samples, weights and bandwidth.

Internally every variant is a finite mixture of normals with one common standard
deviation ``h`` (the bandwidth), restricted to ``[lo, hi]`` and divided by its mass
there:

- no support: one normal per sample, ``lo = -inf``, ``hi = +inf``, mass 1;
- ``boundary="reflect"``: per sample three normals, at ``x_i``, ``2·lo − x_i`` and
  ``2·hi − x_i`` (reflection about each finite end), restricted to the support and
  renormalised so that the mass inside is exactly 1 (the single reflection leaves a small
  deficit when ``h`` is not small against the support width; the division removes it);
- ``boundary="truncate"``: one normal per sample restricted to the support and divided
  by the total kernel mass inside (the KDE conditioned on the support).

So the density, the CDF, the moments (truncated-normal formulas), and exact sampling
(choose a component by its mass inside, then draw from that truncated normal) all come
from one representation, in closed form.
"""

from __future__ import annotations

import math
import numbers
import warnings
from typing import Any

import numpy as np
from scipy import special

from isgmt_data.errors import InputError, IsgmtError

__all__ = ["GaussianKDE", "NotFittedError", "se_weights"]

#: Upper bound on the number of (point, component) pairs held in memory at once while
#: evaluating; evaluation is chunked over points so memory stays ~ this × 8 bytes × 3.
_CHUNK_ELEMENTS = 2_000_000

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)

#: A reflected component whose centre is more than this many bandwidths outside the
#: support adds < exp(-800) relative density inside it (0 in float64): it is left out.
_REACH = 40.0
#: The "cv" search spans [h_scott / _CV_LOW, _CV_HIGH · h_scott].
_CV_LOW = 30.0
_CV_HIGH = 3.0


class NotFittedError(IsgmtError, ValueError, AttributeError):
    """An estimator was used before :meth:`fit` (like scikit-learn's ``NotFittedError``)."""


def _check_bandwidth(value: Any) -> None:
    if isinstance(value, str):
        if value not in ("scott", "silverman", "cv"):
            raise InputError(
                f"bandwidth={value!r} is not accepted; use 'scott', 'silverman', 'cv' "
                "or a positive number (kernel standard deviation in β units)"
            )
        return
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(
            f"bandwidth must be 'scott', 'silverman', 'cv' or a positive number, got {value!r}"
        )
    if not (math.isfinite(float(value)) and float(value) > 0):
        raise InputError(f"bandwidth must be a finite number > 0 (β units), got {value!r}")


def _check_support(value: Any) -> None:
    if value is None:
        return
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InputError(
            f"support must be None or a pair (lo, hi) of numbers, got {value!r}"
        ) from None
    if math.isnan(lo) or math.isnan(hi) or not lo < hi:
        raise InputError(f"support must satisfy lo < hi, got {value!r}")


def _check_boundary(value: Any) -> None:
    if value not in ("reflect", "truncate"):
        raise InputError(f"boundary must be 'reflect' or 'truncate', got {value!r}")


def _check_cv_grid(value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 5:
        raise InputError(f"cv_grid must be an integer >= 5, got {value!r}")


#: One declared table of the constructor parameters and their validators (scikit-learn's
#: ``_parameter_constraints`` idea): checked at the start of :meth:`GaussianKDE.fit`.
_PARAMETER_CONSTRAINTS = {
    "bandwidth": _check_bandwidth,
    "support": _check_support,
    "boundary": _check_boundary,
    "cv_grid": _check_cv_grid,
}


def _as_1d(X: Any, name: str = "X") -> np.ndarray:
    """Accept shape (n,) or (n, 1); return a float64 array of shape (n,)."""
    try:
        arr = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be numeric (β values), got {type(X).__name__}") from None
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise InputError(f"{name} must have shape (n,) or (n, 1), got shape {arr.shape}")
    return arr


def se_weights(beta_se: Any, bandwidth: float) -> np.ndarray:
    """Sample weights from the standard errors of the β estimates.

    ``w_i ∝ 1 / (se_i² + h²)``: a sample whose estimate is as uncertain as the kernel is
    wide counts half as much as an exact one; ``h`` keeps precise estimates from
    dominating (and the weights finite when ``se = 0``). Missing / non-finite standard
    errors get the smallest weight of the others (if there are none, all weights are 1).

    Parameters
    ----------
    beta_se : array-like of shape (n,)
        Standard errors of β̂ (β units).
    bandwidth : float
        Kernel standard deviation ``h`` (β units), typically a pilot bandwidth fitted
        without weights.

    Returns
    -------
    ndarray of shape (n,)
        Positive weights normalised to sum to 1.
    """
    se = _as_1d(beta_se, "beta_se")
    if not (math.isfinite(bandwidth) and bandwidth > 0):
        raise InputError(f"bandwidth must be > 0 to form SE weights, got {bandwidth}")
    ok = np.isfinite(se) & (se >= 0)
    w = np.ones_like(se)
    if ok.any():
        w[ok] = 1.0 / (se[ok] ** 2 + bandwidth**2)
        w[~ok] = w[ok].min()
    return w / w.sum()


def _log_ndtr_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """log(Φ(b) − Φ(a)) for a ≤ b, accurate in both tails (elementwise)."""
    # In the upper tail Φ(b) − Φ(a) = Φ(−a) − Φ(−b); evaluate on the side where the
    # difference is taken of small numbers, so it does not cancel to 0.
    flip = a > 0
    lo = np.where(flip, -b, a)
    hi = np.where(flip, -a, b)
    la = special.log_ndtr(lo)
    lb = special.log_ndtr(hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = lb + np.log1p(-np.exp(la - lb))
    return np.where(hi > lo, out, -np.inf)


def _exp_clamped(a: np.ndarray) -> np.ndarray:
    """``exp(max(a, -700))`` in place of ``a``.

    Without the clamp, exp of arguments below ~-708 yields subnormal numbers, which
    make exp and the following BLAS product 10-100x slower; e^-700 ≈ 1e-304 is
    negligible next to any sum that is not itself redone in log space.
    """
    np.maximum(a, -700.0, out=a)
    return np.exp(a, out=a)


def _components(
    x: np.ndarray, lo: float, hi: float, boundary: str, reach: float
) -> tuple[np.ndarray, np.ndarray]:
    """Kernel centres of the mixture and the sample each belongs to, shapes (K,).

    The samples themselves, then (``boundary="reflect"``) their mirror images about each
    finite end, for the samples within ``reach`` of that end only.
    """
    idx = np.arange(x.size)
    centers, owner = [x], [idx]
    if boundary == "reflect":
        for edge in (lo, hi):
            if math.isfinite(edge):
                near = np.abs(x - edge) <= reach
                centers.append(2.0 * edge - x[near])
                owner.append(idx[near])
    return np.concatenate(centers), np.concatenate(owner)


class GaussianKDE:
    """Gaussian kernel density estimate in one dimension (β), optionally on a support.

    Parameters
    ----------
    bandwidth : {"scott", "silverman", "cv"} or float, default="scott"
        ``"scott"`` / ``"silverman"``: scipy's rules with the effective sample size
        ``n_eff = 1/Σw²`` of the normalised weights — kernel std
        ``h = factor · σ̂_w``, with ``factor = n_eff^(-1/5)`` (Scott) or
        ``(3·n_eff/4)^(-1/5)`` (Silverman) and ``σ̂_w`` the weighted standard deviation
        (``numpy.cov(aweights=w)``). ``"cv"``: maximise the weighted leave-one-out
        log-likelihood (with the boundary correction) over ``h`` — a log-spaced grid
        from ``h_scott/30`` to ``3·h_scott`` then a bounded scalar search around the best
        grid point. A float: the kernel standard deviation ``h`` itself, in β units
        (note: scipy's scalar ``bw_method`` is a *factor* on σ̂_w instead).
    support : (float, float) or None, default=None
        ``[lo, hi]`` outside which the density is 0 (β units; ±inf allowed for a
        one-sided support). None: the whole real line (plain KDE).
    boundary : {"reflect", "truncate"}, default="reflect"
        Boundary correction at the finite ends of ``support`` (see the module docstring).
    cv_grid : int, default=25
        Number of grid points of the ``"cv"`` search before its refinement.

    Attributes
    ----------
    samples_ : ndarray of shape (n,)
        The fitted β samples.
    weights_ : ndarray of shape (n,)
        Sample weights, normalised to sum to 1.
    bandwidth_ : float
        Kernel standard deviation ``h`` (β units).
    n_eff_ : float
        Effective sample size ``1/Σ weights_²`` (Kish).
    support_ : tuple of float
        ``(lo, hi)``; ``(-inf, inf)`` when no support was given.
    cv_log_likelihood_ : float or None
        Weighted mean leave-one-out log-likelihood at ``bandwidth_`` (``"cv"`` only).

    Examples
    --------
    >>> import numpy as np
    >>> beta = np.random.default_rng(0).normal(0.7, 0.6, 500)
    >>> kde = GaussianKDE(support=(-1, 3)).fit(beta.clip(-1, 3))
    >>> round(float(kde.cdf(3.0)), 6)
    1.0
    """

    def __init__(
        self,
        bandwidth: str | float = "scott",
        support: tuple[float, float] | None = None,
        boundary: str = "reflect",
        cv_grid: int = 25,
    ) -> None:
        self.bandwidth = bandwidth
        self.support = support
        self.boundary = boundary
        self.cv_grid = cv_grid

    # ------------------------------------------------------------------ parameters
    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The constructor parameters (scikit-learn convention)."""
        return {k: getattr(self, k) for k in _PARAMETER_CONSTRAINTS}

    def set_params(self, **params: Any) -> GaussianKDE:
        """Set constructor parameters; returns ``self`` (scikit-learn convention)."""
        for k, v in params.items():
            if k not in _PARAMETER_CONSTRAINTS:
                raise InputError(
                    f"GaussianKDE has no parameter {k!r}; valid: {sorted(_PARAMETER_CONSTRAINTS)}"
                )
            setattr(self, k, v)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"GaussianKDE({args})"

    def _validate_params(self) -> None:
        for name, check in _PARAMETER_CONSTRAINTS.items():
            check(getattr(self, name))

    # ------------------------------------------------------------------ fitting
    def fit(self, X: Any, y: Any = None, sample_weight: Any = None) -> GaussianKDE:
        """Fit the density to the samples ``X``.

        Parameters
        ----------
        X : array-like of shape (n,) or (n, 1)
            β samples. Must be finite and, with a support, inside it.
        y : None
            Ignored (scikit-learn API).
        sample_weight : array-like of shape (n,), optional
            Non-negative weights (normalised internally); None: equal weights.

        Returns
        -------
        self : GaussianKDE
        """
        self._validate_params()
        x = _as_1d(X)
        if x.size == 0:
            raise InputError("cannot fit a KDE to 0 samples; give at least 2 finite β values")
        if not np.isfinite(x).all():
            bad = int((~np.isfinite(x)).sum())
            raise InputError(f"X has {bad} non-finite value(s) (NaN/inf); drop them before fitting")
        if sample_weight is None:
            w = np.full(x.size, 1.0 / x.size)
        else:
            w = _as_1d(sample_weight, "sample_weight")
            if w.shape != x.shape:
                raise InputError(
                    f"sample_weight has shape {w.shape} but X has {x.size} samples; give one weight per sample"
                )
            if not np.isfinite(w).all() or (w < 0).any() or not w.sum() > 0:
                raise InputError("sample_weight must be finite, >= 0 and not all 0")
            w = w / w.sum()
        lo, hi = (-math.inf, math.inf) if self.support is None else tuple(map(float, self.support))
        outside = (x < lo) | (x > hi)
        if outside.any():
            raise InputError(
                f"{int(outside.sum())} of {x.size} samples lie outside the support [{lo}, {hi}] "
                f"(e.g. {x[outside][0]:g}); drop them or widen the support"
            )
        # Zero-weight samples contribute nothing; dropping them keeps arrays small and
        # makes the LOO criterion ignore them.
        keep = w > 0
        x, w = x[keep], w[keep]
        n_eff = 1.0 / float(np.sum(w**2))

        if isinstance(self.bandwidth, str):
            sigma = self._weighted_std(x, w)
            if self.bandwidth == "silverman":
                h = (n_eff * 3.0 / 4.0) ** (-1.0 / 5.0) * sigma
            else:
                h = n_eff ** (-1.0 / 5.0) * sigma
        else:
            h = float(self.bandwidth)

        self._set_fitted(x, w, h, (lo, hi))
        self.cv_log_likelihood_ = None
        if self.bandwidth == "cv":
            h_cv, ll = self._cv_bandwidth(h)
            self._set_fitted(x, w, h_cv, (lo, hi))
            self.cv_log_likelihood_ = ll
        return self

    @staticmethod
    def _weighted_std(x: np.ndarray, w: np.ndarray) -> float:
        if x.size < 2:
            raise InputError(
                f"a rule-of-thumb bandwidth needs at least 2 samples, got {x.size}; "
                "give more samples or a numeric bandwidth"
            )
        # numpy.cov(bias=False, aweights=w) as scipy does: divide by 1 − Σw² (w normalised).
        mean = float(np.sum(w * x))
        denom = 1.0 - float(np.sum(w**2))
        var = float(np.sum(w * (x - mean) ** 2)) / denom if denom > 0 else 0.0
        if not var > 0:
            raise InputError(
                "all β samples are identical, so a rule-of-thumb bandwidth is 0; "
                "give a numeric bandwidth"
            )
        return math.sqrt(var)

    def _set_fitted(
        self, x: np.ndarray, w: np.ndarray, h: float, support: tuple[float, float]
    ) -> None:
        """Set the learned attributes and the mixture representation (used by load too)."""
        lo, hi = support
        self.samples_ = x
        self.weights_ = w
        self.bandwidth_ = float(h)
        self.n_eff_ = 1.0 / float(np.sum(w**2))
        self.support_ = (lo, hi)
        self._centers, owner = _components(x, lo, hi, self.boundary, reach=_REACH * h)
        comp_w = w[owner]
        if math.isfinite(lo) or math.isfinite(hi):
            log_mass_in = _log_ndtr_diff((lo - self._centers) / h, (hi - self._centers) / h)
            log_norm = special.logsumexp(np.log(comp_w) + log_mass_in)
        else:
            log_mass_in = np.zeros_like(self._centers)
            log_norm = 0.0
        self._comp_logw = np.log(comp_w) - log_norm
        self._comp_log_mass = log_mass_in
        self._log_norm = float(log_norm)

    def _check_fitted(self) -> None:
        if not hasattr(self, "bandwidth_"):
            raise NotFittedError(
                "this GaussianKDE is not fitted yet; call fit(X) first (or load_kde(path))"
            )

    # ------------------------------------------------------------------ CV bandwidth
    def _loo_log_likelihood(self, h: float) -> float:
        """Weighted mean leave-one-out log-likelihood of the samples at bandwidth ``h``."""
        return float(self._loo_scores(np.array([h]))[0])

    def _loo_scores(self, hs: np.ndarray) -> np.ndarray:
        """Weighted mean LOO log-likelihood for each bandwidth in ``hs``, shape (len(hs),).

        ``log p_{-i}(x_i)`` with the boundary correction of the estimator: the density
        without sample ``i``'s components (itself and its reflections), renormalised by
        the mass inside the support of the remaining components. The squared distances of
        a chunk of points are computed once and reused for every ``h``; each ``h`` then
        costs one exp and one matrix-vector product.
        """
        x, w = self.samples_, self.weights_
        lo, hi = self.support_
        n = x.size
        centers, owner = _components(x, lo, hi, self.boundary, reach=_REACH * float(hs.max()))
        comp_w = w[owner]
        bounded = math.isfinite(lo) or math.isfinite(hi)
        d2_own = (x[owner] - centers) ** 2
        totals, own_mass, own_kernel = [], [], []
        for h in hs:
            if bounded:
                mass = np.exp(_log_ndtr_diff((lo - centers) / h, (hi - centers) / h))
            else:
                mass = np.ones_like(centers)
            totals.append(float(comp_w @ mass))
            own_mass.append(np.bincount(owner, comp_w * mass, minlength=n))
            own_kernel.append(
                np.bincount(owner, comp_w * np.exp(-0.5 * d2_own / h**2), minlength=n)
            )
        ll = np.empty((hs.size, n))
        step = max(1, _CHUNK_ELEMENTS // centers.size)
        for s in range(0, n, step):
            d2 = (x[s : s + step, None] - centers[None, :]) ** 2
            for j, h in enumerate(hs):
                num = _exp_clamped(d2 * (-0.5 / h**2)) @ comp_w - own_kernel[j][s : s + step]
                den = totals[j] - own_mass[j][s : s + step]
                # Floors guard log(0) for an isolated sample at a tiny h (a very low
                # score, which is the right verdict for that h).
                ll[j, s : s + step] = (
                    np.log(np.maximum(num, 1e-300))
                    - math.log(h)
                    - _LOG_SQRT_2PI
                    - np.log(np.maximum(den, 1e-300))
                )
        return ll @ w

    def _cv_bandwidth(self, h_ref: float) -> tuple[float, float]:
        """Bandwidth maximising the LOO likelihood: log grid, then bounded Brent."""
        from scipy.optimize import minimize_scalar

        if self.samples_.size < 3:
            raise InputError(
                f"bandwidth='cv' needs at least 3 samples with weight > 0, got {self.samples_.size}"
            )
        log_grid = np.linspace(
            math.log(h_ref / _CV_LOW), math.log(_CV_HIGH * h_ref), int(self.cv_grid)
        )
        scores = self._loo_scores(np.exp(log_grid))
        i = int(np.nanargmax(scores))
        n_tied = int(self.samples_.size - np.unique(self.samples_).size)
        if i == 0 or n_tied > 0.01 * self.samples_.size:
            # Likelihood CV degenerates when samples repeat (e.g. β̂ clipped at a bound):
            # each tied pair's LOO likelihood grows without limit as h → 0.
            where = "the smallest bandwidth searched" if i == 0 else "its bandwidth"
            warnings.warn(
                f"bandwidth='cv': {n_tied} of {self.samples_.size} samples repeat a value, "
                f"which biases likelihood CV towards h → 0 (it chose {where}); "
                "consider 'scott' or a numeric bandwidth",
                UserWarning,
                stacklevel=3,
            )
        a = log_grid[max(i - 1, 0)]
        b = log_grid[min(i + 1, log_grid.size - 1)]
        res = minimize_scalar(
            lambda g: -self._loo_log_likelihood(math.exp(g)),
            bounds=(a, b),
            method="bounded",
            options={"xatol": 1e-3},
        )
        if res.success and -res.fun >= scores[i]:
            return math.exp(float(res.x)), float(-res.fun)
        return math.exp(float(log_grid[i])), float(scores[i])

    # ------------------------------------------------------------------ evaluation
    def score_samples(self, X: Any) -> np.ndarray:
        """Log density at each point (``-inf`` outside the support).

        Parameters
        ----------
        X : array-like of shape (m,) or (m, 1)
            β values.

        Returns
        -------
        ndarray of shape (m,)
            ``log p(x)``.
        """
        self._check_fitted()
        x = _as_1d(X)
        h = self.bandwidth_
        out = np.empty(x.size)
        step = max(1, _CHUNK_ELEMENTS // self._centers.size)
        comp_w = np.exp(self._comp_logw)
        scale = -0.5 / (h * h)
        for s in range(0, x.size, step):
            xs = x[s : s + step]
            # In-place passes over one (rows, K) buffer: d, d², −d²/2h², exp.
            a = np.subtract.outer(xs, self._centers)
            np.multiply(a, a, out=a)
            np.multiply(a, scale, out=a)
            # Sum of exponentials first (what scipy computes, and a fast mat-vec); only
            # rows whose sum underflows are redone in log space, so far-tail log
            # densities stay finite (importance ratios need them).
            chunk = np.log(_exp_clamped(a) @ comp_w)
            tiny = chunk < -600.0
            if tiny.any():
                d2 = np.subtract.outer(xs[tiny], self._centers) ** 2
                chunk[tiny] = special.logsumexp(self._comp_logw[None, :] + scale * d2, axis=1)
            out[s : s + step] = chunk
        out -= math.log(h) + _LOG_SQRT_2PI
        lo, hi = self.support_
        out[(x < lo) | (x > hi)] = -np.inf
        out[np.isnan(x)] = np.nan
        return out

    def score(self, X: Any, y: Any = None) -> float:
        """Total log-likelihood of ``X`` (sum of :meth:`score_samples`, as scikit-learn)."""
        return float(np.sum(self.score_samples(X)))

    def logpdf(self, x: Any) -> np.ndarray:
        """Log density, shape of ``x`` (1-D) preserved; alias of :meth:`score_samples`."""
        return self.score_samples(x)

    def pdf(self, x: Any) -> np.ndarray:
        """Density ``p(x)`` [1/β unit], shape (m,)."""
        return np.exp(self.score_samples(x))

    __call__ = pdf

    def cdf(self, x: Any) -> np.ndarray:
        """Cumulative distribution ``P(β ≤ x)``, shape (m,)."""
        self._check_fitted()
        x = _as_1d(x)
        lo, hi = self.support_
        h = self.bandwidth_
        xc = np.clip(x, lo, hi)
        out = np.empty(x.size)
        step = max(1, _CHUNK_ELEMENTS // self._centers.size)
        wl = np.exp(self._comp_logw)
        a = special.ndtr((lo - self._centers) / h) if math.isfinite(lo) else 0.0
        for s in range(0, x.size, step):
            b = special.ndtr((xc[s : s + step, None] - self._centers[None, :]) / h)
            out[s : s + step] = np.sum(wl[None, :] * (b - a), axis=1)
        out = np.clip(out, 0.0, 1.0)
        out[x >= hi] = 1.0
        out[x < lo] = 0.0
        out[np.isnan(x)] = np.nan
        return out

    def ppf(self, q: Any) -> np.ndarray:
        """Quantile function (inverse CDF), to ~1e-10 in probability.

        The CDF and density are tabulated once (cached, 4097 points over the mass
        range); a quantile is the root of the cubic Hermite interpolant in its cell
        (Newton on the cubic, no KDE evaluations), polished by one Newton step on the
        exact CDF. So a call costs one CDF and one density evaluation.

        Parameters
        ----------
        q : array-like of shape (m,)
            Probabilities in [0, 1].

        Returns
        -------
        ndarray of shape (m,)
        """
        self._check_fitted()
        q = _as_1d(q, "q")
        if np.any((q < 0) | (q > 1)) or np.isnan(q).any():
            raise InputError("quantile probabilities must lie in [0, 1]")
        table = getattr(self, "_cdf_table", None)
        if table is None or table[0] != self.bandwidth_:
            lo, hi = self._mass_range()
            xg = np.linspace(lo, hi, 4097)
            table = (self.bandwidth_, xg, np.maximum.accumulate(self.cdf(xg)), self.pdf(xg))
            self._cdf_table = table
        _, xg, cg, pg = table
        j = np.clip(np.searchsorted(cg, q, side="left") - 1, 0, xg.size - 2)
        x0, x1 = xg[j], xg[j + 1]
        c0, c1, p0, p1 = cg[j], cg[j + 1], pg[j], pg[j + 1]
        dx = x1 - x0
        span = c1 - c0
        t = np.clip(np.where(span > 0, (q - c0) / np.where(span > 0, span, 1.0), 0.5), 0, 1)
        for _ in range(5):
            t2, t3 = t * t, t * t * t
            f = (
                (2 * t3 - 3 * t2 + 1) * c0
                + (t3 - 2 * t2 + t) * dx * p0
                + (-2 * t3 + 3 * t2) * c1
                + (t3 - t2) * dx * p1
                - q
            )
            df = (6 * t2 - 6 * t) * c0 + (3 * t2 - 4 * t + 1) * dx * p0
            df += (-6 * t2 + 6 * t) * c1 + (3 * t2 - 2 * t) * dx * p1
            t = np.clip(t - np.where(df > 0, f / np.where(df > 0, df, 1.0), 0.0), 0.0, 1.0)
        x = x0 + t * dx
        dens = self.pdf(x)
        step = np.where(dens > 0, (self.cdf(x) - q) / np.where(dens > 0, dens, 1.0), 0.0)
        x = np.clip(x - step, x0, x1)
        lo_s, hi_s = self.support_
        # The ends: the support's where finite, else where the tabulated mass ends.
        x = np.where(q <= 0, lo_s if math.isfinite(lo_s) else float(xg[0]), x)
        return np.where(q >= 1, hi_s if math.isfinite(hi_s) else float(xg[-1]), x)

    def quantiles(self, probs: Any = (0.05, 0.25, 0.5, 0.75, 0.95)) -> np.ndarray:
        """Quantiles at ``probs`` (see :meth:`ppf`)."""
        return self.ppf(probs)

    def _mass_range(self) -> tuple[float, float]:
        """An interval holding all mass of the density up to ~1e-15 (finite)."""
        lo, hi = self.support_
        pad = 9.0 * self.bandwidth_
        lo = max(lo, float(self.samples_.min()) - pad)
        hi = min(hi, float(self.samples_.max()) + pad)
        return lo, hi

    def _moments(self) -> tuple[float, float]:
        """Mean and second moment from the truncated-normal formulas of the components."""
        c, h = self._centers, self.bandwidth_
        lo, hi = self.support_
        w = np.exp(self._comp_logw)
        al = (lo - c) / h
        be = (hi - c) / h
        mass = np.exp(self._comp_log_mass)
        phi_a = np.where(np.isfinite(al), np.exp(-0.5 * np.where(np.isfinite(al), al, 0) ** 2), 0.0)
        phi_b = np.where(np.isfinite(be), np.exp(-0.5 * np.where(np.isfinite(be), be, 0) ** 2), 0.0)
        phi_a, phi_b = phi_a / math.sqrt(2 * math.pi), phi_b / math.sqrt(2 * math.pi)
        # ∫_α^β z φ = φ(α) − φ(β);  ∫_α^β z² φ = mass + αφ(α) − βφ(β)  (0·∞ terms are 0).
        m1 = phi_a - phi_b
        aphi = np.where(np.isfinite(al), np.where(np.isfinite(al), al, 0) * phi_a, 0.0)
        bphi = np.where(np.isfinite(be), np.where(np.isfinite(be), be, 0) * phi_b, 0.0)
        m2 = mass + aphi - bphi
        # A component much wider than the support (--bandwidth 1e6) sees a window [α, β]
        # near 0, where φ(α) − φ(β) and mass + αφ(α) − βφ(β) cancel to rounding noise; its
        # φ is smooth there, so Gauss–Legendre quadrature gives the moments directly.
        narrow = np.isfinite(al) & np.isfinite(be) & (be - al < 0.5)
        if narrow.any():
            t, gw = np.polynomial.legendre.leggauss(16)
            half = 0.5 * (be[narrow] - al[narrow])[:, None]
            z = half * t + 0.5 * (be[narrow] + al[narrow])[:, None]
            f = half * gw * np.exp(-0.5 * z * z) / math.sqrt(2 * math.pi)
            mass, m1, m2 = mass.copy(), m1.copy(), m2.copy()
            mass[narrow], m1[narrow], m2[narrow] = f.sum(1), (f * z).sum(1), (f * z * z).sum(1)
        mean = float(np.sum(w * (c * mass + h * m1)))
        second = float(np.sum(w * (c * c * mass + 2 * c * h * m1 + h * h * m2)))
        return mean, second

    def mean(self) -> float:
        """Mean of the density (β units), exact."""
        self._check_fitted()
        return self._moments()[0]

    def var(self) -> float:
        """Variance of the density (β² units), exact."""
        self._check_fitted()
        mean, second = self._moments()
        return max(second - mean * mean, 0.0)

    def std(self) -> float:
        """Standard deviation of the density (β units), exact."""
        return math.sqrt(self.var())

    def mode(self) -> float:
        """Location of the highest density (β): fine grid, then bounded refinement."""
        from scipy.optimize import minimize_scalar

        self._check_fitted()
        lo, hi = self._mass_range()
        n_grid = int(min(20001, max(2001, 20 * (hi - lo) / self.bandwidth_)))
        grid = np.linspace(lo, hi, n_grid)
        i = int(np.argmax(self.logpdf(grid)))
        a, b = grid[max(i - 1, 0)], grid[min(i + 1, n_grid - 1)]
        res = minimize_scalar(
            lambda t: -float(self.logpdf([t])[0]),
            bounds=(a, b),
            method="bounded",
            options={"xatol": 1e-10},
        )
        best = (
            float(res.x)
            if res.success and -res.fun >= self.logpdf([grid[i]])[0]
            else float(grid[i])
        )
        return best

    # ------------------------------------------------------------------ sampling
    def sample(self, n_samples: int = 1, random_state: Any = None) -> np.ndarray:
        """Draw from the density (exactly; inside the support).

        Parameters
        ----------
        n_samples : int, default=1
        random_state : int, numpy.random.Generator or None
            Seed or generator (``numpy.random.default_rng(random_state)``).

        Returns
        -------
        ndarray of shape (n_samples,)
            β values.
        """
        self._check_fitted()
        if (
            isinstance(n_samples, bool)
            or not isinstance(n_samples, numbers.Integral)
            or n_samples < 0
        ):
            raise InputError(f"n_samples must be an integer >= 0, got {n_samples!r}")
        rng = np.random.default_rng(random_state)
        lo, hi = self.support_
        h = self.bandwidth_
        p = np.exp(self._comp_logw + self._comp_log_mass)
        comp = rng.choice(p.size, size=int(n_samples), p=p / p.sum())
        c = self._centers[comp]
        if not (math.isfinite(lo) or math.isfinite(hi)):
            return c + h * rng.standard_normal(int(n_samples))
        from scipy.stats import truncnorm

        a = (lo - c) / h
        b = (hi - c) / h
        out = truncnorm.rvs(a, b, loc=c, scale=h, random_state=rng)
        return np.clip(np.atleast_1d(out).astype(np.float64), lo, hi)

    # ------------------------------------------------------------------ misc
    def grid(self, n: int = 512) -> tuple[np.ndarray, np.ndarray]:
        """The density on ``n`` evenly spaced points over the support (or the mass range).

        Returns
        -------
        x, density : ndarray of shape (n,)
        """
        self._check_fitted()
        lo, hi = self._mass_range()
        x = np.linspace(lo, hi, int(n))
        return x, self.pdf(x)
