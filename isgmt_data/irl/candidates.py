"""Candidate speed profiles at a decision point: ONE definition for the IRL and the generator.

At a decision point a driver at arc length ``s0`` [m] along its own path with speed ``v0``
[m/s] picks one of ``K`` longitudinal profiles, each executed for the whole horizon of
``H`` steps of :data:`~isgmt_data.behaviour.DT` s. Candidate ``k`` drives toward the
target speed ``clip(v0 + Δ_k, 0, v_max)`` (``Δ_k`` evenly spaced in
``[-speed_band, +speed_band]``, the band clipped to ``[0, v_max]``) with a constant
acceleration ``a_acc`` (or deceleration ``a_dec``) until it reaches the target, then
holds it. When a leader drives ahead on the
same lane, each step's acceleration is capped by the IDM interaction term toward the
leader predicted at constant speed, so no candidate drives into its leader.

The synthetic drivers (:mod:`isgmt_data.synth`) sample their choice from exactly these
profiles and the IRL (:mod:`isgmt_data.irl.features`) scores exactly these profiles, with
the observed one swapped in for its nearest neighbour (:func:`replace_nearest`).

Speeds are piecewise linear between steps, so the displacement of a step is the
trapezoid of its end speeds, exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from isgmt_data.behaviour import DT


@dataclass(frozen=True)
class CandidateConfig:
    """How candidate profiles are built (shared by generator and IRL).

    Attributes
    ----------
    horizon_steps : int
        Steps ``H`` of :data:`~isgmt_data.behaviour.DT` s per decision (20 → 2 s).
    n_candidates : int
        Number ``K`` of candidate profiles per decision.
    speed_band : float
        Targets are ``v0 + linspace(-speed_band, speed_band, K)`` [m/s].
    a_acc, a_dec : float
        Acceleration / deceleration magnitude toward the target [m/s²].
    idm_a, idm_b, idm_s0, idm_t : float
        IDM interaction toward a leader: max acceleration [m/s²], comfortable
        deceleration [m/s²], jam gap [m], time headway [s].
    b_max : float
        Physical braking limit [m/s²].
    relax_time : float or None
        Experimental (default None: reach the target as fast as ``a_acc`` / ``a_dec``
        allow). If set, candidates approach their target as ``(target − v) / relax_time``
        [s] (still clipped to ``a_acc`` / ``a_dec``), so candidates with nearby targets
        differ from the first step on.
    """

    horizon_steps: int = 20
    n_candidates: int = 13
    speed_band: float = 6.0
    a_acc: float = 2.0
    a_dec: float = 5.0
    idm_a: float = 3.0
    idm_b: float = 2.0
    idm_s0: float = 3.0
    idm_t: float = 1.5
    b_max: float = 8.0
    relax_time: float | None = None

    def __post_init__(self) -> None:
        if self.horizon_steps < 1:
            raise ValueError(f"horizon_steps must be >= 1, got {self.horizon_steps}")
        if self.n_candidates < 2:
            raise ValueError(f"n_candidates must be >= 2, got {self.n_candidates}")
        for name in ("speed_band", "a_acc", "a_dec", "idm_a", "idm_b", "b_max"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.relax_time is not None and not self.relax_time > 0:
            raise ValueError(f"relax_time must be > 0 or None, got {self.relax_time}")

    @property
    def horizon_s(self) -> float:
        """Horizon length [s]."""
        return self.horizon_steps * DT

    def targets(self, v0: np.ndarray, v_max: np.ndarray) -> np.ndarray:
        """Target speeds [m/s] of shape ``(n, K)`` for speeds ``v0`` of shape ``(n,)``.

        ``K`` evenly spaced targets from ``max(0, v_c − speed_band)`` to
        ``min(v_max, v_c + speed_band)`` with ``v_c = min(v0, v_max)``: the band is
        clipped to ``[0, v_max]`` but never collapses, so the candidates stay distinct.
        """
        v0 = np.asarray(v0, dtype=np.float64)
        vmax = np.broadcast_to(np.asarray(v_max, np.float64), v0.shape)
        vc = np.minimum(v0, vmax)
        lo = np.maximum(vc - self.speed_band, 0.0)
        hi = np.minimum(vc + self.speed_band, vmax)
        u = np.linspace(0.0, 1.0, self.n_candidates)
        return lo[:, None] + (hi - lo)[:, None] * u[None, :]

    def max_reach(self, v0: np.ndarray) -> np.ndarray:
        """Upper bound [m] on the distance any candidate covers within the horizon."""
        t = self.horizon_s
        return np.asarray(v0, dtype=np.float64) * t + 0.5 * self.a_acc * t * t


@dataclass(frozen=True)
class Profiles:
    """Speed profiles of ``n`` decisions × ``K`` candidates over ``H + 1`` step times.

    Attributes
    ----------
    v : ndarray of shape (n, K, H + 1)
        Speed [m/s] at step times ``0, DT, …, H·DT`` (``v[..., 0]`` is the current speed).
    ds : ndarray of shape (n, K, H + 1)
        Distance travelled along the own path since the decision [m] (``ds[..., 0] == 0``).
    """

    v: np.ndarray
    ds: np.ndarray

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(n, K, H + 1)``."""
        return tuple(self.v.shape)  # type: ignore[return-value]


