"""Longitudinal dynamics: IDM car following along route paths, by arc length.

Every function is elementwise or pairwise over ``(n_worlds, n_vehicles)`` arrays; pairs
are ``(n_worlds, n_vehicles, n_vehicles)`` with ``[w, i, j]`` = vehicle ``i`` looking at
vehicle ``j``.
"""

from __future__ import annotations

import functools

import numpy as np

from isgmt_train.sim.scenarios import Layout

#: Gap reported when there is no leader [m].
FREE_GAP = 1e6
_BIG = 1e7


def idm_acceleration(v, v_des, gap, v_lead, s0, T, a, b, delta: float = 4.0):
    """Intelligent Driver Model acceleration [m/s²] (Treiber et al. 2000).

    Parameters
    ----------
    v, v_des : ndarray
        Own speed and desired speed [m/s].
    gap : ndarray
        Bumper-to-bumper distance to the leader [m] (``FREE_GAP`` when free).
    v_lead : ndarray
        Leader speed [m/s].
    s0, T, a, b : ndarray or float
        Jam gap [m], time headway [s], maximum acceleration and comfortable
        deceleration [m/s²].
    delta : float
        Acceleration exponent.

    Returns
    -------
    ndarray of the broadcast shape
        Acceleration [m/s²]; a vehicle with desired speed 0 brakes towards standstill.
    """
    dv = v - v_lead
    s_star = s0 + np.maximum(0.0, v * T + v * dv / (2.0 * np.sqrt(a * b)))
    ratio = v / np.maximum(v_des, 1e-3)
    if delta == 4.0:  # np.power with a float exponent is ~20x slower than two squares
        ratio = ratio * ratio
        ratio = ratio * ratio
    else:
        ratio = ratio**delta
    free = np.where(v_des > 0.0, 1.0 - ratio, -v / 0.5)
    q = s_star / np.maximum(gap, 0.1)
    return a * (np.minimum(free, 1.0) - q * q)


def idm_inverse_desired_speed(v, acc, a, delta: float = 4.0):
    """Inverse dynamics for a free vehicle: the desired speed [m/s] giving acceleration ``acc``.

    Useful to recover policy actions from logged free-flow states (IRL); undefined
    (returns ``inf``) when ``acc >= a``.
    """
    ratio = 1.0 - np.asarray(acc) / a
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ratio > 0, v / ratio ** (1.0 / delta), np.inf)


def route_pairs(state) -> np.ndarray:
    """Ordered route-pair index ``route[w, i] · R + route[w, j]``, shape (n_worlds, n_v, n_v).

    Computed once per state and memoised on it (states are immutable).
    """
    cached = state.__dict__.get("_route_pairs")
    if cached is None:
        r = state.route.astype(np.intp)
        cached = (r * state.layout.n_routes)[:, :, None] + r[:, None, :]
        object.__setattr__(state, "_route_pairs", cached)
    return cached


def related_pairs(rows, cols, pair, relation):
    """Compact list of vehicle pairs ``(w, i, j)``, ``i != j``, whose routes are related.

    Parameters
    ----------
    rows, cols : ndarray of shape (n_worlds, n_vehicles), bool
        Which vehicles may be ``i`` (the one deciding) and ``j`` (the one looked at).
    pair : ndarray of shape (n_worlds, n_vehicles, n_vehicles), int
        Route-pair index (:func:`route_pairs`).
    relation : ndarray of shape (R * R,), bool
        Which ordered route pairs are related.

    Returns
    -------
    fi, fj : ndarray of shape (n_pairs,), int
        Flat indices ``w · n_vehicles + i`` and ``w · n_vehicles + j``, sorted by (w, i, j).
    p : ndarray of shape (n_pairs,), int
        Route-pair index of each pair.
    """
    n_w, n_v = rows.shape
    m = relation.take(pair)
    m &= rows[:, :, None]
    m &= cols[:, None, :]
    m &= ~np.eye(n_v, dtype=bool)[None]
    idx = np.flatnonzero(m)
    gi, gj = _flat_grids(n_w, n_v)
    return gi.take(idx), gj.take(idx), pair.reshape(-1).take(idx)


