"""The population density of β by empirical-Bayes deconvolution of per-vehicle likelihoods.

Every vehicle ``i`` contributes its data likelihood ``L_i(β)`` (the curve ``extract``
writes, :data:`isgmt_data.irl.types.CURVE_GRID`), identifiable or not. The population
density ``g`` maximises the penalised marginal log-likelihood ::

    F(θ) = Σ_i w_i log Σ_j L_i(b_j) g_j − κ/2 · ‖Δᵏθ‖²,      g = softmax(θ)

over the masses ``g_j`` of ``J`` nodes ``b_j`` spaced ``δ`` on the support (a discretised
log-density with a roughness penalty on the k-th differences, k = ``penalty_order``: with
k = 2, the default, κ → ∞ gives a log-linear density, with k = 3 a Gaussian; κ → 0 the
NPMLE). A vehicle whose decisions say nothing on β has a flat curve
and contributes a constant; a one-sided curve ("β below 0.5") contributes exactly what it
says. The smoothing κ is chosen by the held-out marginal log-likelihood of whole
recordings (``groups``), the uncertainty by a bootstrap over recordings and over vehicles
within recordings. The fitted density is exported as a :class:`GaussianKDE` over the
nodes with the masses as weights and bandwidth ``δ`` (reflected at the support's ends),
so it goes into the same ``kde.pkl`` artifact as any KDE and no consumer changes.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import optimize, special

from isgmt_data.density.kde import GaussianKDE, NotFittedError
from isgmt_data.errors import InputError

__all__ = ["DEFAULT_SMOOTHING_GRID", "DeconvolvedDensity", "bootstrap_counts", "smoothing_grid_for"]

#: Candidate penalties κ (log-spaced, half decades): from nearly the NPMLE to a
#: log-linear density for thousands of vehicles (penalty order 2; each further order
#: multiplies the grid by 100, as a k-th difference of a smooth θ is ~δ times the (k−1)-th).
DEFAULT_SMOOTHING_GRID: tuple[float, ...] = tuple(float(v) for v in 10.0 ** np.arange(0.0, 6.01, 0.5))


def smoothing_grid_for(order: int) -> tuple[float, ...]:
    """The default κ candidates of a penalty on the ``order``-th differences (1, 2 or 3)."""
    return tuple(v * 100.0 ** (order - 2) for v in DEFAULT_SMOOTHING_GRID)
#: Quantile levels whose bootstrap intervals are reported [%].
BAND_QUANTILES = (5, 25, 50, 75, 95)
#: Points of the grid on which the band and the functionals are evaluated.
_FUNCTIONAL_POINTS = 801


def _interp_rows(curves: np.ndarray, grid: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Linear interpolation of every row of ``curves`` (on ``grid``) at the points ``at``."""
    idx = np.clip(np.searchsorted(grid, at, side="right") - 1, 0, grid.size - 2)
    t = (at - grid[idx]) / (grid[idx + 1] - grid[idx])
    return curves[:, idx] * (1.0 - t) + curves[:, idx + 1] * t


def bootstrap_counts(
    groups: np.ndarray, n_replicates: int, random_state: Any = None
) -> np.ndarray:
    """How often each vehicle is drawn in each replicate of a two-stage bootstrap.

    Stage 1 draws as many recordings as there are, with replacement; stage 2 draws, in
    every drawn recording, as many vehicles as it has, with replacement. With a single
    recording this is the ordinary bootstrap over vehicles.

    Parameters
    ----------
    groups : ndarray of shape (n,)
        Recording label of each vehicle.
    n_replicates : int
    random_state : int, Generator or None
        Seed of :func:`numpy.random.default_rng`.

    Returns
    -------
    ndarray of shape (n, n_replicates), float64
        Counts (non-negative integers).
    """
    rng = np.random.default_rng(random_state)
    _, gid = np.unique(np.asarray(groups), return_inverse=True)
    n_groups = int(gid.max()) + 1 if gid.size else 0
    order = np.argsort(gid, kind="stable")
    sizes = np.bincount(gid, minlength=n_groups)
    starts = np.r_[0, np.cumsum(sizes)[:-1]]
    counts = np.zeros((gid.size, n_replicates))
    # recordings drawn per replicate: (n_replicates, n_groups) multiplicities
    rec_mult = np.stack(
        [np.bincount(rng.integers(0, n_groups, n_groups), minlength=n_groups) for _ in range(n_replicates)]
    )
    for b in range(n_replicates):  # replicates, not vehicles
        # every drawn copy of a recording draws its own vehicles: size_r · mult_r draws
        reps = np.repeat(np.arange(n_groups), rec_mult[b])
        n_draw = sizes[reps]
        offs = np.repeat(starts[reps], n_draw)
        local = np.floor(rng.random(int(n_draw.sum())) * np.repeat(sizes[reps], n_draw)).astype(np.int64)
        counts[:, b] = np.bincount(order[offs + local], minlength=gid.size)
    return counts


