"""Closed-form densities of β with the interface of the KDE, and the ``--natural`` specs.

The training stage uses these as the naturalistic density ``p_nat``, the training density
``p_train`` and the cross-entropy proposals, so ``logpdf`` is exact and vectorised (a
mixture's via ``logsumexp``). Every density here, and :class:`~isgmt_data.density.kde.
GaussianKDE`, offers::

    logpdf(x) -> (m,)   pdf(x) -> (m,)   cdf(x) -> (m,)   ppf(q) -> (m,)
    sample(n, random_state=None) -> (n,)   mean() -> float   std() -> float
    support -> (lo, hi)   spec -> str (the spec string, where one exists)

Spec strings (what ``--natural`` accepts besides a ``.pkl`` path)::

    normal:MU,SIGMA                 N(MU, SIGMA²)
    uniform:LO,HI                   U(LO, HI)
    truncnormal:MU,SIGMA,LO,HI      N(MU, SIGMA²) restricted to [LO, HI], renormalised
    mixture:MU1,S1;MU2,S2[;...]     equal-weight mixture of normals
    mixture:MU1,S1,W1;MU2,S2,W2     mixture of normals with weights W (normalised)
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from scipy import special

from isgmt_data._validate import check_finite, check_int, check_positive
from isgmt_data.density.kde import _as_1d, _log_ndtr_diff
from isgmt_data.errors import InputError, MissingInputError

__all__ = [
    "Density",
    "Mixture",
    "Normal",
    "NormalMixture",
    "TruncNormal",
    "Uniform",
    "load_density",
    "parse_spec",
    "SPEC_FORMS",
    "tv_distance",
]

#: The accepted spec forms, quoted in every parse error.
SPEC_FORMS = (
    "normal:MU,SIGMA | uniform:LO,HI | truncnormal:MU,SIGMA,LO,HI | "
    "mixture:MU1,S1;MU2,S2[;...] (optionally MU,S,WEIGHT per component) | a kde.pkl path"
)

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


@runtime_checkable
class Density(Protocol):
    """What the training stage needs from a density of β (KDE or closed form)."""

    def logpdf(self, x: Any) -> np.ndarray: ...
    def pdf(self, x: Any) -> np.ndarray: ...
    def cdf(self, x: Any) -> np.ndarray: ...
    def ppf(self, q: Any) -> np.ndarray: ...
    def sample(self, n_samples: int = 1, random_state: Any = None) -> np.ndarray: ...
    def mean(self) -> float: ...
    def std(self) -> float: ...


def _rng(random_state: Any) -> np.random.Generator:
    return np.random.default_rng(random_state)


def _check_n(n: Any) -> int:
    return check_int("n_samples", n, 0)


def _fmt(v: float) -> str:
    return repr(float(v))


class _Base:
    """Shared helpers: pdf from logpdf, repr from spec."""

    def pdf(self, x: Any) -> np.ndarray:
        """Density at ``x`` [1/β unit], shape (m,)."""
        return np.exp(self.logpdf(x))

    __call__ = pdf

    def var(self) -> float:
        """Variance (β² units)."""
        return self.std() ** 2

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.spec!r})"

    def __eq__(self, other: object) -> bool:
        return type(self) is type(other) and self.spec == other.spec  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash((type(self).__name__, self.spec))


class Normal(_Base):
    """Normal density ``N(mu, sigma²)`` of β.

    Parameters
    ----------
    mu : float
        Mean (β units).
    sigma : float
        Standard deviation (β units), > 0.
    """

    def __init__(self, mu: float, sigma: float) -> None:
        self.mu = check_finite("mu", mu)
        self.sigma = check_positive("sigma", sigma)
        self.support = (-math.inf, math.inf)

    @property
    def spec(self) -> str:
        return f"normal:{_fmt(self.mu)},{_fmt(self.sigma)}"

    def logpdf(self, x: Any) -> np.ndarray:
        """Log density, shape (m,)."""
        z = (_as_1d(x) - self.mu) / self.sigma
        return -0.5 * z * z - math.log(self.sigma) - _LOG_SQRT_2PI

    def cdf(self, x: Any) -> np.ndarray:
        """``P(β ≤ x)``, shape (m,)."""
        return special.ndtr((_as_1d(x) - self.mu) / self.sigma)

    def ppf(self, q: Any) -> np.ndarray:
        """Quantile function, shape (m,)."""
        return self.mu + self.sigma * special.ndtri(_as_1d(q, "q"))

    def sample(self, n_samples: int = 1, random_state: Any = None) -> np.ndarray:
        """``n_samples`` draws, shape (n_samples,)."""
        return _rng(random_state).normal(self.mu, self.sigma, _check_n(n_samples))

    def mean(self) -> float:
        return self.mu

    def std(self) -> float:
        return self.sigma


class Uniform(_Base):
    """Uniform density ``U(lo, hi)`` of β.

    Parameters
    ----------
    lo, hi : float
        Bounds (β units), ``lo < hi``.
    """

    def __init__(self, lo: float, hi: float) -> None:
        self.lo = check_finite("lo", lo)
        self.hi = check_finite("hi", hi)
        if not self.lo < self.hi:
            raise InputError(f"uniform needs lo < hi, got lo={lo}, hi={hi}")
        self.support = (self.lo, self.hi)

    @property
    def spec(self) -> str:
        return f"uniform:{_fmt(self.lo)},{_fmt(self.hi)}"

    def logpdf(self, x: Any) -> np.ndarray:
        x = _as_1d(x)
        inside = (x >= self.lo) & (x <= self.hi)
        out = np.where(inside, -math.log(self.hi - self.lo), -np.inf)
        out[np.isnan(x)] = np.nan
        return out

    def cdf(self, x: Any) -> np.ndarray:
        return np.clip((_as_1d(x) - self.lo) / (self.hi - self.lo), 0.0, 1.0)

    def ppf(self, q: Any) -> np.ndarray:
        return self.lo + (self.hi - self.lo) * _as_1d(q, "q")

    def sample(self, n_samples: int = 1, random_state: Any = None) -> np.ndarray:
        return _rng(random_state).uniform(self.lo, self.hi, _check_n(n_samples))

    def mean(self) -> float:
        return 0.5 * (self.lo + self.hi)

    def std(self) -> float:
        return (self.hi - self.lo) / math.sqrt(12.0)


class TruncNormal(_Base):
    """``N(mu, sigma²)`` restricted to ``[lo, hi]`` and renormalised.

    Parameters
    ----------
    mu, sigma : float
        Location and scale of the parent normal (β units), ``sigma > 0``.
    lo, hi : float
        Bounds (β units), ``lo < hi``; ±inf allowed.
    """

    def __init__(self, mu: float, sigma: float, lo: float, hi: float) -> None:
        self.mu = check_finite("mu", mu)
        self.sigma = check_positive("sigma", sigma)
        try:
            self.lo, self.hi = float(lo), float(hi)
        except (TypeError, ValueError):
            raise InputError(f"truncnormal bounds must be numbers, got {lo!r}, {hi!r}") from None
        if math.isnan(self.lo) or math.isnan(self.hi) or not self.lo < self.hi:
            raise InputError(f"truncnormal needs lo < hi, got lo={lo}, hi={hi}")
        self._a = (self.lo - self.mu) / self.sigma
        self._b = (self.hi - self.mu) / self.sigma
        self._log_mass = float(_log_ndtr_diff(np.array(self._a), np.array(self._b)))
        if not math.isfinite(self._log_mass):
            raise InputError(
                f"truncnormal:{mu},{sigma},{lo},{hi} has no mass inside [lo, hi] in float64"
            )
        self.support = (self.lo, self.hi)

    @property
    def spec(self) -> str:
        return f"truncnormal:{_fmt(self.mu)},{_fmt(self.sigma)},{_fmt(self.lo)},{_fmt(self.hi)}"

    def logpdf(self, x: Any) -> np.ndarray:
        x = _as_1d(x)
        z = (x - self.mu) / self.sigma
        out = -0.5 * z * z - math.log(self.sigma) - _LOG_SQRT_2PI - self._log_mass
        out = np.where((x >= self.lo) & (x <= self.hi), out, -np.inf)
        out[np.isnan(x)] = np.nan
        return out

    def cdf(self, x: Any) -> np.ndarray:
        x = _as_1d(x)
        z = (np.clip(x, self.lo, self.hi) - self.mu) / self.sigma
        lc = _log_ndtr_diff(np.full(x.shape, self._a), z)
        return np.clip(np.exp(lc - self._log_mass), 0.0, 1.0)

    def _scipy(self):
        from scipy.stats import truncnorm

        return truncnorm(self._a, self._b, loc=self.mu, scale=self.sigma)

    def ppf(self, q: Any) -> np.ndarray:
        return np.asarray(self._scipy().ppf(_as_1d(q, "q")), dtype=np.float64)

    def sample(self, n_samples: int = 1, random_state: Any = None) -> np.ndarray:
        n = _check_n(n_samples)
        out = self._scipy().rvs(size=n, random_state=_rng(random_state))
        return np.clip(np.asarray(out, dtype=np.float64), self.lo, self.hi)

    def mean(self) -> float:
        return float(self._scipy().mean())

    def std(self) -> float:
        return float(self._scipy().std())


def _normalise_weights(weights: Any, k: int) -> np.ndarray:
    if weights is None:
        return np.full(k, 1.0 / k)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.size != k:
        raise InputError(f"mixture has {k} components but {w.size} weights")
    if not np.isfinite(w).all() or (w < 0).any() or not w.sum() > 0:
        raise InputError(f"mixture weights must be finite, >= 0 and not all 0, got {list(w)}")
    return w / w.sum()


class NormalMixture(_Base):
    """Finite mixture of normals ``Σ_k w_k N(mu_k, sigma_k²)`` (vectorised over components).

    Parameters
    ----------
    mus : sequence of float, length K
        Component means (β units).
    sigmas : float or sequence of float, length K
        Component standard deviations (β units), > 0. A scalar applies to all.
    weights : sequence of float, length K, optional
        Non-negative weights, normalised internally; None: equal weights (1/K).
    """

    def __init__(self, mus: Sequence[float], sigmas: Any, weights: Any = None) -> None:
        mu = np.asarray(mus, dtype=np.float64).reshape(-1)
        if mu.size == 0:
            raise InputError("a mixture needs at least one component")
        sig = np.broadcast_to(np.asarray(sigmas, dtype=np.float64), mu.shape).astype(np.float64)
        if not (np.isfinite(mu).all() and np.isfinite(sig).all() and (sig > 0).all()):
            raise InputError("mixture means must be finite and standard deviations finite and > 0")
        self.mus = mu
        self.sigmas = sig
        self.weights = _normalise_weights(weights, mu.size)
        self.support = (-math.inf, math.inf)
        self._given_weights = weights is not None

    @property
    def spec(self) -> str:
        if self._given_weights:
            parts = [
                f"{_fmt(m)},{_fmt(s)},{_fmt(w)}"
                for m, s, w in zip(self.mus, self.sigmas, self.weights, strict=True)
            ]
        else:
            parts = [f"{_fmt(m)},{_fmt(s)}" for m, s in zip(self.mus, self.sigmas, strict=True)]
        return "mixture:" + ";".join(parts)

    def component_logpdf(self, x: Any) -> np.ndarray:
        """Log density of each component (without its weight), shape (m, K)."""
        x = _as_1d(x)
        z = (x[:, None] - self.mus[None, :]) / self.sigmas[None, :]
        return -0.5 * z * z - np.log(self.sigmas)[None, :] - _LOG_SQRT_2PI

    def logpdf(self, x: Any) -> np.ndarray:
        with np.errstate(divide="ignore"):
            logw = np.log(self.weights)
        return special.logsumexp(self.component_logpdf(x) + logw[None, :], axis=1)

    def cdf(self, x: Any) -> np.ndarray:
        x = _as_1d(x)
        z = (x[:, None] - self.mus[None, :]) / self.sigmas[None, :]
        return special.ndtr(z) @ self.weights

    def ppf(self, q: Any) -> np.ndarray:
        return _bisect_ppf(self, _as_1d(q, "q"), *self._range())

    def _range(self) -> tuple[float, float]:
        return float((self.mus - 40 * self.sigmas).min()), float(
            (self.mus + 40 * self.sigmas).max()
        )

    def sample(self, n_samples: int = 1, random_state: Any = None) -> np.ndarray:
        n = _check_n(n_samples)
        rng = _rng(random_state)
        k = rng.choice(self.mus.size, size=n, p=self.weights)
        return self.mus[k] + self.sigmas[k] * rng.standard_normal(n)

    def mean(self) -> float:
        return float(self.weights @ self.mus)

    def std(self) -> float:
        m = self.mean()
        second = float(self.weights @ (self.sigmas**2 + self.mus**2))
        return math.sqrt(max(second - m * m, 0.0))


#: Points of a mixture's tabulated CDF (brackets of its quantiles), and the safeguarded
#: Newton steps from there: from a bracket of width range/4096 they reach ~1e-12.
_PPF_GRID = 4097
_PPF_STEPS = 6


class Mixture(_Base):
    """Mixture of arbitrary densities (e.g. CE proposals plus a defensive KDE component).

    Parameters
    ----------
    components : sequence of Density
        Each with ``logpdf``, ``cdf``, ``sample``, ``mean``, ``std``.
    weights : sequence of float, optional
        Non-negative, normalised internally; None: equal weights.
    """

    def __init__(self, components: Sequence[Any], weights: Any = None) -> None:
        self.components = list(components)
        if not self.components:
            raise InputError("a mixture needs at least one component")
        self.weights = _normalise_weights(weights, len(self.components))
        # a KDE fitted without bounds has support None: unbounded
        sup = [getattr(c, "support", None) or (-math.inf, math.inf) for c in self.components]
        los, his = [s[0] for s in sup], [s[1] for s in sup]
        self.support = (min(los), max(his))

    @property
    def spec(self) -> str:
        return (
            "mixture("
            + " + ".join(
                f"{w:.6g}*{getattr(c, 'spec', type(c).__name__)}"
                for w, c in zip(self.weights, self.components, strict=True)
            )
            + ")"
        )

    def logpdf(self, x: Any) -> np.ndarray:
        x = _as_1d(x)
        with np.errstate(divide="ignore"):
            logw = np.log(self.weights)
        stacked = np.stack([c.logpdf(x) for c in self.components], axis=1)
        return special.logsumexp(stacked + logw[None, :], axis=1)

    def cdf(self, x: Any) -> np.ndarray:
        x = _as_1d(x)
        return np.stack([c.cdf(x) for c in self.components], axis=1) @ self.weights

    def _cdf_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """The mixture's CDF on :data:`_PPF_GRID` points over its mass, built once."""
        grid = getattr(self, "_ppf_grid", None)
        if grid is None:
            lo = min(
                float(c.ppf([1e-15])[0]) if hasattr(c, "ppf") else c.mean() - 40 * c.std()
                for c in self.components
            )
            hi = max(
                float(c.ppf([1 - 1e-15])[0]) if hasattr(c, "ppf") else c.mean() + 40 * c.std()
                for c in self.components
            )
            xg = np.linspace(lo, hi, _PPF_GRID)
            grid = self._ppf_grid = (xg, np.maximum.accumulate(self.cdf(xg)))
        return grid

    def ppf(self, q: Any) -> np.ndarray:
        # A bracket from the tabulated CDF, then Newton steps kept inside it (a step
        # that would leave it bisects instead). Bisection of the whole range took ~40
        # CDF evaluations per call; a CEIS training mixture with a KDE in it spent ~30 %
        # of its env steps drawing β's that way (sampled with py-spy, table3 runs).
        q = _as_1d(q, "q")
        if np.any((q < 0) | (q > 1)) or np.isnan(q).any():
            raise InputError("quantile probabilities must lie in [0, 1]")
        xg, cg = self._cdf_grid()
        j = np.clip(np.searchsorted(cg, q, side="left") - 1, 0, xg.size - 2)
        a, b = xg[j], xg[j + 1]
        span = cg[j + 1] - cg[j]
        x = a + (b - a) * np.clip(np.where(span > 0, (q - cg[j]) / np.where(span > 0, span, 1.0), 0.5), 0.0, 1.0)
        for _ in range(_PPF_STEPS):
            f = self.cdf(x) - q
            if np.all(np.abs(f) <= 1e-15):
                break
            a, b = np.where(f < 0, x, a), np.where(f < 0, b, x)
            dens = self.pdf(x)
            xn = x - f / np.where(dens > 0, dens, np.nan)
            x = np.where((xn >= a) & (xn <= b), xn, 0.5 * (a + b))
        return x

    def sample(self, n_samples: int = 1, random_state: Any = None) -> np.ndarray:
        n = _check_n(n_samples)
        rng = _rng(random_state)
        k = rng.choice(len(self.components), size=n, p=self.weights)
        out = np.empty(n)
        # Loop over components (few), never over samples.
        for j, comp in enumerate(self.components):
            sel = k == j
            if sel.any():
                out[sel] = comp.sample(int(sel.sum()), random_state=rng)
        return out

    def mean(self) -> float:
        return float(sum(w * c.mean() for w, c in zip(self.weights, self.components, strict=True)))

    def std(self) -> float:
        m = self.mean()
        second = sum(
            w * (c.std() ** 2 + c.mean() ** 2)
            for w, c in zip(self.weights, self.components, strict=True)
        )
        return math.sqrt(max(second - m * m, 0.0))


