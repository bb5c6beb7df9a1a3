"""Simulation configuration: one frozen dataclass, validated once, apart from the state.

The physics time step is :data:`isgmt_data.behaviour.DT` (0.1 s) and nothing else: the
config has no ``dt`` field, so the simulator and the behaviour model cannot disagree.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from isgmt_data.behaviour import BETA_MIN, C_COL, C_EXIT, C_V, DT, RewardParams
from isgmt_data.errors import InputError
from isgmt_data.shapes import ROUNDABOUT, T_INTERSECTION, normalize_shape

#: The simulator's scenarios (shapes of :mod:`isgmt_data.shapes`) and the scene
#: (location) each is built from by default.
SCENARIOS: dict[str, str] = {T_INTERSECTION: "heckstrasse", ROUNDABOUT: "neuweiler"}


def normalise_scenario(name: str) -> str:
    """Canonical scenario name from any spelling of :func:`isgmt_data.shapes.normalize_shape`.

    Parameters
    ----------
    name : str
        e.g. ``"t-intersection"``, ``"T"``, ``"T_intersection"``, ``"intersection"``,
        ``"Roundabout"``.

    Returns
    -------
    str
        A key of :data:`SCENARIOS` (``"t-intersection"`` or ``"roundabout"``).

    Raises
    ------
    InputError
        When the name is no scenario of the simulator.
    """
    return normalize_shape(name, tuple(SCENARIOS), what="scenario")


BetaSource = float | str | Callable[[Any, int], Any]


@dataclass(frozen=True)
class SimConfig:
    """Everything that defines a simulated world except its random draws.

    Attributes
    ----------
    scenario : str
        ``"t-intersection"`` or ``"roundabout"``; any spelling that
        :func:`normalise_scenario` accepts (``"T"``, ``"intersection"``, …) is stored
        as the canonical name.
    scene : str or None
        Location whose geometry is used (``isgmt_data.scenes.get_scene``); ``None`` takes
        the scenario's default (``heckstrasse`` / ``neuweiler``).
    ego_route, social_routes : str, tuple of str or None
        Route names of the scene for the ego and for social vehicles; ``None`` takes the
        scenario's default (T-intersection: stem left turn vs. the main-road straight
        routes; roundabout: one arm-to-arm route vs. routes from the other arms).
    n_social : int
        Social vehicle slots per world (at most that many at once).
    time_limit : float
        Episode time limit [s]; reaching it truncates the episode.
    action_repeat : int
        Physics steps of ``DT`` per policy step (1: the policy acts every 0.1 s).
    ego_speeds : tuple of float
        Desired speeds [m/s] of the ego's discrete actions, ordered slowest to fastest.
    social_speeds : tuple of float
        Desired speeds [m/s] of a learned social policy's discrete actions (same order).
    idm_s0, idm_time_headway, idm_accel, idm_decel, idm_delta : float
        IDM jam gap [m], time headway [s], maximum acceleration [m/s²], comfortable
        deceleration [m/s²] and acceleration exponent (dimensionless).
    max_brake : float
        Physical braking limit [m/s²] (IDM can ask for more in an emergency).
    vehicle_length, vehicle_width : float
        Box of every vehicle [m].
    spawn_rate : float
        Poisson arrival rate of social vehicles per entry [veh/s].
    spawn_clearance : float
        A vehicle spawns only if no vehicle is within this distance of the entry [m].
    initial_gap_mean : float
        Mean extra spacing [m] (exponential, on top of ``spawn_clearance``) of the
        vehicles placed along the social routes at reset.
    speed_jitter : float
        Social desired speed = route desired speed × U(1 − jitter, 1 + jitter).
    n_neighbours : int
        K, the number of nearest social vehicles in the ego observation.
    obs_range : float
        Social vehicles farther than this from the ego [m] are reported absent; also the
        position scale of the observation.
    deadlock_time : float
        The ego standing (speed < 0.1 m/s) inside a conflict zone this long [s] counts as
        a collision (the authors' deadlock rule).
    beta : float, str or callable
        Social β source: a number, a spec string (``"normal:1.5,0.5"``,
        ``"uniform:-1,3"``) or a sampler ``(rng: numpy.random.Generator, n) -> betas``.
    beta_mode : str
        ``"scenario"``: one β per episode for all its social vehicles (SPEC §4);
        ``"vehicle"``: an independent β per spawned vehicle.
    max_vehicles_per_episode : int
        Size of the per-episode pool of per-vehicle βs (``beta_mode="vehicle"``); spawns
        beyond it reuse the pool cyclically.
    gap_base, gap_slope, priority_relief : float
        Scripted social model [s]: a vehicle accepts a gap in a conflict zone of at
        least ``gap_base + gap_slope·(β − β_min)`` seconds (β_min =
        :data:`isgmt_data.behaviour.BETA_MIN` = −1); a vehicle with right of way uses
        that margin minus ``priority_relief`` (negative: it forces its way).
    stop_margin : float
        Scripted social model: distance a yielding vehicle keeps to the zone entry [m].
    commit_decel : float
        Scripted social model: the deceleration [m/s²] by which a vehicle judges whether
        another one can still stop before a zone (if not, that one is committed).
    commit_decel_min, commit_decel_slope : float
        Scripted social model: a vehicle gives way only if it can stop braking at
        ``commit_decel_min + commit_decel_slope·(β − β_min)`` [m/s²] (capped at
        ``max_brake``; the slope in m/s² per unit of β); otherwise it goes.
    diverge_leaders : bool
        Off (the default): a vehicle leads another only while the centres of both are
        on a lane segment their routes share, so at a diverge the follower stops seeing
        the vehicle ahead once that one's centre passes the splitting point, though the
        boxes still overlap for about 8 m (social–social contacts just after a diverge,
        ``docs/simulator.md``, Dynamics). On: each segment that ends at a diverge is
        extended on both routes by the pair's geometric clearance
        (:meth:`~isgmt_train.sim.scenarios.Layout.diverge_clearance`, 6.3–8.2 m on the
        two scenes), in the step and in :func:`~isgmt_train.sim.dynamics.leaders` (the
        learned policies' observations). Off is bit-identical to the simulator before
        the option.
    speed_reward, goal_reward, collision_reward : float
        Ego reward per physics step, the behaviour model's ``r1`` (SPEC §3,
        :func:`isgmt_data.behaviour.r1` with ``v_ref`` = v_max, the top ego speed):
        ``speed_reward·v/v_max + goal_reward·1[goal] + collision_reward·1[collision]``.
        Defaults are the behaviour model's ``C_V``, ``C_EXIT`` and ``−C_COL``; see
        :attr:`ego_reward_params`.
    """

    scenario: str = T_INTERSECTION
    scene: str | None = None
    ego_route: str | None = None
    social_routes: tuple[str, ...] | None = None
    n_social: int = 12
    time_limit: float = 50.0
    action_repeat: int = 1
    ego_speeds: tuple[float, ...] = (0.0, 4.5, 9.0)
    social_speeds: tuple[float, ...] = (0.0, 4.5, 9.0)
    idm_s0: float = 3.0
    idm_time_headway: float = 1.5
    idm_accel: float = 3.0
    idm_decel: float = 2.0
    idm_delta: float = 4.0
    max_brake: float = 8.0
    vehicle_length: float = 4.5
    vehicle_width: float = 1.8
    spawn_rate: float = 0.25
    spawn_clearance: float = 10.0
    initial_gap_mean: float = 20.0
    speed_jitter: float = 0.1
    n_neighbours: int = 6
    obs_range: float = 50.0
    deadlock_time: float = 5.0
    beta: BetaSource = 1.0
    beta_mode: str = "scenario"
    max_vehicles_per_episode: int = 64
    gap_base: float = 0.5
    gap_slope: float = 0.75
    priority_relief: float = 1.5
    stop_margin: float = 1.0
    commit_decel: float = 4.0
    commit_decel_min: float = 2.0
    commit_decel_slope: float = 1.5
    diverge_leaders: bool = False
    speed_reward: float = C_V
    goal_reward: float = C_EXIT
    collision_reward: float = -C_COL

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "scenario", normalise_scenario(self.scenario))
        except InputError as exc:
            raise InputError(f"SimConfig: {exc}") from None
        if self.beta_mode not in ("scenario", "vehicle"):
            raise InputError(
                f"SimConfig: beta_mode must be 'scenario' or 'vehicle', got {self.beta_mode!r}"
            )
        if self.social_routes is not None and not isinstance(self.social_routes, tuple):
            object.__setattr__(self, "social_routes", tuple(self.social_routes))
        for name in ("ego_speeds", "social_speeds"):
            speeds = tuple(float(v) for v in getattr(self, name))
            object.__setattr__(self, name, speeds)
            if len(speeds) < 2 or any(b <= a for a, b in zip(speeds, speeds[1:], strict=False)) or speeds[0] < 0:
                raise InputError(
                    f"SimConfig.{name} must hold >= 2 speeds >= 0 m/s in increasing order "
                    f"(action indices slowest to fastest), got {speeds}"
                )
        positive = (
            "time_limit", "idm_time_headway", "idm_accel", "idm_decel", "idm_delta",
            "max_brake", "vehicle_length", "vehicle_width", "obs_range", "deadlock_time",
            "commit_decel", "commit_decel_min",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise InputError(f"SimConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("idm_s0", "spawn_rate", "spawn_clearance", "initial_gap_mean", "gap_slope",
                     "priority_relief", "stop_margin", "commit_decel_slope", "speed_reward",
                     "goal_reward"):
            if not getattr(self, name) >= 0:
                raise InputError(f"SimConfig.{name} must be >= 0, got {getattr(self, name)}")
        if not self.collision_reward <= 0:
            raise InputError(
                f"SimConfig.collision_reward is a cost and must be <= 0, got {self.collision_reward}"
            )
        if not 0 <= self.speed_jitter < 1:
            raise InputError(f"SimConfig.speed_jitter must be in [0, 1), got {self.speed_jitter}")
        if not (isinstance(self.n_social, int) and 0 <= self.n_social <= 64):
            raise InputError(f"SimConfig.n_social must be an int in [0, 64], got {self.n_social}")
        if not (isinstance(self.n_neighbours, int) and self.n_neighbours >= 1):
            raise InputError(f"SimConfig.n_neighbours must be an int >= 1, got {self.n_neighbours}")
        if not (isinstance(self.action_repeat, int) and self.action_repeat >= 1):
            raise InputError(f"SimConfig.action_repeat must be an int >= 1, got {self.action_repeat}")
        if self.max_steps < 1:
            raise InputError(
                f"SimConfig.time_limit ({self.time_limit} s) is shorter than one policy step "
                f"({self.action_repeat} x {DT} s)"
            )
        if self.max_vehicles_per_episode < 1:
            raise InputError("SimConfig.max_vehicles_per_episode must be >= 1")
        if not isinstance(self.diverge_leaders, (bool, np.bool_)):
            raise InputError(f"SimConfig.diverge_leaders must be True or False, got {self.diverge_leaders!r}")
        object.__setattr__(self, "diverge_leaders", bool(self.diverge_leaders))
        if not (isinstance(self.beta, (int, float, str)) or callable(self.beta)):
            raise InputError(
                f"SimConfig.beta must be a number, a spec string like 'normal:1.5,0.5' or a "
                f"sampler (rng, n) -> betas, got {type(self.beta).__name__}"
            )

    @property
    def dt(self) -> float:
        """Physics time step [s] (always :data:`isgmt_data.behaviour.DT`)."""
        return DT

    @property
    def max_steps(self) -> int:
        """Physics steps per episode before truncation."""
        return int(math.floor(self.time_limit / DT + 1e-9))

    @property
    def scene_name(self) -> str:
        """The location whose geometry the scenario uses."""
        return self.scene or SCENARIOS[self.scenario]

    @property
    def v_max(self) -> float:
        """Top ego speed [m/s], the normaliser of the ego's speed reward."""
        return self.ego_speeds[-1]

    @functools.cached_property
    def ego_reward_params(self) -> RewardParams:
        """The ego's reward as behaviour-model parameters (``v_ref`` = :attr:`v_max`).

        The ego reward is :func:`isgmt_data.behaviour.r1` with these (computed once per
        config).
        """
        return RewardParams(v_ref=self.v_max, c_v=self.speed_reward, c_exit=self.goal_reward,
                            c_col=-self.collision_reward)

    @functools.cached_property
    def stop_gap_params(self) -> tuple[float, ...]:
        """The scalar ``params`` of :func:`isgmt_train.sim._kernels.stop_gaps`, once per config.

        Half the vehicle length [m], β_min, gap_base [s], gap_slope [s], priority_relief,
        max_brake, commit_decel, commit_decel_min, commit_decel_slope [m/s²], stop_margin [m].
        """
        params = (0.5 * self.vehicle_length, BETA_MIN, self.gap_base, self.gap_slope,
                  self.priority_relief, self.max_brake, self.commit_decel, self.commit_decel_min,
                  self.commit_decel_slope, self.stop_margin)
        return tuple(float(q) for q in params)

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> SimConfig:
        """Build a config, refusing misspelled keys with the list of valid ones."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(kwargs) - names)
        if unknown:
            raise InputError(
                f"SimConfig: unknown option(s) {unknown}; valid options: {sorted(names)}"
            )
        return cls(**kwargs)