class _Problem:
    """Likelihood matrix of the informative vehicles on the nodes, and the penalty."""

    def __init__(self, lik: np.ndarray, kappa: float, n_nodes: int, order: int = 2) -> None:
        self.lik = lik  # (n, J), each row's maximum 1
        self.kappa = float(kappa)
        dk = np.diff(np.eye(n_nodes), n=order, axis=0)
        self.penalty = dk.T @ dk  # ΔᵏᵀΔᵏ
        # ½(Σθ)² fixes the softmax's free constant (it does not change g)
        self.curv = self.kappa * self.penalty + np.ones((n_nodes, n_nodes))

    def value_grad(self, theta: np.ndarray, w: np.ndarray) -> tuple[float, np.ndarray]:
        """−F(θ) and its gradient (for minimisation), one θ."""
        g = special.softmax(theta)
        m = self.lik @ g
        f = float(w @ np.log(m)) - 0.5 * float(theta @ self.curv @ theta)
        grad = g * (self.lik.T @ (w / m)) - w.sum() * g - self.curv @ theta
        return -f, -grad

    def hessian(self, theta: np.ndarray, w: np.ndarray) -> np.ndarray:
        """−∇²F(θ) (for minimisation)."""
        g = special.softmax(theta)
        m = self.lik @ g
        q = self.lik * (g / m[:, None])  # posterior over the nodes, rows sum to 1
        h = np.diag(w @ q) - (q * w[:, None]).T @ q
        h -= w.sum() * (np.diag(g) - np.outer(g, g))
        return -(h - self.curv)

    def fit(self, w: np.ndarray, theta0: np.ndarray) -> np.ndarray:
        res = optimize.minimize(
            self.value_grad, theta0, args=(w,), jac=True, hess=self.hessian,
            method="trust-exact", options={"gtol": 1e-6 * max(1.0, float(w.sum()))},
        )
        return res.x

    def log_marginal(self, theta: np.ndarray, lik: np.ndarray) -> np.ndarray:
        """log Σ_j L_ij g_j of the rows of ``lik`` (held-out vehicles)."""
        return np.log(lik @ special.softmax(theta))


