"""Compiled step kernels (numba): the simulator's per-world pair work in loops.

A world holds at most 13 vehicles, so its pairwise tasks (who leads whom, who must wait
for whom, who touches whom, who is nearest to the ego) are a few dozen iterations of
branchy scalar code: cheap when compiled, and expensive as whole-batch numpy, where
every branch becomes a mask and every mask a pass over all pairs of all worlds. Each
kernel loops over worlds (independent of each other, so nothing depends on how worlds
are batched) and over the vehicles of a world inside. The kernels are single-threaded
(``docs/simulator.md``, Speed, says why); ``nogil`` lets callers run independent envs
in threads.

Arithmetic: pair quantities in float32 where the layout tables are float32 (the
``np.float32(...)`` casts), everything else in float64, IEEE division
(``error_model="numpy"``), no fast-math and no fused multiply-adds, so fixed-seed rollouts
are reproducible to the last bit.

Conventions: vehicle arrays are ``(n_worlds, n_vehicles)``, slot 0 the ego; route-pair
tables are indexed by ``a·R + b`` and stacked over the shared segment / conflict zone
``k`` (``Layout.stacked``: ``(MAX_SHARED or MAX_CONFLICTS, R·R, 4)``, NaN where a pair
has no segment / zone ``k``). Units: m, s, m/s, m/s², rad.

Argument groups
---------------
The step kernels take their inputs and outputs as plain tuples (numba passes a tuple of
arrays as cheaply as the arrays), so that a signature says what a kernel reads and
writes; they unpack them on entry, and the per-world helpers they inline (``world_*``,
:func:`pose`) take the arrays one by one (a tuple handed on into the inner loops
compiles to slower code). The layout's tables are built once per layout (``Layout.kernel_tables``):

``path``
    ``(x, y, yaw, cos_yaw, sin_yaw, n_grid, inv_ds)``: the path table as flat 1-d arrays
    of shape (R·n_grid,), index ``r·n_grid + i`` (position [m], heading [rad] and its
    cos / sin at grid point ``i`` of route ``r``), the points per route and 1 / grid step
    [1/m].
``routes``
    ``(lengths, zone_lo, zone_hi)``: route lengths [m], shape (R,), and each route's
    conflict zones [m], shape (R, n_zones), NaN padded.
``lanes``
    ``(n_routes, share, share_multi)``: the shared lane segments of each ordered route
    pair, ``Layout.stacked["share"]`` (MAX_SHARED, R·R, 4) float32 as ``(a0, a1, b0,
    b1)`` (where the segment starts / ends on route a, the follower's, and on b), and
    whether a route has a partner with more than one segment, (R,) bool.
``zones``
    ``(n_routes, last_zone_lo, last_zone_hi, conf, conf_yields, conf_multi)``: start / end
    of each route's last conflict zone [m], (R,) (-inf: none); conflict zone ``k`` of each
    ordered pair, (MAX_CONFLICTS, R·R, 4) float32 as ``(alo, ahi, blo, bhi)``; whether a
    gives way to b there, (MAX_CONFLICTS, R·R) bool; whether a route has a partner with
    more than one zone, (R,) bool.
``entries``
    ``(entry_xy, entry_count, entry_routes, v_desired)``: spawn entry points [m] (E, 2),
    routes per entry (E,), their indices (E, max) padded with -1, and every route's free
    speed [m/s] (R,).

Per call (built by the callers in ``core`` and ``social``):

``moved``
    ``(s, v, x, y, yaw, cos_yaw, sin_yaw, v_des)``, each (n_worlds, n_vehicles) float64:
    arc length [m], speed [m/s], position [m], heading [rad] and its cos / sin, desired
    speed [m/s] after the physics step. Written by :func:`advance`, then updated in place
    by :func:`settle` (removed slots, arrivals).
``observation``
    ``(n_neighbours, obs_range, v_max, half, max_steps, deadlock_time, bound)``: K, the
    observation's distance scale and range [m], speed scale [m/s], half the vehicle
    length [m], time limit [steps], deadlock time [s] and clip bound of every entry.

All kernels are compiled on first use and cached on disk (``cache=True``), so only the
first process after an install pays the compile time.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from isgmt_train.sim._random import draw

#: Gap reported when there is no leader [m] (``dynamics.FREE_GAP``).
FREE_GAP = 1e6

_F32 = np.float32


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def world_leaders(w, valid, route, s, v, n_routes, share, multi, length, idx, rt, s32, gs, wo, gap,
                  v_lead):  # pragma: no cover
    """Leaders of the vehicles of world ``w`` (in place; the 2-d arrays and a row index
    are passed, not a view of the row).

    Parameters
    ----------
    w : int
        Row of the inputs.
    valid, route, s, v : ndarray of shape (n_worlds, n_vehicles)
        Occupancy, route, arc length [m] and speed [m/s].
    n_routes : int
        R.
    share : ndarray of shape (MAX_SHARED · R·R · 4,), float32
        The ``lanes`` table (module docstring) flattened; NaN where a pair has no
        segment ``k``.
    multi : ndarray of shape (R,), bool
        Whether a route has a partner with more than one shared segment.
    length : float
        Vehicle length [m].
    idx, rt, s32, gs : ndarray of shape (n_vehicles,)
        Scratch (int64, uint64, float32, float32).
    wo : int
        Row of the outputs.
    gap, v_lead : ndarray of shape (n_rows, n_vehicles), float64
        Outputs: bumper-to-bumper gap [m] (``FREE_GAP`` if none) and leader speed
        [m/s] (own speed if none).

    Notes
    -----
    ``j`` leads ``i`` on segment ``k`` when ``j`` is on it, ``i`` has not passed its end,
    and ``j``'s position mapped onto ``i``'s route is ahead of ``i``; the gap is computed
    in float32 like the tables. Among equal gaps the last candidate in (segment, slot)
    order wins. The test runs without a branch over the present vehicles (NaN entries
    fail every comparison): whether a pair is related is unpredictable for the CPU.
    """
    L = _F32(length)
    big = _F32(FREE_GAP)
    m = 0
    for i in range(valid.shape[1]):
        gap[wo, i] = FREE_GAP
        v_lead[wo, i] = v[w, i]
        # the present vehicles listed without a branch (written every time, kept by the count)
        idx[m] = i
        rt[m] = np.uint64(route[w, i])
        s32[m] = _F32(s[w, i])
        m += valid[w, i]
    # unsigned flat offsets into the (k, pair, 4) table: numba checks every signed index
    # for wrap-around
    rr4 = np.uint64(n_routes * n_routes * 4)
    n_k = np.uint64(share.shape[0]) // rr4
    four, one, two, three = np.uint64(4), np.uint64(1), np.uint64(2), np.uint64(3)
    for a in range(m):
        si = s32[a]
        row = rt[a] * np.uint64(n_routes)
        best = big
        bj = 0
        # segment 0 in three passes: each candidate's gap (``big`` if it is none), their
        # minimum, the last slot at the minimum (so the last slot wins ties)
        for b in range(m):
            q = (row + rt[b]) * four
            sj = s32[b]
            b0 = share[q + two]
            proj = sj - b0 + share[q]
            g = min(proj - si - L, big)
            ok = (sj >= b0) & (sj <= share[q + three]) & (si <= share[q + one]) & (proj > si) & (b != a)
            gs[b] = g if ok else big
        for b in range(m):
            best = min(best, gs[b])
        for b in range(m):  # at best == big any slot may be taken: the result reads as no leader
            bj = b if gs[b] == best else bj
        # segments k >= 1: few pairs have one (the roundabout: 4 of 144), so a branch on
        # the table's NaN (which would fail the test anyway) skips the others; candidates
        # stay in (segment, slot) order, and so the tie rule holds
        for k in range(one, n_k if multi[rt[a]] else one):
            base = k * rr4
            for b in range(m):
                q = base + (row + rt[b]) * four
                b0 = share[q + two]
                if b0 != b0:
                    continue
                sj = s32[b]
                proj = sj - b0 + share[q]
                g = min(proj - si - L, big)
                if ((sj >= b0) & (sj <= share[q + three]) & (si <= share[q + one]) & (proj > si)
                        & (b != a) & (g <= best)):
                    best = g
                    bj = b
        if best < big:
            gap[wo, idx[a]] = np.float64(best)
            v_lead[wo, idx[a]] = v[w, idx[bj]]


@njit(cache=True, nogil=True, error_model="numpy")
def leaders(vehicles, lanes, length, gap, v_lead):  # pragma: no cover
    """:func:`world_leaders` of every world.

    ``vehicles`` = ``(valid, route, s, v)`` and the outputs ``gap``, ``v_lead`` of shape
    (n_worlds, n_vehicles); ``lanes`` the layout's table (module docstring).
    """
    valid, route, s, v = vehicles
    n_routes, share, multi = lanes
    n_w, n_v = valid.shape
    idx, rt, s32, gs = np.empty(n_v, np.int64), np.empty(n_v, np.uint64), np.empty(n_v, np.float32), np.empty(
        n_v, np.float32)
    flat = share.reshape(-1)
    for w in range(n_w):
        world_leaders(w, valid, route, s, v, n_routes, flat, multi, length, idx, rt, s32, gs, w, gap, v_lead)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _time_to_cover(d, v, v_des, a):  # pragma: no cover
    """Time [s] to cover ``d`` [m] from speed ``v`` accelerating at ``a`` up to ``v_des`` (float32)."""
    v_top = max(max(v_des, v), _F32(0.5))
    t_acc = (v_top - v) / a
    d_acc = _F32(0.5) * (v + v_top) * t_acc
    # both branches, then a select: which one applies is a coin flip for the CPU
    t_in = (np.sqrt(v * v + _F32(2.0) * a * max(d, _F32(0.0))) - v) / a
    return t_in if d <= d_acc else t_acc + (d - d_acc) / v_top


@njit(cache=True, nogil=True, error_model="numpy")
def stop_gaps(vehicles, zones, params, out):  # pragma: no cover
    """β-dependent gap acceptance: distance to the stop line each social vehicle keeps (in place).

    Parameters
    ----------
    vehicles : tuple of ndarray of shape (n_worlds, n_vehicles)
        ``(valid, route, s, v, v_des, accel, beta)``: occupancy, route, arc length [m],
        speed and desired speed [m/s], IDM maximum acceleration [m/s²] and β (NaN reads
        as 0).
    zones : tuple
        The layout's conflict zones (``zones`` in the module docstring).
    params : tuple of float
        ``(half, beta_min, gap_base, gap_slope, relief, max_brake, commit_decel,
        commit_min, commit_slope, stop_margin)``: half the vehicle length [m]; the lower
        end of the β support (``behaviour.BETA_MIN``), origin of the β terms; margin
        τ(β) = gap_base + gap_slope·(β − beta_min) [s] and its reduction with right of
        way [s]; the braking limit [m/s²]; the deceleration that judges whether another
        vehicle can still stop [m/s²]; the own give-way braking commit_min +
        commit_slope·(β − beta_min) [m/s²]; the distance kept to the zone entry [m]
        (``SimConfig`` documents each).
    out : ndarray of shape (n_worlds, n_vehicles), float64
        Output: distance from the front bumper to the stop line [m] (inf: go), >= 0.

    Notes
    -----
    ``i`` (a social vehicle that can still wait before one of its zones) waits for ``j``
    (any vehicle that has not cleared all of its zones) when their occupancy windows of
    a shared zone are closer than the margin; pair quantities in float32 like the tables.
    """
    valid, route, s, v, v_des, accel, beta = vehicles
    n_routes, last_lo, last_hi, conf, yields, multi = zones
    (half, beta_min, gap_base, gap_slope, relief, max_brake, commit_decel, commit_min, commit_slope,
     stop_margin) = params
    n_w, n_v = valid.shape
    h = _F32(half)
    rel = _F32(relief)
    margin_stop = _F32(stop_margin)
    zero = _F32(0.0)
    # unsigned flat offsets into the (k, pair, 4) table (see world_leaders)
    flat = conf.reshape(-1)
    yflat = yields.reshape(-1)
    rr = np.uint64(n_routes * n_routes)
    four, one, two, three = np.uint64(4), np.uint64(1), np.uint64(2), np.uint64(3)
    n_k = np.uint64(conf.shape[0])
    # per world: the vehicles that may be waited for, with what the test needs of them
    idx = np.empty(n_v, np.int64)
    rt = np.empty(n_v, np.uint64)
    s32 = np.empty(n_v, np.float32)
    vq = np.empty(n_v, np.float32)
    stop_j = np.empty(n_v, np.float32)
    dec = np.empty(n_v, np.int64)
    live_q = np.empty(conf.shape[0] * n_v + 1, np.uint64)  # table offset of each live pair
    live_b = np.empty(conf.shape[0] * n_v + 1, np.int64)
    for w in range(n_w):
        m = 0
        n_dec = 0
        for j in range(n_v):
            out[w, j] = np.inf
            # the deciding vehicles listed without a branch (which one decides is a coin flip)
            dec[n_dec] = j
            n_dec += (j > 0) & valid[w, j] & (s[w, j] + half < last_lo[route[w, j]])
            # written every time, kept by advancing the count (no branch, as above)
            idx[m] = j
            rt[m] = np.uint64(route[w, j])
            s32[m] = _F32(s[w, j])
            vq[m] = _F32(max(v[w, j], 0.1))
            stop_j[m] = _F32(v[w, j] * v[w, j] / (2.0 * commit_decel))
            m += valid[w, j] & (s[w, j] - half < last_hi[route[w, j]])
        for n_i in range(n_dec):
            i = dec[n_i]
            ri = route[w, i]
            b_i = beta[w, i]
            b_i = b_i if b_i == b_i else 0.0
            brake = min(max(commit_min + commit_slope * (b_i - beta_min), commit_min), max_brake)
            si = _F32(s[w, i])
            vi = _F32(v[w, i])
            vd = _F32(v_des[w, i])
            ai = _F32(accel[w, i])
            tau = _F32(gap_base + gap_slope * (b_i - beta_min))
            stop_i = _F32(v[w, i] * v[w, i] / (2.0 * brake))
            row = np.uint64(ri * n_routes)
            best = np.inf
            # first the pairs still undecided (listed without a branch: the CPU cannot
            # predict them), then the timing test on those only
            n_live = 0
            for b in range(m):
                q = (row + rt[b]) * four
                d_in_i = flat[q] - h - si
                d_out_j = flat[q + three] + h - s32[b]
                live_q[n_live] = q
                live_b[n_live] = b
                n_live += (d_in_i > 0) & (d_out_j > 0) & (stop_i <= d_in_i) & (idx[b] != i)
            # zones k >= 1: few pairs have one; skip the NaN rows (never live) by a branch
            for k in range(one, n_k if multi[ri] else one):
                for b in range(m):
                    q = (k * rr + row + rt[b]) * four
                    z_in = flat[q]
                    if z_in != z_in:
                        continue
                    d_in_i = z_in - h - si
                    d_out_j = flat[q + three] + h - s32[b]
                    live_q[n_live] = q
                    live_b[n_live] = b
                    n_live += (d_in_i > 0) & (d_out_j > 0) & (stop_i <= d_in_i) & (idx[b] != i)
            for n in range(n_live):
                q, b = live_q[n], live_b[n]
                d_in_i = flat[q] - h - si
                d_out_j = flat[q + three] + h - s32[b]
                dj_in = flat[q + two] - h - s32[b]
                commit_j = (dj_in <= 0) | (stop_j[b] > dj_in)
                a_j = max(dj_in, zero) / vq[b]
                c_j = d_out_j / vq[b]
                yq = yflat[q // four]  # (k, pair) like the table
                margin = tau if yq else tau - rel
                a_i = _time_to_cover(d_in_i, vi, vd, ai)
                c_i = _time_to_cover(flat[q + one] + h - si, vi, vd, ai)
                # right of way: give way only to a vehicle committed or arriving first
                must = (a_j < c_i + margin) & (a_i < c_j + margin) & (yq | commit_j | (a_j <= a_i))
                best = min(best, np.float64(d_in_i - margin_stop) if must else np.inf)
            out[w, i] = max(best, 0.0)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _boxes_overlap(dx, dy, ca, sa, cb, sb, hl, hw):  # pragma: no cover
    """SAT test of two oriented boxes with half-extents hl × hw; b's centre at (dx, dy) from a's."""
    c_aa = abs(ca * cb + sa * sb)  # a.long · b.long  (= a.lat · b.lat)
    c_ab = abs(ca * -sb + sa * cb)  # a.long · b.lat  (= a.lat · b.long)
    ext_l = hl + hl * c_aa + hw * c_ab + 1e-3
    ext_w = hw + hl * c_ab + hw * c_aa + 1e-3
    if abs(dx * ca + dy * sa) > ext_l or abs(-dx * sa + dy * ca) > ext_w:
        return False
    if abs(dx * cb + dy * sb) > ext_l or abs(-dx * sb + dy * cb) > ext_w:
        return False
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def boxes_overlap(dx, dy, ca, sa, cb, sb, hl, hw, out):  # pragma: no cover
    """Elementwise :func:`_boxes_overlap` over 1-d arrays (``out`` bool, in place)."""
    for n in range(dx.shape[0]):
        out[n] = _boxes_overlap(dx[n], dy[n], ca[n], sa[n], cb[n], sb[n], hl, hw)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def world_collisions(w, valid, wv, x, y, cos_yaw, sin_yaw, length, width, idx, hit, hit_ego, we):  # pragma: no cover
    """Contacts between the present vehicles of world ``w`` (in place).

    Parameters
    ----------
    w : int
        Row of ``x``, ``y``, ``cos_yaw``, ``sin_yaw`` and ``hit``.
    valid : ndarray of shape (n_rows, n_vehicles), bool
        Present vehicles, row ``wv``.
    x, y, cos_yaw, sin_yaw : ndarray of shape (n_worlds, n_vehicles), float64
        Box centres [m] and cos / sin of the headings.
    length, width : float
        Box size [m].
    idx : ndarray of shape (n_vehicles,), int64
        Scratch.
    hit, hit_ego : ndarray of shape (n_worlds, n_vehicles) and (n_rows, n_vehicles), bool
        Outputs (zeroed here; ``hit_ego`` in row ``we``): in contact with any other
        vehicle; social vehicle in contact with the ego (slot 0).

    Notes
    -----
    A bounding-circle test (centres closer than the box diagonal) before the separating
    axis test; boxes within 1 mm count as apart.
    """
    reach = length * length + width * width
    hl, hw = 0.5 * length, 0.5 * width
    m = 0
    for i in range(valid.shape[1]):
        hit[w, i] = False
        hit_ego[we, i] = False
        idx[m] = i  # no branch: kept by advancing the count
        m += valid[wv, i]
    for a in range(m):
        i = idx[a]
        for b in range(a + 1, m):
            j = idx[b]
            dx = x[w, j] - x[w, i]
            dy = y[w, j] - y[w, i]
            if dx * dx + dy * dy >= reach:
                continue
            if _boxes_overlap(dx, dy, cos_yaw[w, i], sin_yaw[w, i], cos_yaw[w, j], sin_yaw[w, j], hl, hw):
                hit[w, i] = True
                hit[w, j] = True
                if i == 0:
                    hit_ego[we, j] = True


@njit(cache=True, nogil=True, error_model="numpy")
def collisions(valid, boxes, length, width, hit, hit_ego):  # pragma: no cover
    """:func:`world_collisions` of every world; arrays of shape (n_worlds, n_vehicles)."""
    x, y, cos_yaw, sin_yaw = boxes
    idx = np.empty(valid.shape[1], np.int64)
    for w in range(valid.shape[0]):
        world_collisions(w, valid, w, x, y, cos_yaw, sin_yaw, length, width, idx, hit, hit_ego, w)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def next_zone(zone_lo, zone_hi, r, s, half):  # pragma: no cover
    """Distance [m] from the front bumper at ``s`` on route ``r`` to the next zone it has not left.

    Negative inside a zone; inf when no zone is ahead. ``zone_lo``, ``zone_hi``: (R,
    n_zones) with NaN padding (which compares False: no zone).
    """
    out = np.inf
    for z in range(zone_lo.shape[1]):
        if zone_hi[r, z] + half > s:
            out = min(out, zone_lo[r, z] - half - s)
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def next_zone_array(zone_lo, zone_hi, route, s, half, out):  # pragma: no cover
    """:func:`next_zone` over 1-d arrays (``out`` in place)."""
    for n in range(s.shape[0]):
        out[n] = next_zone(zone_lo, zone_hi, route[n], s[n], half)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def world_ego_observation(w, valid, route, s, v, x, y, cos_yaw, sin_yaw, ego_v_des, standing, t, lengths,
                          zone_lo, zone_hi, n_neighbours, obs_range, v_max, half, max_steps,
                          deadlock_time, bound, near_d, near_j, out):  # pragma: no cover
    """Row ``w`` of :func:`ego_observation`, its groups unpacked (``near_d``, ``near_j``:
    scratch of length >= K)."""
    n_v = valid.shape[1]
    K = n_neighbours
    R = obs_range
    for q in range(out.shape[1]):
        out[w, q] = 0.0
    e_s, e_v, er = s[w, 0], v[w, 0], route[w, 0]
    nz = next_zone(zone_lo, zone_hi, er, e_s, half)
    ce, sn = cos_yaw[w, 0], sin_yaw[w, 0]
    vals = (e_v / v_max, e_s / lengths[er], min(max(max(nz, 0.0) / R, -1.0), 1.0), ce, sn,
            t[w] / max_steps, min(standing[w] / deadlock_time, 1.0), ego_v_des[w] / v_max)
    for q in range(8):
        out[w, q] = min(max(np.float32(vals[q]), -bound), bound)
    # the K nearest present social vehicles within range, nearest first (insertion into a
    # short sorted list; a later vehicle at an equal distance goes behind)
    m = 0
    for j in range(1, n_v if K > 0 else 1):
        if not valid[w, j]:
            continue
        dx = x[w, j] - x[w, 0]
        dy = y[w, j] - y[w, 0]
        d2 = dx * dx + dy * dy
        if not d2 < R * R:
            continue
        if m == K and d2 >= near_d[K - 1]:
            continue
        pos = min(m, K - 1)
        while pos > 0 and near_d[pos - 1] > d2:
            near_d[pos] = near_d[pos - 1]
            near_j[pos] = near_j[pos - 1]
            pos -= 1
        near_d[pos] = d2
        near_j[pos] = j
        m = min(m + 1, K)
    pr, pv = 1.0 / R, 1.0 / v_max
    for q in range(m):
        j = near_j[q]
        ddx = x[w, j] - x[w, 0]
        ddy = y[w, j] - y[w, 0]
        cn, snn = cos_yaw[w, j], sin_yaw[w, j]
        dvx = v[w, j] * cn - e_v * ce
        dvy = v[w, j] * snn - e_v * sn
        # cos / sin of the relative heading by the angle-difference identities
        blk = (1.0, (ddx * ce + ddy * sn) * pr, (-ddx * sn + ddy * ce) * pr,
               (dvx * ce + dvy * sn) * pv, (-dvx * sn + dvy * ce) * pv,
               cn * ce + snn * sn, snn * ce - cn * sn)
        for e in range(7):
            out[w, 8 + 7 * q + e] = min(max(np.float32(blk[e]), -bound), bound)


@njit(cache=True, nogil=True, error_model="numpy")
def ego_observation(world, ego, routes, observation, out):  # pragma: no cover
    """The ego observation of every world (``core.ego_observation`` documents the layout).

    Parameters
    ----------
    world : tuple of ndarray of shape (n_worlds, n_vehicles)
        ``(valid, route, s, v, x, y, cos_yaw, sin_yaw)``: occupancy, route, arc length
        [m], speed [m/s], position [m], cos / sin of the heading.
    ego : tuple of ndarray of shape (n_worlds,)
        ``(ego_v_des, standing, t)``: the ego's desired speed [m/s], time standing in a
        zone [s] (float64) and the physics steps of the episode so far (int).
    routes, observation : tuple
        The layout's route table and the observation's scales (module docstring).
    out : ndarray of shape (n_worlds, 8 + 7·K), float32
        Output (zeroed here).
    """
    valid, route, s, v, x, y, cos_yaw, sin_yaw = world
    ego_v_des, standing, t = ego
    lengths, zone_lo, zone_hi = routes
    n_neighbours, obs_range, v_max, half, max_steps, deadlock_time, bound = observation
    near_d = np.empty(max(n_neighbours, 1))
    near_j = np.empty(max(n_neighbours, 1), np.int64)
    for w in range(valid.shape[0]):
        world_ego_observation(w, valid, route, s, v, x, y, cos_yaw, sin_yaw, ego_v_des, standing, t,
                              lengths, zone_lo, zone_hi, n_neighbours, obs_range, v_max, half,
                              max_steps, deadlock_time, bound, near_d, near_j, out)


# ---------------------------------------------------------------------------------------
# longitudinal dynamics and poses (scalar helpers shared by the kernels and the public
# array functions of ``dynamics``)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def idm(v, v_des, gap, v_lead, accel, decel, s0, time_headway, delta):  # pragma: no cover
    """Intelligent Driver Model acceleration [m/s²] of one vehicle.

    The scalar form of :func:`isgmt_data.idm.idm_acceleration` (the project's one IDM, with
    its default ``stop_time`` 0.5 s and gap floor ``GAP_FLOOR`` 0.1 m), held bit-identical
    to it by ``tests/sim/test_dynamics.py``.
    """
    dv = v - v_lead
    s_star = s0 + max(0.0, v * time_headway + v * dv / (2.0 * np.sqrt(accel * decel)))
    ratio = v / max(v_des, 1e-3)
    # squared out like the numpy IDM (pow(r, 2.0) is not always r·r to the last bit)
    if delta == 4.0:
        ratio = ratio * ratio
        ratio = ratio * ratio
    elif delta == 2.0:
        ratio = ratio * ratio
    else:
        ratio = ratio**delta
    free = 1.0 - ratio if v_des > 0.0 else -v / 0.5
    q = s_star / max(gap, 0.1)
    return accel * (min(free, 1.0) - q * q)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def integrate(s, v, acc, dt, max_brake):  # pragma: no cover
    """One step of arc length [m] and speed [m/s] under acceleration ``acc`` (see ``dynamics.integrate``)."""
    acc = max(acc, -max_brake)
    v_new = max(v + acc * dt, 0.0)
    # trapezoid; a stop inside the step is handled by the clipped end speed
    return s + 0.5 * (v + v_new) * dt, v_new


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def pose(tx, ty, n_grid, inv_ds, r, s):  # pragma: no cover
    """Position [m] at arc length ``s`` [m] on route ``r`` and the grid index of its heading.

    Linear interpolation between the grid points of the ``path`` table (module
    docstring: ``tx``, ``ty``, ``n_grid``, ``inv_ds``); the heading is the grid point's
    below.
    """
    u = min(max(s * inv_ds, 0.0), n_grid - 1.000001)
    i = np.int64(u)
    f = u - i
    idx = np.uint64(r * n_grid + i)  # unsigned: no wrap-around checks on the 7 lookups
    x0, y0 = tx[idx], ty[idx]
    nxt = idx + np.uint64(1)
    return x0 + f * (tx[nxt] - x0), y0 + f * (ty[nxt] - y0), idx


@njit(cache=True, nogil=True, error_model="numpy")
def idm_array(v, v_des, gap, v_lead, accel, decel, s0, time_headway, delta, out):  # pragma: no cover
    """:func:`idm` over 1-d arrays of one length (``out`` in place)."""
    for n in range(v.shape[0]):
        out[n] = idm(v[n], v_des[n], gap[n], v_lead[n], accel[n], decel[n], s0[n], time_headway[n], delta)


@njit(cache=True, nogil=True, error_model="numpy")
def integrate_array(s, v, acc, dt, max_brake, s_out, v_out):  # pragma: no cover
    """:func:`integrate` over 1-d arrays of one length (in place)."""
    for n in range(s.shape[0]):
        s_out[n], v_out[n] = integrate(s[n], v[n], acc[n], dt, max_brake)


@njit(cache=True, nogil=True, error_model="numpy")
def poses_array(route, s, path, out):  # pragma: no cover
    """:func:`pose` over 1-d arrays, with the heading and its cos / sin from the tables.

    ``out`` = ``(x, y, yaw, cos_yaw, sin_yaw)`` of the shape of ``s``, written in place.
    """
    x, y, yaw, cos_yaw, sin_yaw = out
    tx, ty, tyaw, tc, ts, n_grid, inv_ds = path
    for n in range(s.shape[0]):
        x[n], y[n], idx = pose(tx, ty, n_grid, inv_ds, route[n], s[n])
        yaw[n], cos_yaw[n], sin_yaw[n] = tyaw[idx], tc[idx], ts[idx]


@njit(cache=True, nogil=True, error_model="numpy")
def advance(before, idm_params, command, lanes, path, routes, params, moved, events):  # pragma: no cover
    """One physics step of every world (outputs in place).

    Per world: leaders (:func:`world_leaders`), IDM towards the desired speed under the
    leader and the stop line, integration, route ends, poses, contacts of the vehicles
    still present (:func:`world_collisions`), and the ego's end-of-episode events.

    Parameters
    ----------
    before : tuple
        The state before the step: ``(valid, route, s, v, beta)`` of shape (n_worlds,
        n_vehicles) (occupancy, route, arc length [m], speed [m/s], β with NaN in empty
        slots) and ``standing`` (n_worlds,), the time the ego has stood inside a zone [s].
    idm_params : tuple of ndarray of shape (n_worlds, n_vehicles)
        Per-vehicle IDM ``(accel, decel, s0, time_headway)`` [m/s²], [m/s²], [m], [s].
    command : tuple
        ``(v_des, ego_v_des, stop_gap, has_stop)``: commanded desired speeds [m/s]
        (n_worlds, n_vehicles), whose ego column is replaced by ``ego_v_des``
        (n_worlds,); the distance to a virtual stop line [m] (n_worlds, n_vehicles),
        used only when ``has_stop``.
    lanes, path, routes : tuple
        The layout's tables (module docstring).
    params : tuple of float
        ``(delta, dt, max_brake, length, width, standing_speed, deadlock_time)``: IDM
        exponent, time step [s], braking limit [m/s²], vehicle box [m], the speed below
        which the ego stands [m/s] and the standing time that is a deadlock [s].
    moved : tuple
        Output, ``moved`` of the module docstring. Empty slots keep their arc length and
        get speed 0; ``s`` is clipped to the route length.
    events : tuple
        Outputs ``(exited, hit, standing, ego_collision, goal, deadlock, beta_social)``:
        present vehicles that reached the end of their route and vehicles still present
        (and the ego) in contact with another, (n_worlds, n_vehicles) bool; the ego's
        standing time after the step [s], whether it touches a vehicle, reached its
        route's end without touching, or stood in a zone for ``deadlock_time`` (neither
        of the other two), (n_worlds,); ``beta`` of the social slots with NaN read as 0
        (what the social reward takes), (n_worlds, n_vehicles - 1).
    """
    valid, route, s, v, beta, standing = before
    accel, decel, s0, time_headway = idm_params
    v_des, ego_v_des, stop_gap, has_stop = command
    n_routes, share, share_multi = lanes
    tx, ty, tyaw, tc, ts, n_grid, inv_ds = path
    lengths, zone_lo, zone_hi = routes
    delta, dt, max_brake, length, width, standing_speed, deadlock_time = params
    s_out, v_out, x, y, yaw, cos_yaw, sin_yaw, v_des_out = moved
    exited, hit, standing_out, ego_collision, goal, deadlock, beta_social = events
    n_w, n_v = valid.shape
    half = 0.5 * length
    idx, rt, s32 = np.empty(n_v, np.int64), np.empty(n_v, np.uint64), np.empty(n_v, np.float32)
    gs = np.empty(n_v, np.float32)
    share_flat = share.reshape(-1)
    gap, v_lead = np.empty((1, n_v)), np.empty((1, n_v))
    present = np.empty((1, n_v), np.bool_)
    hit_ego = np.empty((1, n_v), np.bool_)
    for w in range(n_w):
        world_leaders(w, valid, route, s, v, n_routes, share_flat, share_multi, length, idx, rt, s32, gs, 0, gap,
                      v_lead)
        for i in range(n_v):
            vd = ego_v_des[w] if i == 0 else v_des[w, i]
            sn, vn = s[w, i], 0.0  # empty slots stay where they are
            if valid[w, i]:
                g, vl = gap[0, i], v_lead[0, i]
                if has_stop and stop_gap[w, i] < g:
                    g, vl = stop_gap[w, i], 0.0
                acc = idm(v[w, i], vd, g, vl, accel[w, i], decel[w, i], s0[w, i], time_headway[w, i], delta)
                sn, vn = integrate(s[w, i], v[w, i], acc, dt, max_brake)
            r = route[w, i]
            exited[w, i] = valid[w, i] and sn >= lengths[r]
            present[0, i] = i == 0 or (valid[w, i] and not exited[w, i])
            sn = min(sn, lengths[r])
            x[w, i], y[w, i], k = pose(tx, ty, n_grid, inv_ds, r, sn)
            yaw[w, i], cos_yaw[w, i], sin_yaw[w, i] = tyaw[k], tc[k], ts[k]
            s_out[w, i], v_out[w, i], v_des_out[w, i] = sn, vn, vd
            if i > 0:
                bt = beta[w, i]
                beta_social[w, i - 1] = bt if bt == bt else 0.0
        world_collisions(w, present, 0, x, y, cos_yaw, sin_yaw, length, width, idx, hit, hit_ego, 0)
        inside = False
        r = route[w, 0]
        for z in range(zone_lo.shape[1]):  # NaN padding compares False
            inside |= (s_out[w, 0] + half >= zone_lo[r, z]) & (s_out[w, 0] - half <= zone_hi[r, z])
        st = standing[w] + dt if inside and v_out[w, 0] < standing_speed else 0.0
        standing_out[w] = st
        ego_collision[w] = hit[w, 0]
        goal[w] = exited[w, 0] and not hit[w, 0]
        deadlock[w] = st >= deadlock_time - 1e-9 and not hit[w, 0] and not goal[w]


@njit(cache=True, nogil=True, error_model="numpy")
def settle(before, events, spawn, entries, path, after, moved, observe, clock, routes, observation,
           obs):  # pragma: no cover
    """Remove the vehicles that left or collided, then spawn arrivals (outputs in place).

    Parameters
    ----------
    before : tuple
        The state before the step: ``(valid, route, beta, vehicle_id)`` of shape
        (n_worlds, n_vehicles); ``(n_spawned, key, counter, world_beta)`` of shape
        (n_worlds,): vehicles spawned this episode, random stream, draw counter, the
        episode's β; ``beta_pool`` (n_worlds, P), the per-vehicle βs in spawn order.
    events : tuple ``(exited, hit)`` of ndarray of shape (n_worlds, n_vehicles), bool
        Route ends and contacts of this step (from :func:`advance`).
    spawn : tuple
        ``(do_spawn, p_arrival, clearance, length, s0, decel, jitter, per_vehicle)``:
        whether spawning is on (arrival rate > 0, social slots and entries exist; the
        counter advances by one only then); the arrival probability per entry and step;
        the free distance an arrival needs at its entry [m]; the vehicle length [m]; the
        IDM jam gap [m] and comfortable deceleration [m/s²] (the entry speed lets it
        stop behind the nearest vehicle); the relative desired-speed jitter; whether β
        comes per vehicle from ``beta_pool`` (spawn order) instead of ``world_beta``.
    entries, path : tuple
        The layout's tables (module docstring).
    after : tuple
        Outputs ``(valid, route, beta, vehicle_id, n_spawned, counter)`` of the new state.
    moved : tuple
        This step's ``moved`` arrays (from :func:`advance`): ``v_des`` is zeroed in
        removed slots, and spawned slots are filled, in place.
    observe : bool
        Also write the ego observation of the new state into ``obs``.
    clock : tuple ``(t, standing)`` of ndarray of shape (n_worlds,)
        The new state's step count and ego standing time [s].
    routes, observation : tuple
        The layout's route table and the observation's scales (module docstring).
    obs : ndarray of shape (n_worlds, 8 + 7·K), float32
        Output when ``observe``.

    Notes
    -----
    The draw of a world is ``(key, counter)`` with column ``e`` the arrival at entry
    ``e``, ``E + e`` the route pick and ``2E + e`` the speed jitter. An arrival needs
    every present vehicle (before this step's arrivals) farther than ``clearance`` from
    its entry; the k-th arrival of a world takes the world's k-th free slot.
    """
    valid, route, beta, vehicle_id, n_spawned, key, counter, world_beta, beta_pool = before
    exited, hit = events
    do_spawn, p_arrival, clearance, length, s0, decel, jitter, per_vehicle = spawn
    entry_xy, entry_count, entry_routes, v_desired = entries
    tx, ty, tyaw, tc, ts, n_grid, _ = path
    valid_out, route_out, beta_out, vid_out, n_spawned_out, counter_out = after
    s, v, x, y, yaw, cos_yaw, sin_yaw, v_des = moved
    t, standing = clock
    lengths, zone_lo, zone_hi = routes
    n_neighbours, obs_range, v_max, half, max_steps, deadlock_time, bound = observation
    n_w, n_v = valid.shape
    E = entry_count.shape[0]
    P = beta_pool.shape[1]
    near_d = np.empty(max(n_neighbours, 1))
    near_j = np.empty(max(n_neighbours, 1), np.int64)
    ego_v_des = v_des[:, 0]
    for w in range(n_w):
        for i in range(n_v):
            keep = i == 0 or (valid[w, i] and not exited[w, i] and not hit[w, i])
            valid_out[w, i] = keep
            route_out[w, i] = route[w, i]
            beta_out[w, i] = beta[w, i] if keep else np.nan
            vid_out[w, i] = vehicle_id[w, i] if keep else -1
            if not keep:
                v_des[w, i] = 0.0
        n_new = 0
        counter_out[w] = counter[w] + np.uint64(1) if do_spawn else counter[w]
        kw, cw = key[w], counter[w]
        taken = np.int64(0)  # bitmask of this step's arrivals: not there for later entries
        rank = 0
        for e in range(E if do_spawn else 0):
            if not draw(kw, cw, e) < p_arrival:
                continue
            dist = np.inf
            for j in range(n_v):
                if valid_out[w, j] and not (taken >> j) & 1:
                    dx = x[w, j] - entry_xy[e, 0]
                    dy = y[w, j] - entry_xy[e, 1]
                    dist = min(dist, np.sqrt(dx * dx + dy * dy))
            if not dist > clearance:
                continue
            slot = 1
            while slot < n_v and valid_out[w, slot]:
                slot += 1
            if slot == n_v:  # no free slot: later arrivals find none either
                rank += 1
                continue
            u_pick = draw(kw, cw, E + e)
            u_jit = draw(kw, cw, 2 * E + e)
            pick = min(np.int64(u_pick * entry_count[e]), entry_count[e] - 1)
            r = entry_routes[e, pick]
            vd = v_desired[r] * (1.0 + jitter * (2.0 * u_jit - 1.0))
            room = max(dist - length - s0, 0.0)
            ids = n_spawned[w] + 1 + rank
            g0 = r * n_grid
            valid_out[w, slot] = True
            route_out[w, slot] = r
            s[w, slot] = 0.0
            v[w, slot] = min(vd, np.sqrt(2.0 * decel * room))
            v_des[w, slot] = vd
            vid_out[w, slot] = ids
            x[w, slot], y[w, slot], yaw[w, slot] = tx[g0], ty[g0], tyaw[g0]
            cos_yaw[w, slot], sin_yaw[w, slot] = tc[g0], ts[g0]
            beta_out[w, slot] = beta_pool[w, (ids - 1) % P] if per_vehicle else world_beta[w]
            taken |= np.int64(1) << slot
            rank += 1
            n_new += 1
        n_spawned_out[w] = n_spawned[w] + n_new
        if observe:  # here, while the world's arrays are in cache
            world_ego_observation(w, valid_out, route_out, s, v, x, y, cos_yaw, sin_yaw, ego_v_des,
                                  standing, t, lengths, zone_lo, zone_hi, n_neighbours, obs_range,
                                  v_max, half, max_steps, deadlock_time, bound, near_d, near_j, obs)
