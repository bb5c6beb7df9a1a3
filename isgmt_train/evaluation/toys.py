"""Exact toy egos for the CE search: failure regions with a known probability and mean.

Each toy is a ``run_episodes(betas) -> (criticality, outcome)`` for
:func:`~isgmt_train.evaluation.cross_entropy.cross_entropy_search` (any array shape, so
:func:`~isgmt_train.evaluation.cross_entropy.repeat_cross_entropy_search` can run many
repetitions at once), under ``p_nat = N(0, 1)`` and without β bounds. The failure
probability ``p`` and the failure region's conditional mean under ``p_nat`` are exact
(scipy), so bias, coverage and where the proposal lands can be checked against the truth.

- :func:`threshold_toy`: failure iff ``β < b``; the score is ``−β`` (failure level ``−b``).
- :func:`logistic_toy`: failure with probability ``expit((b − β)/s)``, a smooth curve; a
  success scores ``expit((b − β)/s + ε)`` with noise ``ε ~ N(0, noise²)`` (level 1), like a
  near-miss measure that only roughly tracks the risk.
- :func:`two_sided_toy`: collision iff ``β < −c``, timeout iff ``β > c`` (two failure
  modes of mass ``p/2`` each); the score is the distance past the nearer boundary.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import integrate, optimize, special, stats

from isgmt_data.density.distributions import Normal
from isgmt_train.sim.outcomes import COLLISION, SUCCESS, TIMEOUT

__all__ = ["TOYS", "ExactToy", "logistic_toy", "threshold_toy", "two_sided_toy"]

#: The naturalistic density of every toy.
P_NAT = Normal(0.0, 1.0)


@dataclass(frozen=True, eq=False)
class ExactToy:
    """An analytic ego with a known failure probability.

    Attributes
    ----------
    name : str
    p : float
        Exact failure probability under ``N(0, 1)``.
    modes : tuple of float
        Conditional mean of β under ``p_nat`` given failure, per failure mode (one for a
        one-sided toy).
    failure_level : float
        Criticality at and above which an episode fails.
    run : callable ``betas -> (criticality, outcome)``
    p_nat : Normal
        ``N(0, 1)``.
    """

    name: str
    p: float
    modes: tuple[float, ...]
    failure_level: float
    run: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] = field(repr=False)
    p_nat: Any = field(default=P_NAT, repr=False)

    def __call__(self, betas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Run the toy's episodes (see :attr:`run`)."""
        return self.run(betas)


def threshold_toy(p: float) -> ExactToy:
    """Failure (collision) iff ``β < b = Φ⁻¹(p)``; criticality ``−β``, level ``−b``.

    Parameters
    ----------
    p : float
        Failure probability in (0, 1).

    Returns
    -------
    ExactToy
    """
    b = float(stats.norm.ppf(p))

    def run(beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        beta = np.asarray(beta, np.float64)
        return -beta, np.where(beta < b, COLLISION, SUCCESS).astype(np.int8)

    return ExactToy("threshold", float(p), (-float(stats.norm.pdf(b)) / p,), -b, run)


def logistic_toy(p: float, scale: float = 0.5, noise: float = 0.5, seed: int = 0) -> ExactToy:
    """Failure with probability ``expit((b − β)/scale)``, ``b`` set so that the rate is ``p``.

    Parameters
    ----------
    p : float
        Failure probability in (0, 1).
    scale : float, default 0.5
        Width of the failure curve (β units).
    noise : float, default 0.5
        Standard deviation of the noise in a success's score (logit units).
    seed : int, default 0
        Seeds the toy's own draws (failures and score noise).

    Returns
    -------
    ExactToy
    """

    def rate(b: float) -> float:
        f = lambda x: special.expit((b - x) / scale) * stats.norm.pdf(x)  # noqa: E731
        return integrate.quad(f, -np.inf, np.inf, epsabs=0, epsrel=1e-11, limit=200)[0]

    b = optimize.brentq(lambda t: math.log(rate(t)) - math.log(p), -12.0, 6.0, xtol=1e-13)
    first = integrate.quad(lambda x: x * special.expit((b - x) / scale) * stats.norm.pdf(x),
                           -np.inf, np.inf, epsabs=0, epsrel=1e-11, limit=200)[0]
    rng = np.random.default_rng(seed)

    def run(beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        beta = np.asarray(beta, np.float64)
        logit = (b - beta) / scale
        fail = rng.random(beta.shape) < special.expit(logit)
        score = np.where(fail, 1.0, special.expit(logit + noise * rng.standard_normal(beta.shape)))
        return np.minimum(score, np.where(fail, 1.0, np.nextafter(1.0, 0.0))), \
            np.where(fail, COLLISION, SUCCESS).astype(np.int8)

    return ExactToy("logistic", float(rate(b)), (first / rate(b),), 1.0, run)


def two_sided_toy(p: float) -> ExactToy:
    """Collision iff ``β < −c``, timeout iff ``β > c``, ``c = −Φ⁻¹(p/2)``; two modes.

    The criticality is ``|β| − c`` (level 0), the distance past the nearer boundary.

    Parameters
    ----------
    p : float
        Total failure probability in (0, 1).

    Returns
    -------
    ExactToy
    """
    c = -float(stats.norm.ppf(p / 2))
    m = float(stats.norm.pdf(c)) / (p / 2)

    def run(beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        beta = np.asarray(beta, np.float64)
        out = np.where(beta < -c, COLLISION, np.where(beta > c, TIMEOUT, SUCCESS)).astype(np.int8)
        return np.abs(beta) - c, out

    return ExactToy("two-sided", float(p), (-m, m), 0.0, run)


#: The toys by name.
TOYS: dict[str, Callable[..., ExactToy]] = {
    "threshold": threshold_toy, "logistic": logistic_toy, "two-sided": two_sided_toy,
}
