"""Training distributions of β for the four ego training schemes (SPEC §4, Algorithm 1).

=======  ===================================================  =======================
scheme   ``p_train``                                          ego reward weight
=======  ===================================================  =======================
GEP      ``U(β_min, β_max)``                                   none (``log w = 0``)
GIS      ``U(β_min, β_max)``                                   ``p_nat / p_train``
NEP      ``p_nat``                                             none (``log w = 0``)
CEIS     equal-weight mixture of the CE proposals found so     ``p_nat / p_train``
         far (unlearnable ones filtered, weights renormalised),
         optionally with a defensive ``p_nat`` component
=======  ===================================================  =======================

For CEIS the denominator of the weight is the density of the *whole* mixture (the
balance heuristic of multiple importance sampling), not of the component a β came from:
that keeps ``E_{p_train}[w · f] = E_{p_nat}[f]`` exactly, and it bounds each weight by
what the other components cover. A defensive component ``α · p_nat`` (α ≈ 0.1) bounds
every weight by ``1/α``, whatever the CE proposals are.

Sampling is a true mixture: a component index is drawn first with the mixture weights,
then β from that component. (The authors' "GMM" summed weighted normals instead, which
is a single normal with the wrong mean and spread.) :meth:`TrainingDistribution.ppf`
inverts the mixture CDF, which the simulator uses to draw β from each world's own
random stream; both give draws from the same density.

The weight reaches PPO through :class:`~isgmt_train.ego.weighting.ImportanceWeightedReward`
(an SB3 wrapper, kept apart so that this module imports no torch). The CE proposals a
CEIS mixture is built from come from the evaluation stage
(:func:`~isgmt_train.evaluation.cross_entropy.make_proposal`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from isgmt_data.behaviour import BETA_MAX, BETA_MIN
from isgmt_data.density.distributions import Mixture, Uniform
from isgmt_data.errors import InputError
from isgmt_train.evaluation.cross_entropy import make_proposal
from isgmt_train.evaluation.estimates import log_weights, log_weights_per_vehicle

__all__ = ["SCHEMES", "TrainingDistribution", "make_training_distribution", "summarize_log_weights"]

#: The training schemes, as named on the command line.
SCHEMES: tuple[str, ...] = ("gep", "gis", "nep", "ceis")


def _spec(d: Any) -> str:
    return str(getattr(d, "spec", type(d).__name__))


def _is_density(d: Any) -> bool:
    return hasattr(d, "logpdf") and hasattr(d, "sample")


def _check_density(name: str, d: Any) -> Any:
    if not _is_density(d):
        raise InputError(
            f"{name} must be a density with logpdf and sample (a KDE or e.g. "
            f"parse_spec('normal:1.5,0.5')), got {type(d).__name__}"
        )
    return d


def _as_proposal(item: Any, sigma: float, bounds: tuple[float, float] | None, i: int) -> Any:
    """A CE proposal from a density, a CEResult, a ``(mu, sigma)`` pair or a mean."""
    if _is_density(item):
        return item
    if hasattr(item, "proposal") and _is_density(item.proposal):
        return item.proposal
    try:
        if isinstance(item, (int, float, np.number)) and not isinstance(item, bool):
            return make_proposal(float(item), sigma, bounds)
        if isinstance(item, Sequence) and len(item) == 2:
            return make_proposal(float(item[0]), float(item[1]), bounds)
    except (TypeError, ValueError):
        pass
    raise InputError(
        f"proposal {i} ({item!r}) is not a density, a CEResult, a (mu, sigma) pair or a mean"
    )


class TrainingDistribution:
    """The β distribution an ego policy is trained on, and its importance weights.

    Build one with :meth:`gep`, :meth:`gis`, :meth:`nep`, :meth:`ceis` or
    :func:`make_training_distribution`.

    Parameters
    ----------
    scheme : {"gep", "gis", "nep", "ceis"}
    components : sequence of Density
        Mixture components of ``p_train`` (one for GEP/GIS/NEP).
    weights : array-like of shape (K,)
        Mixture weights (normalised here).
    p_nat : Density or None
        Naturalistic density (needed for weighted schemes).
    weighted : bool
        Whether the ego reward is multiplied by ``p_nat / p_train``.
    info : dict, optional
        Extra plain fields for :meth:`describe` (dropped components, defensive weight…).

    Attributes
    ----------
    scheme, components, weights, p_nat, weighted
    support : (float, float)
        Range covered by the components (β units).
    """

    def __init__(
        self,
        scheme: str,
        components: Sequence[Any],
        weights: Any,
        p_nat: Any = None,
        weighted: bool = False,
        info: dict[str, Any] | None = None,
    ) -> None:
        self.scheme = scheme
        self.components = [_check_density(f"component {i}", c) for i, c in enumerate(components)]
        if not self.components:
            raise InputError("a training distribution needs at least one component")
        w = np.asarray(weights, dtype=np.float64).reshape(-1)
        if w.size != len(self.components) or not np.isfinite(w).all() or (w < 0).any():
            raise InputError(
                f"need {len(self.components)} finite non-negative weights, got {list(w)}"
            )
        if not w.sum() > 0:
            raise InputError("mixture weights are all 0")
        self.weights = w / w.sum()
        self.p_nat = p_nat
        if weighted and p_nat is None:
            raise InputError(f"scheme {scheme!r} weights rewards by p_nat/p_train: give p_nat")
        self.weighted = bool(weighted)
        self._info = dict(info or {})
        # One component: the density itself (exact ppf); several: a true mixture.
        self._density = (
            self.components[0]
            if len(self.components) == 1
            else Mixture(self.components, self.weights)
        )
        self.support = getattr(self._density, "support", (-math.inf, math.inf))

    # ---- constructors ------------------------------------------------------------------

    @classmethod
    def gep(
        cls, p_nat: Any = None, bounds: tuple[float, float] = (BETA_MIN, BETA_MAX)
    ) -> TrainingDistribution:
        """GEP: ``U(bounds)``, no weights (``p_nat`` only recorded in :meth:`describe`)."""
        if p_nat is not None:
            _check_density("p_nat", p_nat)
        return cls("gep", [Uniform(*bounds)], [1.0], p_nat=p_nat, weighted=False)

    @classmethod
    def gis(
        cls, p_nat: Any, bounds: tuple[float, float] = (BETA_MIN, BETA_MAX)
    ) -> TrainingDistribution:
        """GIS: ``U(bounds)`` with weights ``p_nat / p_train``."""
        return cls(
            "gis", [Uniform(*bounds)], [1.0], p_nat=_check_density("p_nat", p_nat), weighted=True
        )

    @classmethod
    def nep(cls, p_nat: Any) -> TrainingDistribution:
        """NEP: ``p_train = p_nat``, so every weight is 1 (``log w = 0``)."""
        p_nat = _check_density("p_nat", p_nat)
        return cls("nep", [p_nat], [1.0], p_nat=p_nat, weighted=False)

    @classmethod
    def ceis(
        cls,
        p_nat: Any,
        proposals: Sequence[Any],
        learnable: Sequence[bool] | None = None,
        defensive: float = 0.0,
        sigma: float = 0.5,
        bounds: tuple[float, float] | None = (BETA_MIN, BETA_MAX),
    ) -> TrainingDistribution:
        """CEIS ``p_k``: equal-weight mixture of the CE proposals found so far.

        Parameters
        ----------
        p_nat : Density
            Naturalistic density.
        proposals : sequence
            ``[p_0, q_1, …, q_{k-1}]``: densities, :class:`~isgmt_train.evaluation.
            cross_entropy.CEResult` objects (their final proposal), ``(mu, sigma)``
            pairs or means (then ``N(mean, sigma²)`` truncated to ``bounds``).
        learnable : sequence of bool, optional
            Same length as ``proposals``; False drops that component (the paper filters
            scenarios the ego could not learn) and the rest share its weight. None: all.
        defensive : float, default 0
            Weight α of a defensive ``p_nat`` component, in [0, 1): the proposals share
            ``1 − α`` equally and every weight is then ≤ ``1/α``. Around 0.1 is usual.
        sigma : float, default 0.5
            Scale of proposals given as means (β units).
        bounds : (float, float) or None, default (-1, 3)
            Truncation of proposals given as means or pairs.

        Raises
        ------
        InputError
            No proposals, a mask of the wrong length, every proposal filtered, α ∉ [0, 1).
        """
        p_nat = _check_density("p_nat", p_nat)
        props = [_as_proposal(p, sigma, bounds, i) for i, p in enumerate(proposals)]
        if not props:
            raise InputError("CEIS needs at least one proposal (p_0 of Algorithm 1)")
        keep = np.ones(len(props), bool) if learnable is None else np.asarray(learnable)
        if keep.shape != (len(props),) or keep.dtype != np.bool_:
            raise InputError(
                f"learnable must be {len(props)} booleans, one per proposal, got {learnable!r}"
            )
        if not keep.any():
            raise InputError(
                "every CE proposal is flagged unlearnable: nothing left to train on; "
                "use NEP (p_train = p_nat) or keep at least one proposal"
            )
        try:
            alpha = float(defensive)
        except (TypeError, ValueError):
            raise InputError(f"defensive must be a number in [0, 1), got {defensive!r}") from None
        if not 0.0 <= alpha < 1.0:
            raise InputError(f"defensive must lie in [0, 1), got {defensive!r}")
        kept = [p for p, k in zip(props, keep, strict=True) if k]
        comps = kept + ([p_nat] if alpha > 0 else [])
        weights = [(1.0 - alpha) / len(kept)] * len(kept) + ([alpha] if alpha > 0 else [])
        info = {
            "proposals": [_spec(p) for p in props],
            "learnable": [bool(k) for k in keep],
            "dropped": [int(i) for i in np.flatnonzero(~keep)],
            "defensive": alpha,
            "weight_bound": (1.0 / alpha) if alpha > 0 else None,
        }
        return cls("ceis", comps, weights, p_nat=p_nat, weighted=True, info=info)

    # ---- density -----------------------------------------------------------------------

    def logpdf(self, beta: Any) -> np.ndarray:
        """``log p_train(β)``, shape (m,): the whole mixture's density (balance heuristic)."""
        return np.asarray(self._density.logpdf(beta), dtype=np.float64)

    def pdf(self, beta: Any) -> np.ndarray:
        """``p_train(β)``, shape (m,)."""
        return np.exp(self.logpdf(beta))

    # Like the closed-form densities: calling the object gives its density. This also lets
    # ``SimConfig(beta=...)`` accept it (it takes callables; the simulator then samples
    # through :meth:`ppf` from each world's own random stream).
    __call__ = pdf

    def component_logpdf(self, beta: Any) -> np.ndarray:
        """Log density of each component (without its weight), shape (m, K)."""
        return np.stack([np.asarray(c.logpdf(beta), float) for c in self.components], axis=1)

    def cdf(self, beta: Any) -> np.ndarray:
        """``P_train(β' ≤ β)``, shape (m,)."""
        return np.asarray(self._density.cdf(beta), dtype=np.float64)

    def ppf(self, q: Any) -> np.ndarray:
        """Quantile function of ``p_train``, shape (m,) (inverse-CDF sampling)."""
        return np.asarray(self._density.ppf(q), dtype=np.float64)

    def mean(self) -> float:
        """Mean β of ``p_train``."""
        return float(self._density.mean())

    def std(self) -> float:
        """Standard deviation of β under ``p_train``."""
        return float(self._density.std())

    @property
    def spec(self) -> str:
        """Text form of ``p_train`` (the spec string of its density or mixture)."""
        return _spec(self._density)

    def sample(
        self, n_samples: int = 1, random_state: Any = None, return_component: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Draw β from ``p_train``: a component index first, then β from that component.

        Parameters
        ----------
        n_samples : int
            Number of draws, ≥ 0.
        random_state : int, Generator or None
            Seed or generator (``numpy.random.default_rng``).
        return_component : bool, default False
            Also return the component index of each draw.

        Returns
        -------
        beta : ndarray of shape (n_samples,)
        component : ndarray of int, shape (n_samples,)
            Only with ``return_component``.
        """
        if (
            isinstance(n_samples, bool)
            or not isinstance(n_samples, (int, np.integer))
            or (n_samples < 0)
        ):
            raise InputError(f"n_samples must be an integer >= 0, got {n_samples!r}")
        rng = np.random.default_rng(random_state)
        comp = rng.choice(len(self.components), size=int(n_samples), p=self.weights)
        out = np.empty(int(n_samples))
        # Loop over the (few) components, never over draws.
        for j, c in enumerate(self.components):
            sel = comp == j
            if sel.any():
                out[sel] = c.sample(int(sel.sum()), random_state=rng)
        return (out, comp) if return_component else out

    # ---- weights -----------------------------------------------------------------------

    def log_weight(self, beta: Any) -> np.ndarray:
        """Log importance weight ``log p_nat(β) − log p_train(β)`` of scenario-level β.

        Parameters
        ----------
        beta : array-like of shape (n,)

        Returns
        -------
        ndarray of shape (n,)
            Zeros for GEP and NEP (unweighted schemes).
        """
        if not self.weighted:
            b = np.asarray(beta, dtype=np.float64)
            if b.ndim != 1 or not np.isfinite(b).all():
                raise InputError("beta must be a 1-D array of finite numbers")
            return np.zeros(b.shape)
        return log_weights(beta, self.p_nat, self)

    def log_weight_per_vehicle(self, betas: Any, appeared: Any) -> np.ndarray:
        """Per-vehicle mode: sum of log weights over the vehicles that appeared.

        Parameters
        ----------
        betas : array-like of shape (n_episodes, n_slots)
        appeared : array-like of bool, shape (n_episodes, n_slots)

        Returns
        -------
        ndarray of shape (n_episodes,)
            Zeros for GEP and NEP.
        """
        if not self.weighted:
            b = np.asarray(betas)
            if b.ndim != 2 or np.asarray(appeared).shape != b.shape:
                raise InputError("betas and appeared must be 2-D arrays of the same shape")
            return np.zeros(b.shape[0])
        return log_weights_per_vehicle(betas, appeared, self.p_nat, self)

    def weight_range(self, n_grid: int = 4001) -> tuple[float, float]:
        """Smallest and largest weight ``p_nat/p_train`` over the support, on a grid.

        For reports: the largest weight drives the variance of the weighted returns.
        Returns ``(1, 1)`` for unweighted schemes.
        """
        if not self.weighted:
            return (1.0, 1.0)
        lo, hi = self.support
        if not (math.isfinite(lo) and math.isfinite(hi)):
            lo, hi = (float(v) for v in self.ppf([1e-6, 1 - 1e-6]))
        grid = np.linspace(lo, hi, int(n_grid))
        lw = np.asarray(self.p_nat.logpdf(grid), float) - self.logpdf(grid)
        lw = lw[np.isfinite(lw)]
        return float(np.exp(lw.min())), float(np.exp(lw.max()))

    def ess_fraction(self, n: int = 20_000, seed: Any = 0) -> float:
        """ESS / n of the weights ``p_nat/p_train`` under draws from ``p_train`` itself.

        ``(Σw)² / (n Σw²)`` over ``n`` Monte Carlo draws β ~ ``p_train``: 1 when every weight
        is equal (GEP, NEP, or ``p_train = p_nat``), small when a few β carry the objective.
        With a defensive component α it is at least about α (every w ≤ 1/α and E w = 1).

        Parameters
        ----------
        n : int, default 20000
            Draws.
        seed : int, Generator or None
            Seed of the draws.

        Returns
        -------
        float
        """
        if not self.weighted:
            return 1.0
        lw = self.log_weight(self.sample(int(n), random_state=seed))
        return summarize_log_weights(lw)["ess_fraction"]

    def describe(self) -> dict[str, Any]:
        """Plain dict for policy sidecars and reports (JSON-able)."""
        comps = []
        for c, w in zip(self.components, self.weights, strict=True):
            d: dict[str, Any] = {"spec": _spec(c), "weight": float(w)}
            for attr in ("mu", "sigma", "lo", "hi"):
                if isinstance(getattr(c, attr, None), (int, float)):
                    d[attr] = float(getattr(c, attr))
            if c is self.p_nat:
                d["role"] = "defensive" if self.scheme == "ceis" else "p_nat"
            comps.append(d)
        lo, hi = self.weight_range() if self.p_nat is not None else (math.nan, math.nan)
        out: dict[str, Any] = {
            "scheme": self.scheme,
            "p_train": self.spec,
            "p_nat": None if self.p_nat is None else _spec(self.p_nat),
            "weighted": self.weighted,
            "components": comps,
            "weight_min": lo if math.isfinite(lo) else None,
            "weight_max": hi if math.isfinite(hi) else None,
        }
        out.update(self._info)
        return out

    def __repr__(self) -> str:
        return f"TrainingDistribution({self.scheme!r}, {self.spec!r})"


def make_training_distribution(
    scheme: str,
    p_nat: Any = None,
    proposals: Sequence[Any] = (),
    learnable: Sequence[bool] | None = None,
    defensive: float = 0.0,
    sigma: float = 0.5,
    bounds: tuple[float, float] = (BETA_MIN, BETA_MAX),
) -> TrainingDistribution:
    """The training distribution of a scheme by name (``gep``, ``gis``, ``nep``, ``ceis``).

    Parameters
    ----------
    scheme : str
        Case-insensitive scheme name.
    p_nat : Density
        Naturalistic density (any scheme but GEP needs it).
    proposals, learnable, defensive, sigma :
        CEIS only (see :meth:`TrainingDistribution.ceis`).
    bounds : (float, float), default (-1, 3)
        β range of the uniform (GEP, GIS) and of CE proposals given as means.

    Returns
    -------
    TrainingDistribution
    """
    name = str(scheme).lower()
    if name not in SCHEMES:
        raise InputError(f"unknown training scheme {scheme!r}; expected one of {SCHEMES}")
    if name != "ceis" and (len(proposals) or learnable is not None or defensive):
        raise InputError(f"proposals, learnable and defensive apply to CEIS only, not {name}")
    if name == "gep":
        return TrainingDistribution.gep(p_nat, bounds)
    if p_nat is None:
        raise InputError(f"scheme {name!r} needs the naturalistic density p_nat (--natural)")
    if name == "gis":
        return TrainingDistribution.gis(p_nat, bounds)
    if name == "nep":
        return TrainingDistribution.nep(p_nat)
    return TrainingDistribution.ceis(p_nat, proposals, learnable, defensive, sigma, bounds)


def summarize_log_weights(log_w: Any) -> dict[str, Any]:
    """Range and effective sample size of importance weights given as logs.

    Parameters
    ----------
    log_w : array-like of shape (n,)
        ``log p_nat(β) − log p_train(β)`` of n episodes drawn from ``p_train``
        (``-inf`` for a weight 0).

    Returns
    -------
    dict
        ``n``; ``min``, ``max`` (the weights, None when n = 0); ``ess`` =
        ``(Σw)²/Σw²`` and ``ess_fraction`` = ESS / n (1 when every weight is equal).
    """
    lw = np.asarray(log_w, dtype=np.float64).reshape(-1)
    if lw.size == 0 or not np.isfinite(lw).any():
        return {"n": int(lw.size), "min": None, "max": None, "ess": None, "ess_fraction": None}
    w = np.exp(lw - lw.max())  # scaled: ESS does not depend on the scale
    ess = float(w.sum() ** 2 / np.square(w).sum())
    return {"n": int(lw.size), "min": float(np.exp(lw.min())), "max": float(np.exp(lw.max())),
            "ess": ess, "ess_fraction": ess / lw.size}