def _idm_interaction(v: np.ndarray, dv: np.ndarray, gap: np.ndarray, cfg: CandidateConfig):
    """IDM acceleration with free term 0 (the target law supplies the free part)."""
    s_star = cfg.idm_s0 + np.maximum(v * cfg.idm_t + v * dv / (2.0 * np.sqrt(cfg.idm_a * cfg.idm_b)), 0.0)
    return cfg.idm_a * (1.0 - (s_star / np.maximum(gap, 0.1)) ** 2)


def candidate_profiles(
    v0: np.ndarray,
    v_max: np.ndarray | float,
    leader_gap: np.ndarray | None = None,
    leader_speed: np.ndarray | None = None,
    config: CandidateConfig | None = None,
) -> Profiles:
    """The candidate profiles of ``n`` decisions at once.

    Parameters
    ----------
    v0 : array-like of shape (n,)
        Speed at the decision time [m/s].
    v_max : float or array-like of shape (n,)
        Highest target speed [m/s] (the speed limit).
    leader_gap : array-like of shape (n,), optional
        Bumper-to-bumper gap to the leader on the same lane at the decision time [m];
        ``inf`` where there is none.
    leader_speed : array-like of shape (n,), optional
        Leader speed [m/s], assumed constant over the horizon.
    config : CandidateConfig, optional

    Returns
    -------
    Profiles
        ``v`` and ``ds`` of shape ``(n, K, H + 1)``.
    """
    cfg = config or CandidateConfig()
    v0 = np.asarray(v0, dtype=np.float64).reshape(-1)
    n = len(v0)
    vmax = np.broadcast_to(np.asarray(v_max, dtype=np.float64), (n,))
    target = cfg.targets(v0, vmax)  # (n, K)
    if leader_gap is None:
        gap0 = np.full(n, np.inf)
        u_lead = np.zeros(n)
    else:
        gap0 = np.asarray(leader_gap, dtype=np.float64).reshape(n)
        u_lead = np.nan_to_num(np.asarray(leader_speed, dtype=np.float64).reshape(n), nan=0.0)
    has_leader = np.isfinite(gap0)[:, None]
    gap0f = np.where(np.isfinite(gap0), gap0, 0.0)[:, None]

    H, K = cfg.horizon_steps, cfg.n_candidates
    v = np.empty((n, K, H + 1))
    ds = np.empty((n, K, H + 1))
    v[:, :, 0] = v0[:, None]
    ds[:, :, 0] = 0.0
    vi = np.repeat(v0[:, None], K, axis=1)
    si = np.zeros((n, K))
    for i in range(1, H + 1):
        a = np.clip((target - vi) / (cfg.relax_time or DT), -cfg.a_dec, cfg.a_acc)
        if np.any(has_leader):
            gap = gap0f + u_lead[:, None] * (i - 1) * DT - si
            a_int = _idm_interaction(vi, vi - u_lead[:, None], gap, cfg)
            a = np.where(has_leader, np.minimum(a, a_int), a)
        a = np.maximum(a, -cfg.b_max)
        v_new = np.maximum(vi + a * DT, 0.0)
        si = si + 0.5 * (vi + v_new) * DT
        vi = v_new
        v[:, :, i] = vi
        ds[:, :, i] = si
    return Profiles(v=v, ds=ds)


def replace_nearest(profiles: Profiles, v_obs: np.ndarray, ds_obs: np.ndarray) -> tuple[Profiles, np.ndarray]:
    """Put the observed profile in slot 0, dropping the generated candidate nearest to it.

    Parameters
    ----------
    profiles : Profiles
        Generated candidates, shape ``(n, K, H + 1)``.
    v_obs, ds_obs : ndarray of shape (n, H + 1)
        Observed speed [m/s] and distance since the decision [m] at the step times.

    Returns
    -------
    Profiles
        Shape ``(n, K, H + 1)``: slot 0 observed, slots 1.. the remaining candidates in
        their original order.
    nearest : ndarray of shape (n,), int64
        Index of the dropped candidate (the driver's choice when the observation is
        exactly one of them).
    """
    v_obs = np.asarray(v_obs, dtype=np.float64)
    ds_obs = np.asarray(ds_obs, dtype=np.float64)
    dist = np.mean((profiles.v - v_obs[:, None, :]) ** 2, axis=2)
    nearest = np.argmin(dist, axis=1)
    n, K, _ = profiles.v.shape
    keep = np.ones((n, K), dtype=bool)
    keep[np.arange(n), nearest] = False
    rest_v = profiles.v[keep].reshape(n, K - 1, -1)
    rest_ds = profiles.ds[keep].reshape(n, K - 1, -1)
    v = np.concatenate([v_obs[:, None, :], rest_v], axis=1)
    ds = np.concatenate([ds_obs[:, None, :], rest_ds], axis=1)
    return Profiles(v=v, ds=ds), nearest
