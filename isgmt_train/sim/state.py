"""World state: a dataclass of arrays batched over worlds and vehicle slots.

Vehicle arrays have shape ``(n_worlds, n_vehicles)`` with ``n_vehicles = 1 + n_social``:
slot 0 is the ego, slots 1… are social vehicles; ``valid`` marks occupied slots. Per-world
arrays have shape ``(n_worlds,)``. The step functions never modify a state in place; they
return a new one (arrays that did not change are shared).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.scenarios import Layout

#: Slot of the ego vehicle.
EGO = 0
#: Memoised derived arrays and the one field each depends on (states are immutable, so a
#: copy that keeps that field can keep the memo): cos / sin of the headings.
_MEMO_DEPS = {"_trig": "yaw"}


@dataclass(frozen=True, eq=False)
class WorldState:
    """State of ``n_worlds`` worlds.

    Attributes
    ----------
    config : SimConfig
        Static configuration (not an array).
    layout : Layout
        Static compiled geometry (not an array).
    valid : ndarray of shape (n_worlds, n_vehicles), bool
        Occupied slots (the ego slot is always valid).
    route : ndarray of shape (n_worlds, n_vehicles), int64
        Route index into ``layout.names``.
    s : ndarray of shape (n_worlds, n_vehicles), float64
        Arc length along the route [m].
    v : ndarray of shape (n_worlds, n_vehicles), float64
        Speed [m/s], >= 0.
    x, y, yaw : ndarray of shape (n_worlds, n_vehicles), float64
        Position [m] and heading [rad], derived from (route, s).
    v_des : ndarray of shape (n_worlds, n_vehicles), float64
        Desired speed of each vehicle [m/s] (social: its route's free speed, jittered;
        the ego: set by its action each step).
    beta : ndarray of shape (n_worlds, n_vehicles), float64
        Social aggressiveness β (NaN in the ego slot and in empty slots).
    idm_s0, idm_time_headway, idm_accel, idm_decel : ndarray of shape (n_worlds, n_vehicles), float64
        Per-vehicle IDM jam gap [m], desired time headway [s], maximum acceleration and
        comfortable deceleration [m/s²] (the names of :mod:`isgmt_data.idm`, prefixed).
    vehicle_id : ndarray of shape (n_worlds, n_vehicles), int64
        Spawn counter of the vehicle within its episode (-1: empty; 0: the ego).
    standing : ndarray of shape (n_worlds,), float64
        How long the ego has stood still inside a conflict zone [s].
    t : ndarray of shape (n_worlds,), int64
        Physics steps since the episode started.
    episode : ndarray of shape (n_worlds,), int64
        Episodes started in each world (the first is 0).
    n_spawned : ndarray of shape (n_worlds,), int64
        Social vehicles spawned this episode.
    world_beta : ndarray of shape (n_worlds,), float64
        The episode's scenario-level β (``beta_mode="scenario"``; NaN otherwise).
    beta_pool : ndarray of shape (n_worlds, max_vehicles_per_episode), float64
        Per-vehicle βs of the episode, taken in spawn order (``beta_mode="vehicle"``).
    key, counter : ndarray of shape (n_worlds,), uint64
        Counter-based random stream of each world (see ``_random``).
    world_index : ndarray of shape (n_worlds,), int64
        Global index of each world (seeding across ``num_envs`` splits).
    """

    config: SimConfig
    layout: Layout
    valid: np.ndarray
    route: np.ndarray
    s: np.ndarray
    v: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    v_des: np.ndarray
    beta: np.ndarray
    idm_s0: np.ndarray
    idm_time_headway: np.ndarray
    idm_accel: np.ndarray
    idm_decel: np.ndarray
    vehicle_id: np.ndarray
    standing: np.ndarray
    t: np.ndarray
    episode: np.ndarray
    n_spawned: np.ndarray
    world_beta: np.ndarray
    beta_pool: np.ndarray
    key: np.ndarray
    counter: np.ndarray
    world_index: np.ndarray

    @property
    def n_worlds(self) -> int:
        """Number of worlds."""
        return self.valid.shape[0]

    @property
    def n_vehicles(self) -> int:
        """Slots per world (ego + social)."""
        return self.valid.shape[1]

    def replace(self, **changes) -> WorldState:
        """A copy with some fields replaced (no array is copied).

        Values memoised on the state that depend only on fields left unchanged (see
        ``_MEMO_DEPS``) are carried over to the copy.
        """
        new = replace(self, **changes)
        memo = self.__dict__
        for name, dep in _MEMO_DEPS.items():
            if name in memo and dep not in changes:
                object.__setattr__(new, name, memo[name])
        return new

    def array_fields(self) -> list[str]:
        """Names of the array fields (everything but ``config`` and ``layout``)."""
        return [f.name for f in fields(self) if f.name not in ("config", "layout")]

    def take(self, worlds: np.ndarray) -> WorldState:
        """The sub-state of some worlds (index or boolean mask along axis 0)."""
        return replace(self, **{n: getattr(self, n)[worlds] for n in self.array_fields()})

    def where(self, mask: np.ndarray, other: WorldState) -> WorldState:
        """Per world: ``other``'s arrays where ``mask`` (shape (n_worlds,)), else ours."""
        out = {}
        for n in self.array_fields():
            a, b = getattr(self, n), getattr(other, n)
            m = mask.reshape((-1,) + (1,) * (a.ndim - 1))
            out[n] = np.where(m, b, a)
        return replace(self, **out)