class DeconvolvedDensity:
    """Population density of β from every vehicle's likelihood curve (empirical Bayes).

    Parameters
    ----------
    support : (float, float), default (-1, 3)
        Support of β; the nodes span it, ends included.
    node_spacing : float, default 0.05
        Distance δ between nodes (β units); also the bandwidth of the exported KDE.
    smoothing : "cv" or float, default "cv"
        Roughness penalty κ on the differences of the log masses (of order ``penalty_order``); ``"cv"``
        picks it from ``smoothing_grid`` by the held-out marginal log-likelihood.
    smoothing_grid : sequence of float, optional
        Candidates for κ (default :func:`smoothing_grid_for` of ``penalty_order``).
    n_folds : int, default 5
        Folds of random vehicles used for ``"cv"`` when the data hold fewer than two
        recordings (otherwise every recording is one fold).
    n_bootstrap : int, default 200
        Bootstrap replicates (0: no bands).
    level : float, default 0.9
        Level of the pointwise band and the intervals.
    random_state : int or None, default 0
        Seed of the folds and the bootstrap draws.
    penalty_order : {1, 2, 3}, default 2
        Order k of the differences Δᵏθ the roughness penalty acts on (κ → ∞: a uniform,
        log-linear or Gaussian density). ``docs/density.md`` compares them.
    band_undersmoothing : float, default 10
        The bootstrap replicates are fitted with ``κ / band_undersmoothing``: the band of
        a less smoothed fit, whose smoothing bias is small against its spread (the usual
        undersmoothing for confidence bands). With 1 the band is that of the reported
        fit and misses its bias: it covered the true density at 73 % of the grid points
        against 89 % with 10 (6 choice-model datasets, ``docs/density.md``).

    Attributes
    ----------
    nodes_ : ndarray of shape (J,)
        Node positions b_j (β).
    masses_ : ndarray of shape (J,)
        Fitted g_j (sum 1).
    smoothing_ : float
        κ used.
    cv_scores_ : dict or None
        ``{"kappa": [...], "held_out_log_marginal": [...], "folds": "recordings" | "vehicles"}``.
    log_marginal_ : float
        Σ_i log Σ_j L_ij g_j at the fit (curves scaled to maximum 1).
    n_vehicles_, n_informative_ : int
        Vehicles given, and those whose curve is not flat.
    kde_ : GaussianKDE
        The density as a KDE over the nodes (what ``kde.pkl`` stores).
    bootstrap_masses_ : ndarray of shape (n_bootstrap, J) or None
    band_smoothing_ : float
        κ of the bootstrap replicates (``smoothing_ / band_undersmoothing``).
    uncertainty_ : dict or None
        Plain-data bands and intervals (see :meth:`uncertainty`).

    Examples
    --------
    >>> import numpy as np
    >>> from isgmt_data.irl.types import CURVE_GRID
    >>> beta = np.random.default_rng(0).normal(1.0, 0.5, 300)
    >>> curves = -0.5 * ((CURVE_GRID[None, :] - beta[:, None]) / 0.3) ** 2
    >>> dd = DeconvolvedDensity(n_bootstrap=0, smoothing=100.0).fit(curves, CURVE_GRID)
    >>> bool(abs(dd.kde_.mean() - 1.0) < 0.1)
    True
    """

    def __init__(
        self,
        support: tuple[float, float] = (-1.0, 3.0),
        node_spacing: float = 0.05,
        smoothing: str | float = "cv",
        smoothing_grid: Any = None,
        n_folds: int = 5,
        n_bootstrap: int = 200,
        level: float = 0.9,
        random_state: int | None = 0,
        band_undersmoothing: float = 10.0,
        penalty_order: int = 2,
    ) -> None:
        self.support = support
        self.node_spacing = node_spacing
        self.smoothing = smoothing
        self.smoothing_grid = smoothing_grid
        self.n_folds = n_folds
        self.n_bootstrap = n_bootstrap
        self.level = level
        self.random_state = random_state
        self.band_undersmoothing = band_undersmoothing
        self.penalty_order = penalty_order

    # ------------------------------------------------------------------ checks
    def _validate_params(self) -> None:
        sup = self.support
        if not (isinstance(sup, tuple | list) and len(sup) == 2 and all(map(math.isfinite, sup))
                and sup[0] < sup[1]):
            raise InputError(f"DeconvolvedDensity: support must be a finite (lo, hi) with lo < hi, got {sup!r}")
        if not (np.isscalar(self.node_spacing) and 0 < self.node_spacing <= (sup[1] - sup[0]) / 4):
            raise InputError(
                f"DeconvolvedDensity: node_spacing must be > 0 and at most a quarter of the support, "
                f"got {self.node_spacing!r}"
            )
        sm = self.smoothing
        if not (sm == "cv" or (np.isscalar(sm) and not isinstance(sm, str) and sm >= 0)):
            raise InputError(f"DeconvolvedDensity: smoothing must be 'cv' or a number >= 0, got {sm!r}")
        if not (isinstance(self.n_bootstrap, int | np.integer) and self.n_bootstrap >= 0):
            raise InputError(f"DeconvolvedDensity: n_bootstrap must be an integer >= 0, got {self.n_bootstrap!r}")
        if not (isinstance(self.n_folds, int | np.integer) and self.n_folds >= 2):
            raise InputError(f"DeconvolvedDensity: n_folds must be an integer >= 2, got {self.n_folds!r}")
        if not (np.isscalar(self.band_undersmoothing) and self.band_undersmoothing >= 1):
            raise InputError(
                f"DeconvolvedDensity: band_undersmoothing must be a number >= 1, got {self.band_undersmoothing!r}"
            )
        if self.penalty_order not in (1, 2, 3) or isinstance(self.penalty_order, bool):
            raise InputError(f"DeconvolvedDensity: penalty_order must be 1, 2 or 3, got {self.penalty_order!r}")
        if not (np.isscalar(self.level) and 0 < self.level < 1):
            raise InputError(f"DeconvolvedDensity: level must lie in (0, 1), got {self.level!r}")

    def _check_fitted(self) -> None:
        if not hasattr(self, "masses_"):
            raise NotFittedError("DeconvolvedDensity is not fitted yet; call fit(curves, grid) first")

    def _node_lik(self, curves: np.ndarray, grid: np.ndarray) -> np.ndarray:
        ll = _interp_rows(curves, grid, self.nodes_)
        ll -= ll.max(axis=1, keepdims=True)
        return np.exp(ll)

    # ------------------------------------------------------------------ fitting
    def fit(
        self,
        curves: Any,
        grid: Any,
        groups: Any = None,
        sample_weight: Any = None,
    ) -> DeconvolvedDensity:
        """Fit the population density to per-vehicle log-likelihood curves.

        Parameters
        ----------
        curves : array-like of shape (n, n_grid)
            ``ℓ_i(β)`` of each vehicle on ``grid`` (any per-row constant; flat rows for
            vehicles without information).
        grid : array-like of shape (n_grid,)
            Increasing β values covering the support.
        groups : array-like of shape (n,), optional
            Recording of each vehicle: the folds of the smoothing choice and the first
            stage of the bootstrap. None: every vehicle its own recording.
        sample_weight : array-like of shape (n,), optional
            Non-negative weight per vehicle (bootstrap counts, ...).

        Returns
        -------
        self
        """
        from threadpoolctl import threadpool_limits

        self._validate_params()
        # The products here are thin (J ≈ 81 columns): one BLAS thread is as fast on an
        # idle machine and many times faster on a busy one (threads that wait on each
        # other: 0.58 s against 0.011 s for one 5000×81 Gram matrix at load 11).
        with threadpool_limits(limits=1, user_api="blas"):
            return self._fit(curves, grid, groups, sample_weight)

    def _fit(self, curves: Any, grid: Any, groups: Any, sample_weight: Any) -> DeconvolvedDensity:
        grid = np.asarray(grid, dtype=np.float64)
        curves = np.asarray(curves, dtype=np.float64)
        if grid.ndim != 1 or grid.size < 2 or np.any(np.diff(grid) <= 0):
            raise InputError("grid must be an increasing 1-D array of at least 2 β values")
        if curves.ndim != 2 or curves.shape[1] != grid.size:
            raise InputError(
                f"curves must have shape (n_vehicles, {grid.size}) to match the grid, got {curves.shape}"
            )
        if not np.isfinite(curves).all():
            raise InputError("curves must be finite (ℓ − max ℓ); re-run extract")
        lo, hi = (float(v) for v in self.support)
        if grid[0] > lo + 1e-9 or grid[-1] < hi - 1e-9:
            raise InputError(
                f"the curves' grid [{grid[0]:g}, {grid[-1]:g}] does not cover the support [{lo:g}, {hi:g}]"
            )
        n = curves.shape[0]
        groups = np.arange(n) if groups is None else np.asarray(groups)
        w = np.ones(n) if sample_weight is None else np.asarray(sample_weight, dtype=np.float64)
        if groups.shape != (n,) or w.shape != (n,):
            raise InputError(f"groups and sample_weight need one entry per vehicle ({n})")
        if not (np.isfinite(w).all() and (w >= 0).all()):
            raise InputError("sample_weight must be finite and >= 0")

        n_nodes = int(round((hi - lo) / float(self.node_spacing))) + 1
        self.nodes_ = np.linspace(lo, hi, n_nodes)
        lik = self._node_lik(curves, grid)
        informative = (lik.min(axis=1) < 1.0 - 1e-12) & (w > 0)
        self.n_vehicles_ = int(n)
        self.n_informative_ = int(informative.sum())
        if self.n_informative_ < 2:
            raise InputError(
                f"only {self.n_informative_} of the {n} vehicles have decisions that carry "
                "information on β; a population density needs more: extract from longer or "
                "more recordings"
            )
        lik, w_inf, grp = lik[informative], w[informative], groups[informative]
        theta0 = np.zeros(n_nodes)

        if self.smoothing == "cv":
            kappa, self.cv_scores_ = self._choose_smoothing(lik, w_inf, grp, n_nodes)
        else:
            kappa, self.cv_scores_ = float(self.smoothing), None
        self.smoothing_ = kappa
        prob = _Problem(lik, kappa, n_nodes, self.penalty_order)
        theta = prob.fit(w_inf, theta0)
        self._theta = theta
        self.masses_ = special.softmax(theta)
        self.log_marginal_ = float(w_inf @ prob.log_marginal(theta, lik))
        self.kde_ = self._as_kde(self.masses_)

        self.bootstrap_masses_ = None
        self.uncertainty_ = None
        if self.n_bootstrap > 0:
            counts = bootstrap_counts(groups, int(self.n_bootstrap), self.random_state)
            counts = counts[informative] * w_inf[:, None]
            f = float(self.band_undersmoothing)
            self.band_smoothing_ = kappa / f
            if f != 1.0:  # the replicates of a less smoothed fit (smaller bias in the band)
                prob = _Problem(lik, kappa / f, n_nodes, self.penalty_order)
                theta = prob.fit(w_inf, theta)
            self._band_theta = theta
            self.bootstrap_masses_ = self._bootstrap(prob, theta, counts)
            self.uncertainty_ = self.uncertainty()
        return self

    def _choose_smoothing(
        self, lik: np.ndarray, w: np.ndarray, groups: np.ndarray, n_nodes: int
    ) -> tuple[float, dict[str, Any]]:
        """κ maximising the held-out marginal log-likelihood (recordings as folds)."""
        kappas = np.asarray(
            smoothing_grid_for(self.penalty_order) if self.smoothing_grid is None else self.smoothing_grid,
            dtype=float,
        )
        labels, fold = np.unique(groups, return_inverse=True)
        by = "recordings"
        if labels.size < 2 or labels.size == groups.size:
            by = "vehicles"
            rng = np.random.default_rng(self.random_state)
            fold = rng.permutation(groups.size) % int(self.n_folds)
        n_fold = int(fold.max()) + 1 if fold.size else 0
        # per-vehicle held-out log marginal of every κ (each vehicle is held out once)
        contrib = np.zeros((kappas.size, groups.size))
        for f in range(n_fold):  # folds (recordings), not vehicles
            train, test = fold != f, fold == f
            theta = np.zeros(n_nodes)
            for k in np.argsort(-kappas):  # from the smoothest down: warm starts
                prob = _Problem(lik[train], kappas[k], n_nodes, self.penalty_order)
                theta = prob.fit(w[train], theta)
                contrib[k, test] = w[test] * prob.log_marginal(theta, lik[test])
        scores = contrib.sum(axis=1)
        best = int(np.argmax(scores))
        # One-standard-error rule towards smoother densities: the held-out likelihood is
        # nearly flat for small κ (it cannot see wiggles narrower than the curves), so its
        # maximiser there is noise; take the largest κ whose score is within one standard
        # error (over vehicles) of the best's.
        diff = contrib[best][None, :] - contrib
        se = np.sqrt(groups.size) * diff.std(axis=1)
        within = np.flatnonzero(scores >= scores[best] - se)
        best = int(within[np.argmax(kappas[within])])
        return float(kappas[best]), {
            "kappa": [float(v) for v in kappas],
            "held_out_log_marginal": [float(v) for v in scores],
            "rule": "largest κ within one standard error of the best held-out score",
            "folds": by,
            "n_folds": n_fold,
        }

    def _bootstrap(self, prob: _Problem, theta: np.ndarray, counts: np.ndarray) -> np.ndarray:
        """Refit every replicate at once: damped Newton steps with fixed Hessians.

        All replicates lie near the full-data fit, so its Hessian, its likelihood part
        scaled by each replicate's total weight, is a good fixed preconditioner (a chord
        iteration); each step is two matrix products over all vehicles and replicates. A
        step that lowers a replicate's objective is undone and that replicate's step
        length halved (monotone ascent); every 12 steps the replicates still moving get
        their own exact Hessian. Replicates still moving after 80 steps get an exact
        trust-region refit (rare).
        """
        w_mean = counts.mean(axis=1)
        tot = counts.sum(axis=0)  # (B,)
        n_rep = counts.shape[1]
        # −∇²F = s·A + curv, A the likelihood part: a replicate of total weight tot_b has
        # about s_b = tot_b / Σw̄ times the full fit's likelihood curvature
        h_full = prob.hessian(theta, w_mean)
        lik_part = h_full - prob.curv
        scale = tot / max(float(w_mean.sum()), 1e-300)
        h_rep = scale[:, None, None] * lik_part[None] + prob.curv[None]
        pd = np.linalg.eigvalsh(h_rep)[:, 0] > 0
        h_rep[~pd] = h_full  # not positive definite there: the full fit's (it is)
        h_inv = np.linalg.inv(h_rep)  # (B, J, J)

        def objective(th: np.ndarray, cols: np.ndarray | slice) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            g = special.softmax(th, axis=1)
            m = prob.lik @ g.T  # (n, b)
            f = np.einsum("ib,ib->b", counts[:, cols], np.log(m)) - 0.5 * np.einsum(
                "bj,bj->b", th @ prob.curv, th
            )
            return f, g, m

        thetas = np.tile(theta, (n_rep, 1))  # (B, J)
        f, g, m = objective(thetas, slice(None))
        alpha = np.ones(n_rep)
        done = np.zeros(n_rep, bool)
        self.bootstrap_iterations_ = 0
        for it in range(1, 81):  # iterations, all replicates together
            if it % 12 == 0:
                # replicates far from the full fit converge slowly with its curvature:
                # give the ones still moving their own exact Hessian (n·J² each)
                for b in np.flatnonzero(~done):
                    h_b = prob.hessian(thetas[b], counts[:, b])
                    if np.linalg.eigvalsh(h_b)[0] > 0:
                        h_inv[b] = np.linalg.inv(h_b)
            grad = g * ((counts / m).T @ prob.lik) - tot[:, None] * g - thetas @ prob.curv
            newton = np.einsum("bjk,bk->bj", h_inv, grad)
            # settled when the Newton decrement, the objective's predicted gain from a
            # full step, is below 1e-7 nats (θ itself is a poor criterion: at nodes of
            # negligible mass it carries the gradient's rounding noise)
            done = 0.5 * np.einsum("bj,bj->b", grad, newton) < 1e-7
            step = newton * alpha[:, None]
            step /= np.maximum(1.0, np.abs(step).max(axis=1))[:, None]  # at most 1 per node
            self.bootstrap_iterations_ = it
            if done.all():
                break
            trial = thetas + step
            f_new, g_new, m_new = objective(trial, slice(None))
            better = f_new >= f - 1e-12 * np.abs(f)
            thetas[better], f[better], g[better] = trial[better], f_new[better], g_new[better]
            m[:, better] = m_new[:, better]
            alpha = np.where(better, np.minimum(1.0, 2.0 * alpha), 0.5 * alpha)
        self.bootstrap_refits_ = int((~done).sum())
        for b in np.flatnonzero(~done):  # replicates that did not settle (rare)
            thetas[b] = prob.fit(counts[:, b], thetas[b])
        return special.softmax(thetas, axis=1)

    # ------------------------------------------------------------------ outputs
    def _as_kde(self, masses: np.ndarray) -> GaussianKDE:
        w = np.maximum(masses, 1e-300)
        return GaussianKDE(
            bandwidth=float(self.node_spacing), support=tuple(map(float, self.support)), boundary="reflect"
        ).fit(self.nodes_, sample_weight=w / w.sum())

    def _kernel_matrix(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Densities at ``x`` of each node's reflected kernel, and each kernel's mass inside."""
        lo, hi = (float(v) for v in self.support)
        h = float(self.node_spacing)
        b = self.nodes_
        k = np.zeros((x.size, b.size))
        mass = np.zeros(b.size)
        for c in (b, 2 * lo - b, 2 * hi - b):  # the kernel and its two reflections
            k += np.exp(-0.5 * ((x[:, None] - c[None, :]) / h) ** 2) / (h * math.sqrt(2 * math.pi))
            mass += special.ndtr((hi - c) / h) - special.ndtr((lo - c) / h)
        return k, mass

    def _functionals(self, masses: np.ndarray) -> dict[str, np.ndarray]:
        """Density on a grid, mean, quantiles and share β < 0 of mass vectors (rows)."""
        lo, hi = (float(v) for v in self.support)
        x = np.linspace(lo, hi, _FUNCTIONAL_POINTS)
        k, mass = self._kernel_matrix(x)
        masses = np.atleast_2d(masses)
        dens = (masses @ k.T) / (masses @ mass)[:, None]  # (R, X)
        dx = np.diff(x)
        cdf = np.concatenate(
            [np.zeros((dens.shape[0], 1)), np.cumsum(0.5 * (dens[:, 1:] + dens[:, :-1]) * dx, axis=1)], axis=1
        )
        total = cdf[:, -1:]
        dens, cdf = dens / total, cdf / total
        mean = np.sum(0.5 * (dens[:, 1:] * x[1:] + dens[:, :-1] * x[:-1]) * dx, axis=1)
        qs = np.array(BAND_QUANTILES) / 100.0
        # first grid cell where the cdf reaches q, then linear inside it
        idx = np.clip((cdf[:, :, None] < qs[None, None, :]).sum(axis=1) - 1, 0, x.size - 2)  # (R, Q)
        rows = np.arange(cdf.shape[0])[:, None]
        c0, c1 = cdf[rows, idx], cdf[rows, idx + 1]
        t = np.where(c1 > c0, (qs[None, :] - c0) / np.where(c1 > c0, c1 - c0, 1.0), 0.0)
        quant = x[idx] + t * (x[idx + 1] - x[idx])
        share_neg = np.array([np.interp(0.0, x, c) for c in cdf]) if lo < 0 < hi else np.full(cdf.shape[0], float(hi <= 0))
        return {"x": x, "density": dens, "mean": mean, "quantiles": quant, "share_negative": share_neg}

    def uncertainty(self) -> dict[str, Any]:
        """Bootstrap band and intervals as plain data (what ``kde.pkl`` stores).

        Returns
        -------
        dict
            ``method``, ``n_replicates``, ``level``, ``resampling``, ``seed``; ``x``
            (β grid, 201 points), ``density`` (the fit), ``lower``, ``upper`` (pointwise
            band); ``mean``, ``share_negative`` and ``quantiles`` (``{"5": …}``), each
            ``[estimate, lower, upper]``.
        """
        self._check_fitted()
        if self.bootstrap_masses_ is None:
            raise NotFittedError("no bootstrap replicates: fit with n_bootstrap > 0")
        est = self._functionals(self.masses_)
        rep = self._functionals(self.bootstrap_masses_)
        a = (1.0 - float(self.level)) / 2.0
        lohi = lambda v: np.quantile(v, [a, 1.0 - a], axis=0)  # noqa: E731
        keep = np.linspace(0, _FUNCTIONAL_POINTS - 1, 201).astype(int)
        band = lohi(rep["density"][:, keep])

        def iv(e: float, r: np.ndarray) -> list[float]:
            lo_, hi_ = lohi(r)
            return [float(e), float(lo_), float(hi_)]

        return {
            "method": "bootstrap",
            "resampling": "recordings, then vehicles within recordings",
            "n_replicates": int(self.bootstrap_masses_.shape[0]),
            "level": float(self.level),
            "seed": self.random_state if self.random_state is None else int(self.random_state),
            "x": [float(v) for v in est["x"][keep]],
            "density": [float(v) for v in est["density"][0, keep]],
            "lower": [float(v) for v in band[0]],
            "upper": [float(v) for v in band[1]],
            "mean": iv(est["mean"][0], rep["mean"]),
            "share_negative": iv(est["share_negative"][0], rep["share_negative"]),
            "quantiles": {
                str(p): iv(est["quantiles"][0, i], rep["quantiles"][:, i])
                for i, p in enumerate(BAND_QUANTILES)
            },
        }

    def posterior(self, curves: Any, grid: Any, level: float | None = None) -> tuple[np.ndarray, ...]:
        """Posterior mean and central interval of each vehicle's β given the fitted g.

        Parameters
        ----------
        curves : array-like of shape (n, n_grid)
            Log-likelihood curves on ``grid`` (as for :meth:`fit`).
        grid : array-like of shape (n_grid,)
        level : float, optional
            Interval level (default ``self.level``, 0.9).

        Returns
        -------
        mean, lower, upper : ndarray of shape (n,)
            β (dimensionless). A flat curve gives the population's mean and interval.
        """
        self._check_fitted()
        level = float(self.level if level is None else level)
        lik = self._node_lik(np.asarray(curves, dtype=np.float64), np.asarray(grid, dtype=np.float64))
        post = lik * self.masses_
        post /= post.sum(axis=1, keepdims=True)
        mean = post @ self.nodes_
        # each node's mass spread evenly over its cell (clipped to the support): a
        # piecewise-linear posterior CDF, inverted per row
        lo, hi = (float(v) for v in self.support)
        half = 0.5 * float(self.node_spacing)
        edges = np.r_[lo, np.clip(self.nodes_[:-1] + half, lo, hi), hi]
        cdf = np.concatenate([np.zeros((post.shape[0], 1)), np.cumsum(post, axis=1)], axis=1)
        out = []
        for q in ((1 - level) / 2, (1 + level) / 2):
            idx = np.clip((cdf < q).sum(axis=1) - 1, 0, edges.size - 2)
            rows = np.arange(cdf.shape[0])
            c0, c1 = cdf[rows, idx], cdf[rows, idx + 1]
            t = np.where(c1 > c0, (q - c0) / np.where(c1 > c0, c1 - c0, 1.0), 0.0)
            out.append(edges[idx] + t * (edges[idx + 1] - edges[idx]))
        return mean, out[0], out[1]

    # the density interface, through the exported KDE
    def pdf(self, x: Any) -> np.ndarray:
        """Density at ``x`` [1/β] (of :attr:`kde_`)."""
        self._check_fitted()
        return self.kde_.pdf(x)

    def logpdf(self, x: Any) -> np.ndarray:
        """Log density at ``x`` (of :attr:`kde_`)."""
        self._check_fitted()
        return self.kde_.logpdf(x)

    def cdf(self, x: Any) -> np.ndarray:
        """CDF at ``x`` (of :attr:`kde_`)."""
        self._check_fitted()
        return self.kde_.cdf(x)

    def ppf(self, q: Any) -> np.ndarray:
        """Quantiles at probabilities ``q`` (of :attr:`kde_`)."""
        self._check_fitted()
        return self.kde_.ppf(q)

    def sample(self, n_samples: int = 1, random_state: Any = None) -> np.ndarray:
        """Draws from :attr:`kde_` (exact)."""
        self._check_fitted()
        return self.kde_.sample(n_samples, random_state=random_state)
