"""Candidate speed profiles at a decision point: ONE definition for the IRL and the generator.

At a decision point a driver at arc length ``s0`` [m] along its own path with speed ``v0``
[m/s] weighs ``K`` longitudinal profiles over a horizon of ``H`` steps of
:data:`~isgmt_data.behaviour.DT` s, commits to the chosen one for the first ``M ≤ H``
steps (``commit_steps``) and then decides again. Two candidate laws:

- ``law="accel"`` (default): candidate ``k`` holds the acceleration ``a_k`` over the
  horizon, ``a_k`` from ``-a_dec`` to ``+a_acc`` (``K`` levels, 0 among them when ``K``
  is odd), never accelerating past ``v_max`` nor reversing. Different levels differ from
  the first step on, so a short committed stretch of a trajectory tells which candidate
  was chosen.
- ``law="target"``: candidate ``k`` drives toward the target speed
  ``clip(v0 + Δ_k, 0, v_max)`` (``Δ_k`` evenly spaced in ``[-speed_band, +speed_band]``,
  the band clipped to ``[0, v_max]``) with ``a_acc`` / ``a_dec`` (or with the relaxation
  time ``relax_time``) and then holds it.

When a leader drives ahead on the same lane, each step's acceleration is capped by the
IDM interaction term toward the leader predicted at constant speed, so no candidate
drives into its leader.

Candidates whose committed stretch ends where, and as fast as, that of a lower-numbered
candidate (within ``prefix_tol``; the IDM cap, standing still or the speed cap merge
them) are dropped by :func:`distinct_prefixes`: an observer could not tell them apart, and a
choice between twins is not a choice. The synthetic drivers (:mod:`isgmt_data.synth`)
sample their choice from exactly the remaining profiles, and the IRL
(:mod:`isgmt_data.irl.features`) scores exactly these profiles and finds the chosen one
from the observed stretch (:func:`match_prefix`).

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
        Steps ``H`` of :data:`~isgmt_data.behaviour.DT` s over which candidates are
        scored (20 → 2 s).
    n_candidates : int
        Number ``K`` of candidate profiles per decision.
    law : {"accel", "target"}
        Candidate law (module docstring).
    commit_steps : int or None
        Steps ``M`` a driver executes its choice before deciding again (even, so that
        decisions fall on 25 Hz frames; ``≤ horizon_steps``). None: the whole horizon.
    prefix_tol : float
        Candidates whose speed at the end of the committed steps and mean speed over them
        both agree with a lower-numbered candidate's within this are twins and dropped
        [m/s].
    speed_band : float
        ``law="target"``: targets are ``v0 + linspace(-speed_band, speed_band, K)`` [m/s].
    a_acc, a_dec : float
        Largest acceleration / deceleration magnitude of the candidates [m/s²].
    idm_accel, idm_decel, idm_s0, idm_time_headway : float
        IDM interaction toward a leader (:func:`isgmt_data.idm.idm_acceleration`): max
        acceleration [m/s²], comfortable deceleration [m/s²], jam gap [m], time headway [s].
    b_max : float
        Physical braking limit [m/s²].
    relax_time : float or None
        ``law="target"`` only (default None: reach the target as fast as ``a_acc`` /
        ``a_dec`` allow). If set, candidates approach their target as ``(target − v) / relax_time``
        [s] (still clipped to ``a_acc`` / ``a_dec``), so candidates with nearby targets
        differ from the first step on.
    """

    horizon_steps: int = 20
    n_candidates: int = 17
    law: str = "accel"
    commit_steps: int | None = 2
    prefix_tol: float = 0.01
    speed_band: float = 6.0
    a_acc: float = 2.0
    a_dec: float = 5.0
    idm_accel: float = 3.0
    idm_decel: float = 2.0
    idm_s0: float = 3.0
    idm_time_headway: float = 1.5
    b_max: float = 8.0
    relax_time: float | None = None

    def __post_init__(self) -> None:
        if self.horizon_steps < 1:
            raise ValueError(f"horizon_steps must be >= 1, got {self.horizon_steps}")
        if self.n_candidates < 2:
            raise ValueError(f"n_candidates must be >= 2, got {self.n_candidates}")
        for name in ("speed_band", "a_acc", "a_dec", "idm_accel", "idm_decel", "b_max"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.relax_time is not None and not self.relax_time > 0:
            raise ValueError(f"relax_time must be > 0 or None, got {self.relax_time}")
        if self.law not in ("accel", "target"):
            raise ValueError(f"law must be 'accel' or 'target', got {self.law!r}")
        m = self.commit
        if m < 1 or m > self.horizon_steps:
            raise ValueError(f"commit_steps must be in [1, horizon_steps], got {self.commit_steps}")
        if not self.prefix_tol >= 0:
            raise ValueError(f"prefix_tol must be >= 0, got {self.prefix_tol}")

    @property
    def commit(self) -> int:
        """Steps ``M`` executed before the next decision (``commit_steps`` or ``H``)."""
        return self.horizon_steps if self.commit_steps is None else int(self.commit_steps)

    def accelerations(self) -> np.ndarray:
        """``law="accel"``: the ``K`` acceleration levels [m/s²], from ``-a_dec`` to ``+a_acc``.

        ``u = linspace(-1, 1, K)`` scaled by ``a_dec`` below 0 and by ``a_acc`` above, so
        braking and accelerating each get half of the levels and 0 is one when ``K`` is odd.
        """
        u = np.linspace(-1.0, 1.0, self.n_candidates)
        return np.where(u < 0, self.a_dec * u, self.a_acc * u)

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


def _profile_inputs(
    v0: np.ndarray, v_max: np.ndarray | float, leader_gap: np.ndarray | None, leader_speed: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`candidate_profiles`' inputs as float64 arrays of shape (n,): speed, speed
    limit, leader gap (``inf``: no leader) and leader speed (0 where unknown)."""
    v0 = np.asarray(v0, dtype=np.float64).reshape(-1)
    n = len(v0)
    vmax = np.broadcast_to(np.asarray(v_max, dtype=np.float64), (n,))
    if leader_gap is None:
        return v0, vmax, np.full(n, np.inf), np.zeros(n)
    gap0 = np.asarray(leader_gap, dtype=np.float64).reshape(n)
    u_lead = np.nan_to_num(np.asarray(leader_speed, dtype=np.float64).reshape(n), nan=0.0)
    return v0, vmax, gap0, u_lead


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
    v0, vmax, gap0, u_lead = _profile_inputs(v0, v_max, leader_gap, leader_speed)
    n = len(v0)
    accel = cfg.law == "accel"
    target = None if accel else cfg.targets(v0, vmax)  # (n, K)

    # numba is imported on first use only
    from isgmt_data.irl._candidates_kernel import profiles_kernel

    # one compiled pass per decision and candidate over the steps (the arithmetic of the
    # array version it replaced, the IDM leader term included)
    levels = cfg.accelerations() if accel else np.zeros(0)
    v, ds = profiles_kernel(
        np.ascontiguousarray(v0), np.ascontiguousarray(vmax, dtype=np.float64), np.ascontiguousarray(gap0),
        np.ascontiguousarray(u_lead), accel,
        levels, np.zeros((n, 0)) if accel else np.ascontiguousarray(target), float(cfg.relax_time or DT),
        DT, cfg.a_dec, cfg.a_acc, cfg.b_max, cfg.idm_accel, cfg.idm_decel, cfg.idm_s0,
        cfg.idm_time_headway, cfg.horizon_steps,
    )
    return Profiles(v=v, ds=ds)


def _committed_end(profiles: Profiles, steps: int) -> np.ndarray:
    """Speed [m/s] and distance / (steps·DT) [m/s] at the end of the committed stretch, (n, K, 2).

    The end of the stretch is what a 25 Hz recording shows exactly (an even number of
    0.1 s steps is a whole number of frames); the samples inside it fall between frames,
    where interpolating across a change of acceleration would blur the comparison. The
    distance is divided by the stretch's duration so that both are in m/s.
    """
    return np.stack([profiles.v[:, :, steps], profiles.ds[:, :, steps] / (steps * DT)], axis=-1)


def distinct_prefixes(profiles: Profiles, steps: int, tol: float) -> np.ndarray:
    """Which candidates an observer can tell from every lower-numbered one.

    Two candidates are twins when their speed and their distance travelled at the end of
    the first ``steps`` steps agree within ``tol`` (the distance divided by the
    stretch's duration, so both in m/s): a recording cannot tell which was chosen.

    Parameters
    ----------
    profiles : Profiles
        Shape ``(n, K, H + 1)``.
    steps : int
        Committed steps ``M``.
    tol : float
        [m/s].

    Returns
    -------
    ndarray of shape (n, K), bool
        False for a candidate that is a twin of an earlier one (candidate 0 is always True).
    """
    from isgmt_data.irl._candidates_kernel import distinct_kernel

    end = _committed_end(profiles, steps)
    # compiled: every pair of candidates once, without the (n, K, K, 2) temporaries
    return distinct_kernel(np.ascontiguousarray(end[..., 0]), np.ascontiguousarray(end[..., 1]), float(tol))


def match_prefix(
    profiles: Profiles, valid: np.ndarray, v_end: np.ndarray, ds_end: np.ndarray, steps: int
) -> tuple[np.ndarray, np.ndarray]:
    """The valid candidate nearest to the observed end of the committed stretch.

    Parameters
    ----------
    profiles : Profiles
        Shape ``(n, K, H + 1)``.
    valid : ndarray of shape (n, K), bool
        From :func:`distinct_prefixes`.
    v_end, ds_end : ndarray of shape (n,)
        Observed speed [m/s] and distance travelled [m] ``steps`` steps after the decision.
    steps : int
        ``M``.

    Returns
    -------
    choice : ndarray of shape (n,), int64
        Index of the chosen candidate.
    error : ndarray of shape (n,)
        Its distance to the observation in the units of :func:`distinct_prefixes` [m/s]
        (a few 1e-4 for a synthetic recording's own drivers, the CSV's rounding).
    """
    obs = np.stack([np.asarray(v_end, np.float64), np.asarray(ds_end, np.float64) / (steps * DT)], axis=-1)
    err = np.abs(_committed_end(profiles, steps) - obs[:, None, :]).max(axis=-1)
    err = np.where(valid, err, np.inf)
    choice = np.argmin(err, axis=1)
    return choice, err[np.arange(len(choice)), choice]
