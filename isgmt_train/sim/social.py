"""Social vehicle policies: what each social slot wants to do this step.

A social policy maps a :class:`~isgmt_train.sim.state.WorldState` to a
:class:`SocialCommand`: a desired speed per slot and, optionally, a virtual stop line
(the vehicle waits before a conflict zone). The step function turns the command into
IDM accelerations. Policies are pluggable: the scripted baseline below, discrete speed
choices of a learned policy (:func:`command_from_actions`), or any callable with the
same signature.

The scripted model (default) is IDM with β-dependent gap acceptance at conflict zones
(crossings and merges): a vehicle goes when the time windows in which it and another
vehicle occupy the zone are separated by at least a margin ``τ(β) = gap_base +
gap_slope·(β − β_min)`` (β_min = :data:`isgmt_data.behaviour.BETA_MIN`); a vehicle
with the right of way only gives way to a vehicle that is already committed (inside the
zone or unable to stop) or would arrive first, with the margin reduced by
``priority_relief``. How hard a driver brakes to give way also grows with β
(``commit_decel_min + commit_decel_slope·(β − β_min)``; if it cannot stop braking that
hard, it treats the zone as committed and goes). Every constant is a
:class:`~isgmt_train.sim.config.SimConfig` field. So low β forces its way
(small, even negative, margins; little braking) and high β yields early and generously.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from isgmt_train.sim import _kernels
from isgmt_train.sim.state import WorldState


class SocialCommand(NamedTuple):
    """What the social slots do this step.

    Attributes
    ----------
    v_des : ndarray of shape (n_worlds, n_vehicles)
        Desired speed [m/s] (the ego column is ignored).
    stop_gap : ndarray of shape (n_worlds, n_vehicles) or None
        Distance from each vehicle's front bumper to a virtual stop line it must not
        pass [m] (``inf`` for none); ``None``: no stop lines.
    """

    v_des: np.ndarray
    stop_gap: np.ndarray | None = None


SocialPolicy = Callable[[WorldState], SocialCommand]


def command_from_actions(state: WorldState, actions) -> SocialCommand:
    """Command of a discrete-speed social policy.

    Parameters
    ----------
    state : WorldState
    actions : array-like of int, shape (n_worlds, n_social)
        Index into ``config.social_speeds`` per social slot (slowest to fastest).
    """
    speeds = np.asarray(state.config.social_speeds)
    a = np.asarray(actions)
    if a.shape != (state.n_worlds, state.n_vehicles - 1):
        from isgmt_data.errors import InputError

        raise InputError(
            f"social actions must have shape (n_worlds, n_social) = "
            f"{(state.n_worlds, state.n_vehicles - 1)}, got {a.shape}"
        )
    v_des = state.v_des.copy()
    v_des[:, 1:] = speeds[np.clip(a, 0, len(speeds) - 1)]
    return SocialCommand(v_des=v_des)


class ScriptedSocial:
    """β-dependent gap acceptance and yielding on top of IDM (the baseline social model).

    Stateless: parameters come from the state's config (``gap_base``, ``gap_slope``,
    ``priority_relief``, ``stop_margin``, ``commit_decel``, ``commit_decel_min``,
    ``commit_decel_slope``, ``max_brake``) and per-vehicle arrays (``beta``, ``v_des``,
    ``idm_accel``).
    """

    def __call__(self, state: WorldState) -> SocialCommand:
        """Command for every social slot of every world (see the module docstring)."""
        return SocialCommand(v_des=state.v_des, stop_gap=self.stop_gaps(state))

    @staticmethod
    def stop_gaps(state: WorldState) -> np.ndarray:
        """Distance to the nearest zone entry a vehicle must wait before [m] (inf: go).

        Only vehicles i that can still wait before one of their zones and vehicles j that
        have not cleared all of theirs are paired, per world, in a compiled kernel
        (:func:`isgmt_train.sim._kernels.stop_gaps`).

        Returns
        -------
        ndarray of shape (n_worlds, n_vehicles)
        """
        out = np.empty(state.s.shape)
        vehicles = (state.valid, state.route, state.s, state.v, state.v_des, state.idm_accel, state.beta)
        _kernels.stop_gaps(vehicles, state.layout.kernel_tables.zones, state.config.stop_gap_params, out)
        return out




