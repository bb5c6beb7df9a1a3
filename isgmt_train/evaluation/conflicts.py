"""Closeness to a collision along the routes: only vehicles whose path conflicts with the ego's.

The plain time-to-collision of :mod:`isgmt_train.evaluation.rollout` (a vehicle's
clearance over the rate it closes it) saturates on a trained ego: traffic passing in the
next lane or in front of the waiting ego closes its centre distance fast in nearly every
episode, whether or not the two paths ever meet there (``docs/evaluation.md``). The
conflict time of this module asks the layout which paths meet, and where:

- **conflict points** (crossings and merges of the two routes): at present speeds, the
  ego reaches its point of the conflict at ``t_ego`` and the other vehicle its point at
  ``t_other`` (0 while the body covers the point); the conflict time is the predicted
  time gap ``|t_ego − t_other|`` by which they would miss each other there (the
  "time advantage", a predicted post-encroachment time; Laureshyn, Svensson & Hydén
  2010). A vehicle past the point (by more than half a length), or standing before it,
  has no arrival, so no conflict: a waiting ego is in no conflict with the traffic that
  passes in front of it, and traffic in the other lane, behind a crossing the ego has
  passed, never counts;
- **shared lanes** (after a merge, or the same lane): while both are on the shared
  segment, the bumper-to-bumper gap along the lane over the follower's closing speed
  (the time-to-collision of car following; either of the two may be the follower).

Per social vehicle, the smallest of these is its conflict time [s] (inf: no conflict
ahead at present speeds). Every quantity is an array over worlds and slots.
"""

from __future__ import annotations

import numpy as np

from isgmt_train.sim.scenarios import MAX_CONFLICTS, MAX_SHARED
from isgmt_train.sim.state import EGO

__all__ = ["conflict_time"]

#: Speeds below this [m/s] count as standing (a standing vehicle arrives nowhere).
_STANDING = 1e-3
#: The conflict points per layout, built on first use: (MAX_CONFLICTS, R·R, 2) arrays.
_POINTS: dict[int, tuple[object, np.ndarray]] = {}


def _conflict_points(layout) -> np.ndarray:
    """``(MAX_CONFLICTS, R·R, 2)`` [m]: conflict k of route pair ``a·R + b`` at arc
    ``point_a`` on a and ``point_b`` on b (NaN: no such conflict), in the order in which
    :func:`isgmt_train.sim.scenarios.build_layout` numbers the zones (diverges skipped,
    each conflict in both orders)."""
    hit = _POINTS.get(id(layout))
    if hit is not None and hit[0] is layout:
        return hit[1]
    R = layout.n_routes
    idx = {name: i for i, name in enumerate(layout.names)}
    pts = np.full((MAX_CONFLICTS, R * R, 2), np.nan)
    count = np.zeros(R * R, int)
    for c0 in layout.scene.conflicts:
        if c0.kind == "diverge":
            continue
        for c in (c0, c0.swapped()):
            if c.route_a not in idx or c.route_b not in idx:
                continue
            pair = idx[c.route_a] * R + idx[c.route_b]
            if count[pair] < MAX_CONFLICTS:
                pts[count[pair], pair] = (c.point_a, c.point_b)
            count[pair] += 1
    _POINTS[id(layout)] = (layout, pts)
    return pts


def _arrival(s: np.ndarray, v: np.ndarray, point: np.ndarray, half_length: float) -> np.ndarray:
    """Time [s] until a body at arc ``s`` [m] moving at ``v`` [m/s] reaches ``point`` [m]:
    0 while it covers the point, inf when standing before it or past it, NaN without a point."""
    moving = v > _STANDING
    with np.errstate(invalid="ignore"):
        ahead = (point - half_length - s) / np.where(moving, v, 1.0)
        t = np.where(np.abs(s - point) <= half_length, 0.0,
                     np.where((s < point) & moving, ahead, np.inf))
    return np.where(np.isnan(point), np.nan, t)


def conflict_time(state, half_length: float) -> np.ndarray:
    """Conflict time [s] of the ego with each social slot (see the module docstring).

    Parameters
    ----------
    state : WorldState
        The simulator state (``route``, ``s``, ``v``, ``valid``, ``layout``).
    half_length : float
        Half a vehicle length [m]: a body covers a point while its centre is within this.

    Returns
    -------
    ndarray of shape (n_worlds, n_vehicles − 1), float64
        Per social slot: the predicted time gap at a conflict point ahead of both, or the
        car-following time-to-collision on a shared lane, whichever is smaller; inf for
        empty slots and vehicles in no conflict.
    """
    lay = state.layout
    R = lay.n_routes
    out = np.full((state.valid.shape[0], state.valid.shape[1] - 1), np.inf)
    w, j = np.nonzero(state.valid[:, EGO + 1:])  # the present social vehicles only
    j = j + EGO + 1
    pair = state.route[w, EGO] * R + state.route[w, j]
    rel = lay.relation[pair]  # bit 1: a shared lane, bit 2: a conflict zone
    keep = rel > 0
    w, j, pair, rel = w[keep], j[keep], pair[keep], rel[keep]
    if w.size == 0:
        return out
    s_e, v_e = state.s[w, EGO], state.v[w, EGO]
    s_j, v_j = state.s[w, j], state.v[w, j]
    best = np.full(w.size, np.inf)
    pts = _conflict_points(lay)
    with np.errstate(invalid="ignore"):
        for k in range(MAX_CONFLICTS):  # two conflicts at most per route pair
            p = pts[k][pair]
            gap = np.abs(_arrival(s_e, v_e, p[:, 0], half_length) - _arrival(s_j, v_j, p[:, 1], half_length))
            best = np.where(gap < best, gap, best)  # inf − inf and NaN compare False
        share = lay.stacked["share"]
        for k in range(MAX_SHARED):
            seg = share[k][pair].astype(np.float64)  # a0, a1, b0, b1 (NaN: none)
            on = (s_e >= seg[:, 0]) & (s_e <= seg[:, 1]) & (s_j >= seg[:, 2]) & (s_j <= seg[:, 3])
            u_e, u_j = s_e - seg[:, 0], s_j - seg[:, 2]  # positions along the shared lane
            gap = np.maximum(np.abs(u_j - u_e) - 2.0 * half_length, 0.0)
            closing = np.where(u_j > u_e, v_e - v_j, v_j - v_e)  # the follower's speed excess
            t = np.where(on & (closing > 1e-9), gap / np.where(closing > 1e-9, closing, 1.0), np.inf)
            best = np.minimum(best, t)
    out[w, j - EGO - 1] = best
    return out