@functools.lru_cache(maxsize=8)
def _flat_grids(n_w: int, n_v: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat vehicle indices ``w·n_v + i`` and ``w·n_v + j`` of the (w, i, j) pair grid.

    int32 where it fits: gathering from these tables is the pair list's main cost, and
    half-width entries halve its memory traffic.
    """
    dt = np.int32 if n_w * n_v < 2**31 else np.int64
    base = (np.arange(n_w, dtype=dt) * dt(n_v))[:, None, None]
    gi = (base + np.arange(n_v, dtype=dt)[None, :, None] + np.zeros((1, 1, n_v), dt)).reshape(-1)
    gj = (base + np.arange(n_v, dtype=dt)[None, None, :] + np.zeros((1, n_v, 1), dt)).reshape(-1)
    return gi, gj


#: Below this fraction of occupied ``i`` slots, candidate pairs come from the compact
#: list of ``i`` rows (``n_i × n_vehicles`` cells); above it from the dense
#: ``(n_worlds, n, n)`` byte grid. Both give the same pairs in the same order; the dense
#: grid's byte-wide operations win when most slots are occupied (the roundabout's ≈ 9 of
#: 13), the row list when few are (the T-intersection's ≈ 4-5, or the gap-acceptance
#: rows: only vehicles still before a zone). Measured crossover ≈ 0.3.
DENSE_ROW_FRACTION = 0.3


def candidate_pairs(rows, cols, *, upper: bool = False):
    """Flat indices of the pairs ``(w, i, j)`` with ``rows[w, i] & cols[w, j]``, ``i != j``.

    Parameters
    ----------
    rows, cols : ndarray of shape (n_worlds, n_vehicles), bool
    upper : bool
        Only ``i < j`` (unordered pairs).

    Returns
    -------
    fi, fj : ndarray of shape (n_pairs,), int32 (int64 for huge batches)
        ``w · n_vehicles + i`` and ``w · n_vehicles + j``, sorted by (w, i, j).
    """
    n_w, n_v = rows.shape
    ii = np.flatnonzero(rows)
    if len(ii) >= DENSE_ROW_FRACTION * rows.size:
        m = rows[:, :, None] & cols[:, None, :]
        m &= _upper(n_v) if upper else _off_diagonal(n_v)
        idx = np.flatnonzero(m)
        gi, gj = _flat_grids(n_w, n_v)
        return gi.take(idx), gj.take(idx)
    dt = np.int32 if rows.size < 2**31 else np.int64
    ii = ii.astype(dt)
    own = ii % dt(n_v)
    cand = (ii - own)[:, None] + np.arange(n_v, dtype=dt)[None, :]
    m = cols.reshape(-1).take(cand)
    m &= (np.arange(n_v, dtype=dt)[None, :] > own[:, None]) if upper else (cand != ii[:, None])
    sel = np.flatnonzero(m)
    return ii.take(sel // n_v), cand.reshape(-1).take(sel)


def route_grids(state):
    """Dense route-pair grids of every slot pair, memoised while ``state.route`` is unchanged.

    Routes only change at spawn and at autoreset, which update the grids' rows and
    columns of the slots they fill (:func:`update_route_grids`) instead of rebuilding
    them, so the per-step pair lists skip two route gathers and the relation lookup.

    Returns
    -------
    pair : ndarray of shape (n_worlds, n_vehicles, n_vehicles), int16
        Ordered route-pair index ``route[w, i] · R + route[w, j]``.
    share, conflict : ndarray of the same shape, bool
        ``layout.relation_bits[1]`` / ``[2]`` of each cell (whatever the occupancy).
    """
    memo = state.__dict__.get("_route_grids")
    if memo is None or memo[0] is not state.route:
        lay = state.layout
        r = state.route.astype(np.int16)
        pair = (r * np.int16(lay.n_routes))[:, :, None] + r[:, None, :]
        memo = (state.route, pair, lay.relation_bits[1].take(pair), lay.relation_bits[2].take(pair))
        object.__setattr__(state, "_route_grids", memo)
    return memo[1:]


def update_route_grids(old, new, worlds, slots=None):
    """Give ``new`` the route grids of ``old`` with the rows / columns of changed slots redone.

    Parameters
    ----------
    old, new : WorldState
        ``new.route`` differs from ``old.route`` only in the listed cells.
    worlds : ndarray of int
        Changed worlds (with ``slots``: one entry per changed slot).
    slots : ndarray of int, optional
        Changed slot of each entry of ``worlds``; None: every slot of those worlds.

    Returns
    -------
    WorldState
        ``new`` (memo attached when ``old`` had one for its routes).
    """
    memo = old.__dict__.get("_route_grids")
    if memo is None or memo[0] is not old.route or new.route.shape != old.route.shape:
        return new
    lay = new.layout
    R = np.int16(lay.n_routes)
    r = new.route.astype(np.int16)
    pair = memo[1].copy()
    if slots is None:
        rw = r[worlds]
        pair[worlds] = (rw * R)[:, :, None] + rw[:, None, :]
        share, conf = memo[2].copy(), memo[3].copy()
        share[worlds] = lay.relation_bits[1].take(pair[worlds])
        conf[worlds] = lay.relation_bits[2].take(pair[worlds])
    else:
        rs = r[worlds, slots]
        pair[worlds, slots, :] = (rs * R)[:, None] + r[worlds]
        pair[worlds, :, slots] = r[worlds] * R + rs[:, None]
        share, conf = memo[2].copy(), memo[3].copy()
        for grid, rel in ((share, lay.relation_bits[1]), (conf, lay.relation_bits[2])):
            grid[worlds, slots, :] = rel.take(pair[worlds, slots, :])
            grid[worlds, :, slots] = rel.take(pair[worlds, :, slots])
    object.__setattr__(new, "_route_grids", (new.route, pair, share, conf))
    return new


def valid_pairs(valid, route, relation, n_routes: int, cols=None, grids=None):
    """Ordered pairs of present vehicles of the same world whose routes are related.

    The candidate pairs ``valid[w, i] & cols[w, j] & (i != j)`` come from
    :func:`candidate_pairs` (a dense byte grid or the compact row list, whichever is
    cheaper for the occupancy); the route pair and its relation are looked up on the
    compact list only.

    Parameters
    ----------
    valid : ndarray of shape (n_worlds, n_vehicles), bool
        Which vehicles may be ``i``.
    route : ndarray of shape (n_worlds, n_vehicles), int
    relation : ndarray of shape (R * R,), bool
        Which ordered route pairs are related.
    n_routes : int
        R.
    cols : ndarray of shape (n_worlds, n_vehicles), bool, optional
        Which vehicles may be ``j`` (default ``valid``).
    grids : tuple of two ndarrays of shape (n_worlds, n_vehicles, n_vehicles), optional
        ``(relation of each slot pair, route-pair index)`` from :func:`route_grids`;
        used by the dense path (same result, fewer gathers).

    Returns
    -------
    fi, fj, p : ndarray of shape (n_pairs,)
        As :func:`related_pairs`, sorted by (w, i, j).
    """
    cols = valid if cols is None else cols
    if grids is not None and np.count_nonzero(valid) >= DENSE_ROW_FRACTION * valid.size:
        related, pair = grids
        m = related & valid[:, :, None]
        m &= cols[:, None, :]
        m &= _off_diagonal(valid.shape[1])
        idx = np.flatnonzero(m)
        gi, gj = _flat_grids(*valid.shape)
        return gi.take(idx), gj.take(idx), pair.reshape(-1).take(idx).astype(np.intp)
    fi, fj = candidate_pairs(valid, cols)
    r = route.reshape(-1)
    p = r.take(fi) * n_routes + r.take(fj)
    keep = relation.take(p)
    if keep.all():
        return fi, fj, p
    keep = np.flatnonzero(keep)
    return fi.take(keep), fj.take(keep), p.take(keep)


@functools.lru_cache(maxsize=8)
def _upper(n_v: int) -> np.ndarray:
    return np.triu(np.ones((n_v, n_v), bool), k=1)[None]


@functools.lru_cache(maxsize=8)
def _off_diagonal(n_v: int) -> np.ndarray:
    return ~np.eye(n_v, dtype=bool)[None]


def leaders(state, length: float):
    """Nearest vehicle ahead on the same lane or a lane it merges into / diverges from.

    A vehicle ``j`` leads ``i`` when both are on a lane segment their routes share (``j``
    already on it, ``i`` on it or approaching it) and ``j``'s position mapped onto ``i``'s
    route is ahead of ``i``. A vehicle still on its own approach before a merge is not a
    leader: that is the conflict zones' business (yielding, gap acceptance). Only pairs
    of vehicles whose routes share a lane are evaluated (a compact pair list).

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
    layout = state.layout
    tab = layout.flat
    n_w, n_v = state.s.shape
    fi, fj, p = share_pairs(state)
    best = np.full(n_w * n_v, FREE_GAP)
    v_flat = state.v.reshape(-1)
    v_lead = v_flat.copy()
    if len(fi):
        s_flat = state.s.reshape(-1).astype(np.float32)
        s_i = s_flat.take(fi)
        s_j = s_flat.take(fj)
        L = np.float32(length)
        # a second shared segment exists for few route pairs: evaluate only those; each
        # segment yields the (i, j, gap) entries where j leads i on it
        li, lj, g = _shared_gap(tab, 0, p, fi, fj, s_i, s_j, L)
        q = np.flatnonzero(tab["n_share"].take(p) > 1)
        if len(q):
            li1, lj1, g1 = _shared_gap(tab, 1, p.take(q), fi.take(q), fj.take(q), s_i.take(q), s_j.take(q), L)
            li, lj, g = np.concatenate((li, li1)), np.concatenate((lj, lj1)), np.concatenate((g, g1))
        if len(li):
            g = g.astype(np.float64)
            np.minimum.at(best, li, g)
            lead = np.flatnonzero(g == best.take(li))
            v_lead[li.take(lead)] = v_flat.take(lj.take(lead))
            v_lead = np.where(best < FREE_GAP, v_lead, v_flat)  # ties at FREE_GAP: no leader
    return best.reshape(n_w, n_v), v_lead.reshape(n_w, n_v)


def share_pairs(state):
    """Ordered pairs of present vehicles whose routes share a lane segment (memoised).

    Returns
    -------
    fi, fj, p : ndarray of shape (n_pairs,)
        As :func:`related_pairs`.
    """
    cached = state.__dict__.get("_share_pairs")
    if cached is None:
        lay = state.layout
        pair, share, _ = route_grids(state)
        cached = valid_pairs(state.valid, state.route, lay.relation_bits[1], lay.n_routes,
                             grids=(share, pair))
        object.__setattr__(state, "_share_pairs", cached)
    return cached


def _shared_gap(tab, k, p, fi, fj, s_i, s_j, length):
    """Leader entries of shared segment ``k``: ``(fi, fj, gap)`` where ``j`` is ahead of ``i``."""
    b0 = tab[f"share_b0_{k}"].take(p)
    proj = s_j - b0 + tab[f"share_a0_{k}"].take(p)  # j's position in i's arc length
    cond = (s_j >= b0) & (s_j <= tab[f"share_b1_{k}"].take(p)) & (s_i <= tab[f"share_a1_{k}"].take(p))
    cond &= proj > s_i
    sel = np.flatnonzero(cond)
    gap = np.minimum(proj.take(sel) - s_i.take(sel) - length, np.float32(FREE_GAP))
    return fi.take(sel), fj.take(sel), gap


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
    acc = np.maximum(acc, -max_brake)
    v_new = np.maximum(v + acc * dt, 0.0)
    # trapezoid with the stop inside the step handled by the clipped end speed
    s_new = s + 0.5 * (v + v_new) * dt
    return s_new, v_new


def poses(layout: Layout, route, s):
    """Position [m] and heading [rad] of vehicles at arc lengths ``s`` on ``route``.

    Same lookup as ``PathTable.position`` / ``heading`` (linear interpolation on the
    grid, heading of the grid point below), through flat 1-d tables.

    Returns
    -------
    x, y, yaw : ndarray of the shape of ``s``
    """
    x, y, yaw, _ = _poses(layout, route, s)
    return x, y, yaw


def poses_trig(layout: Layout, route, s):
    """:func:`poses` plus ``cos(yaw)`` and ``sin(yaw)``, gathered from the layout's tables.

    Returns
    -------
    x, y, yaw, cos_yaw, sin_yaw : ndarray of the shape of ``s``
        Position [m], heading [rad] and its cosine / sine.
    """
    x, y, yaw, idx = _poses(layout, route, s)
    tc, ts = layout.flat_trig
    return x, y, yaw, tc.take(idx), ts.take(idx)


def _poses(layout: Layout, route, s):
    tx, ty, tyaw, n_grid, ds = layout.flat_path
    u = np.clip(s * (1.0 / ds), 0.0, n_grid - 1.000001)
    i = u.astype(np.int64)
    f = u - i
    idx = route * n_grid + i
    x0, y0 = tx.take(idx), ty.take(idx)
    x = x0 + f * (tx.take(idx + 1) - x0)
    y = y0 + f * (ty.take(idx + 1) - y0)
    return x, y, tyaw.take(idx), idx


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