def _bisect_ppf(dist: Any, q: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Vectorised bisection of ``dist.cdf`` on ``[lo, hi]`` to ~1e-11 relative width."""
    if np.any((q < 0) | (q > 1)):
        raise InputError("quantile probabilities must lie in [0, 1]")
    a = np.full(q.size, lo)
    b = np.full(q.size, hi)
    for _ in range(int(math.ceil(math.log2(max(hi - lo, 1e-12) / 1e-11)))):
        mid = 0.5 * (a + b)
        below = dist.cdf(mid) < q
        a = np.where(below, mid, a)
        b = np.where(below, b, mid)
    return 0.5 * (a + b)


def _numbers(kind: str, body: str, spec: str) -> list[float]:
    try:
        return [float(p) for p in body.split(",")]
    except ValueError:
        raise InputError(
            f"cannot parse {kind} parameters in density spec {spec!r}; accepted forms: {SPEC_FORMS}"
        ) from None


def parse_spec(spec: str) -> Normal | Uniform | TruncNormal | NormalMixture:
    """Parse a closed-form density spec such as ``normal:1.5,0.5`` (see the module docstring).

    Parameters
    ----------
    spec : str
        ``normal:MU,SIGMA``, ``uniform:LO,HI``, ``truncnormal:MU,SIGMA,LO,HI`` or
        ``mixture:MU1,S1[,W1];MU2,S2[,W2];...`` (case-insensitive kind, spaces ignored).

    Returns
    -------
    Normal, Uniform, TruncNormal or NormalMixture

    Raises
    ------
    InputError
        With the accepted forms, when the spec is not one of them or its values are
        invalid (sigma ≤ 0, lo ≥ hi, …).
    """
    if not isinstance(spec, str):
        raise InputError(f"a density spec must be a string, got {type(spec).__name__}")
    text = "".join(spec.split())
    kind, sep, body = text.partition(":")
    kind = kind.lower()
    expected = {"normal": 2, "uniform": 2, "truncnormal": 4}
    if not sep or not body:
        raise InputError(f"not a density spec: {spec!r}; accepted forms: {SPEC_FORMS}")
    try:
        if kind in expected:
            vals = _numbers(kind, body, spec)
            if len(vals) != expected[kind]:
                raise InputError(
                    f"{kind} takes {expected[kind]} numbers, got {len(vals)} in {spec!r}; "
                    f"accepted forms: {SPEC_FORMS}"
                )
            return {"normal": Normal, "uniform": Uniform, "truncnormal": TruncNormal}[kind](*vals)
        if kind == "mixture":
            comps = [_numbers(kind, part, spec) for part in body.split(";") if part]
            sizes = {len(c) for c in comps}
            if not comps or not (sizes == {2} or sizes == {3}):
                raise InputError(
                    f"mixture components must all be MU,SIGMA or all MU,SIGMA,WEIGHT in {spec!r}; "
                    f"accepted forms: {SPEC_FORMS}"
                )
            arr = np.array(comps)
            return NormalMixture(arr[:, 0], arr[:, 1], arr[:, 2] if arr.shape[1] == 3 else None)
    except InputError as exc:
        if "accepted forms" in str(exc):
            raise
        raise InputError(
            f"invalid density spec {spec!r}: {exc}; accepted forms: {SPEC_FORMS}"
        ) from None
    raise InputError(f"unknown density kind {kind!r} in {spec!r}; accepted forms: {SPEC_FORMS}")


def load_density(spec_or_path: str | os.PathLike[str] | Any) -> Any:
    """A density from a ``kde.pkl`` artifact path, a spec string, or a density object.

    Parameters
    ----------
    spec_or_path : str or path-like or Density
        A path to a saved KDE (``.pkl``; loaded safely by
        :func:`~isgmt_data.density.artifact.load_kde`), a spec such as
        ``normal:1.5,0.5`` (see :func:`parse_spec`), or an object that already has
        ``logpdf`` and ``sample`` (returned as is).

    Returns
    -------
    GaussianKDE or a closed-form density

    Raises
    ------
    MissingInputError
        A ``.pkl`` path that does not exist.
    InputError
        Anything else that is neither a spec nor an artifact (message lists the forms).
    """
    if hasattr(spec_or_path, "logpdf") and hasattr(spec_or_path, "sample"):
        return spec_or_path
    if isinstance(spec_or_path, os.PathLike):
        spec_or_path = os.fspath(spec_or_path)
    if not isinstance(spec_or_path, str):
        raise InputError(f"expected a density spec or a kde.pkl path, got {spec_or_path!r}")
    path = Path(spec_or_path)
    kind = spec_or_path.partition(":")[0].lower()
    if kind in ("normal", "uniform", "truncnormal", "mixture") and not path.exists():
        return parse_spec(spec_or_path)
    if path.suffix.lower() == ".pkl" or path.exists():
        if not path.exists():
            raise MissingInputError(
                f"density file {spec_or_path} not found; run 'isgmt-data fit-kde' to create it "
                f"or pass a spec ({SPEC_FORMS})"
            )
        from isgmt_data.density.artifact import load_kde

        return load_kde(path)
    raise InputError(
        f"not a density spec or a .pkl file: {spec_or_path!r}; accepted forms: {SPEC_FORMS}"
    )


def tv_distance(p: Any, q_x: Any, q_density: Any, n_grid: int = 20001) -> float:
    """Total-variation distance ``½ ∫ |p − q|`` between a density and one given on a grid.

    Parameters
    ----------
    p : Density
        Any object with ``pdf`` (a KDE, a closed-form density).
    q_x : array-like of shape (k,)
        Increasing grid (β units) on which ``q`` is known; ``q`` is linear between the
        points and 0 outside ``[q_x[0], q_x[-1]]``.
    q_density : array-like of shape (k,)
        Values of ``q`` on ``q_x`` [1/β]. Renormalised to integrate to 1 (trapezoid)
        so that grid discretisation does not count as distance.
    n_grid : int, default=20001
        Points of the integration grid, spanning ``q``'s grid and ``p``'s support or
        mass range.

    Returns
    -------
    float
        In [0, 1].
    """
    qx = _as_1d(q_x, "q_x")
    qd = _as_1d(q_density, "q_density")
    if qx.size < 2 or qx.shape != qd.shape or np.any(np.diff(qx) <= 0):
        raise InputError("q_x must be increasing and of the same length (>= 2) as q_density")
    mass = float(np.trapezoid(qd, qx))
    if not mass > 0:
        raise InputError("q_density integrates to 0; not a density")
    lo, hi = float(qx[0]), float(qx[-1])
    p_lo, p_hi = getattr(p, "support_", getattr(p, "support", (-math.inf, math.inf)))
    if hasattr(p, "_mass_range"):
        p_lo, p_hi = p._mass_range()
    elif not (math.isfinite(p_lo) and math.isfinite(p_hi)) and hasattr(p, "ppf"):
        p_lo, p_hi = (float(v) for v in p.ppf([1e-9, 1 - 1e-9]))
    if math.isfinite(p_lo):
        lo = min(lo, p_lo)
    if math.isfinite(p_hi):
        hi = max(hi, p_hi)
    # Include the grid's own points so that kinks and support edges are resolved.
    x = np.union1d(np.linspace(lo, hi, int(n_grid)), qx)
    q = np.interp(x, qx, qd / mass, left=0.0, right=0.0)
    diff = np.abs(p.pdf(x) - q)
    return float(min(max(0.5 * np.trapezoid(diff, x), 0.0), 1.0))
