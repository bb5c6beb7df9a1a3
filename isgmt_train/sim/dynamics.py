"""Longitudinal dynamics: IDM car following along route paths, by arc length.

Array functions over ``(n_worlds, n_vehicles)`` arrays (or any broadcastable arrays for
the elementwise ones). The arithmetic lives in the compiled kernels of
:mod:`isgmt_train.sim._kernels` (one scalar definition each, shared with the fused step
kernels); the functions here shape the arrays and document the units.
"""

from __future__ import annotations

import numpy as np

from isgmt_train.sim import _kernels

# the pose lookup reads the layout's tables, so it lives with the layout (scenarios)
from isgmt_train.sim.scenarios import Layout, poses, poses_trig  # noqa: F401  (re-exported)

#: Gap reported when there is no leader [m].
FREE_GAP = _kernels.FREE_GAP


def idm_acceleration(v, v_des, gap, v_lead, *, accel, decel, s0, time_headway, delta: float = 4.0):
    """Intelligent Driver Model acceleration [m/s²] (Treiber et al. 2000), as the simulator computes it.

    The compiled kernel of the step (:func:`isgmt_train.sim._kernels.idm`) over arrays:
    bit-identical to :func:`isgmt_data.idm.idm_acceleration` with the same arguments
    (held so by a parity test), with the same parameter names.

    Parameters
    ----------
    v, v_des : ndarray
        Own speed and desired speed [m/s].
    gap : ndarray
        Bumper-to-bumper distance to the leader [m] (``FREE_GAP`` when free).
    v_lead : ndarray
        Leader speed [m/s].
    accel, decel : ndarray or float
        Maximum acceleration and comfortable deceleration [m/s²].
    s0 : ndarray or float
        Jam gap [m].
    time_headway : ndarray or float
        Desired time headway [s].
    delta : float
        Acceleration exponent.

    Returns
    -------
    ndarray of the broadcast shape
        Acceleration [m/s²]; a vehicle with desired speed 0 brakes towards standstill.
    """
    args = np.broadcast_arrays(*(np.asarray(q, np.float64)
                                 for q in (v, v_des, gap, v_lead, accel, decel, s0, time_headway)))
    flat = [np.ascontiguousarray(q).reshape(-1) for q in args]
    out = np.empty(flat[0].shape)
    _kernels.idm_array(*flat, float(delta), out)
    return out.reshape(args[0].shape)


def idm_inverse_desired_speed(v, acc, *, accel, delta: float = 4.0):
    """Inverse dynamics for a free vehicle: the desired speed [m/s] giving acceleration ``acc``.

    Useful to recover policy actions from logged free-flow states (IRL); undefined
    (returns ``inf``) when ``acc >= accel``.

    Parameters
    ----------
    v, acc : array-like
        Speed [m/s] and acceleration [m/s²] of a free vehicle.
    accel : float
        IDM maximum acceleration [m/s²].
    delta : float
        Acceleration exponent.
    """
    ratio = 1.0 - np.asarray(acc) / accel
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ratio > 0, v / ratio ** (1.0 / delta), np.inf)


def lane_table(config, layout: Layout) -> tuple:
    """The ``lanes`` table the leader kernel reads under ``config`` (module docstring of ``_kernels``).

    ``layout.kernel_tables.lanes`` by default; with ``config.diverge_leaders`` the table
    whose diverging segments run on by their clearance (:meth:`Layout.diverge_lanes`).
    """
    if getattr(config, "diverge_leaders", False):
        return layout.diverge_lanes(config.vehicle_length, config.vehicle_width)
    return layout.kernel_tables.lanes


def leaders(state, length: float):
    """Nearest vehicle ahead on the same lane or a lane it merges into / diverges from.

    A vehicle ``j`` leads ``i`` when both are on a lane segment their routes share (``j``
    already on it, ``i`` on it or approaching it) and ``j``'s position mapped onto ``i``'s
    route is ahead of ``i``. A vehicle still on its own approach before a merge is not a
    leader: that is the conflict zones' business (yielding, gap acceptance). With
    ``state.config.diverge_leaders`` a segment ending at a diverge counts on by its
    clearance (:func:`lane_table`), as in the step. Computed per world over its present
    vehicles by :func:`isgmt_train.sim._kernels.leaders`.

    Parameters
    ----------
    state : WorldState
        Uses ``valid``, ``route``, ``s``, ``v`` (n_worlds, n_vehicles) and the layout.
    length : float
        Vehicle length [m].

    Returns
    -------
    gap : ndarray of shape (n_worlds, n_vehicles)
        Bumper-to-bumper gap to the leader [m] (``FREE_GAP`` if none).
    v_lead : ndarray of shape (n_worlds, n_vehicles)
        Leader speed [m/s] (own speed if none).
    """
    gap = np.empty(state.s.shape)
    v_lead = np.empty(state.s.shape)
    _kernels.leaders((state.valid, state.route, state.s, state.v), lane_table(state.config, state.layout),
                     float(length), gap, v_lead)
    return gap, v_lead


def integrate(s, v, acc, dt: float, max_brake: float):
    """Advance arc length and speed one step (speeds never negative).

    Parameters
    ----------
    s, v, acc : ndarray
        Arc length [m], speed [m/s], commanded acceleration [m/s²].
    dt : float
        Time step [s].
    max_brake : float
        Braking limit [m/s²] (acceleration is clipped to ``>= -max_brake``).

    Returns
    -------
    s_new, v_new : ndarray
    """
    args = np.broadcast_arrays(*(np.asarray(q, np.float64) for q in (s, v, acc)))
    flat = [np.ascontiguousarray(q).reshape(-1) for q in args]
    s_new, v_new = np.empty(flat[0].shape), np.empty(flat[0].shape)
    _kernels.integrate_array(*flat, float(dt), float(max_brake), s_new, v_new)
    return s_new.reshape(args[0].shape), v_new.reshape(args[0].shape)


def heading_trig(state) -> tuple[np.ndarray, np.ndarray]:
    """``cos(yaw)``, ``sin(yaw)`` of every slot, shape (n_worlds, n_vehicles) each.

    Memoised on the state (states are immutable; ``replace`` makes a new object without
    the memo). The step functions attach the values gathered from the layout's heading
    tables (:func:`attach_trig`), so the per-step ``cos`` / ``sin`` calls disappear;
    any other state computes them here once.
    """
    cached = state.__dict__.get("_trig")
    if cached is None:
        cached = (np.cos(state.yaw), np.sin(state.yaw))
        object.__setattr__(state, "_trig", cached)
    return cached


def attach_trig(state, cos_yaw: np.ndarray, sin_yaw: np.ndarray):
    """Memoise ``cos(state.yaw)``, ``sin(state.yaw)`` on ``state`` (see :func:`heading_trig`); returns it."""
    object.__setattr__(state, "_trig", (cos_yaw, sin_yaw))
    return state
