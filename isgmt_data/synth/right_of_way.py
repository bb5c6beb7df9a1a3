"""Right of way, stop lines and the no-overlap guarantee of the synthetic drivers.

The drivers' choices stay the IRL's Boltzmann draw (:mod:`isgmt_data.synth.traffic`);
this module only says *which candidates a driver may draw from* and, as a last resort,
stops a vehicle whose next step would make two boxes intersect.

- :func:`zone_table`: for every ordered pair of routes of a scene, the first conflict
  zone that is not a diverge (:attr:`Scene.conflicts`, computed in
  :mod:`isgmt_data.scenes.conflicts`), its extent on the first route and who yields
  (:attr:`Conflict.yielder`: the minor road to the main road at T-intersections and
  4-ways, entering to circulating traffic at roundabouts), and the contact zones where
  boxes touch although the lanes never meet (:mod:`isgmt_data.synth.contact_zones`).
- :func:`stop_limits`: at a decision, the farthest arc length the driver may plan to
  reach. A zone is closed to the driver while another road user occupies it, while a
  road user with right of way would reach it before the driver has cleared it plus the
  driver's accepted margin ``gap_base + gap_slope·β`` (β sets the margin: aggressive
  drivers force short gaps, cooperative ones wait for long ones), and, between equal
  ranks, while the other gets there first. A zone occupied far ahead closes it only if
  the driver would get there before the occupant has left. Don't block the box: a
  driver inside an earlier zone that holds a later zone's stop line goes through, and
  the later zone's traffic counts it as committed. The deadlock breaker: a driver standing for
  ``standstill_s`` stops waiting for road users that stand too and over which it has
  right of way (or, between equals, that arrived later), so the right-of-way vehicle
  proceeds; one that has stood that long with nothing closed to it goes too.
- :func:`allowed_candidates`: the candidates that can still stop before that limit
  (end of the horizon plus the braking distance at ``b_stop``).
- :func:`plan_overlaps`: candidates whose box would, over the horizon, intersect that of
  another road user following its current plan: a driver re-plans around them (the
  one that brakes hardest when every candidate would), instead of being stopped dead
  by the hold a step before contact.
- :func:`hold_overlaps`: after each step, a vehicle whose box would intersect another's
  (grown by ``margin``) stays where it was, the one with less progress through the
  pair's conflict yielding; repeated until no box intersects.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from isgmt_data.scenes.boxes import boxes_overlap
from isgmt_data.synth.contact_zones import ContactZone

__all__ = ["RightOfWayConfig", "ZoneTable", "allowed_candidates", "hold_overlaps", "or_shortest", "plan_overlaps",
           "stop_limits", "stopping_reach", "zone_table"]


#: "Contact of the boxes themselves" in :func:`hold_overlaps` keeps this much [m]: the
#: hold sees poses from a 5-cm table at the 10-Hz steps, the recording exact ones at the
#: 25-Hz frames between them; at 0 a truck held against a passing car overlapped it by
#: millimetres in the recording (the one overlapping pair in 2 h at Heckstraße).
CONTACT_MARGIN: float = 0.05


@dataclass(frozen=True)
class RightOfWayConfig:
    """Right-of-way and safety rules of the synthetic drivers.

    Attributes
    ----------
    enabled : bool
        True: stop lines, right of way, the deadlock breaker and the overlap hold.
        False (still the default): the earlier model (boxes pass through each other,
        roundabouts can lock). The lock-ups with it on are fixed, but the runs that would
        show it at every location did not finish yet (``docs/synthetic-data.md``): turn it
        on by default once ``tests/synth/test_right_of_way.py`` and the 600-s probe pass.
    gap_base, gap_slope : float
        Accepted margin [s] between clearing a zone and the arrival of a road user with
        right of way: ``max(gap_min, gap_base + gap_slope·β)``.
    gap_min : float
        Smallest accepted margin [s].
    stop_buffer : float
        A closed zone's stop line is this far before its start, front bumper [m].
    b_stop : float
        A candidate is allowed when it can stop before the line braking at this after
        the horizon [m/s²].
    a_clear : float
        Acceleration assumed for the driver's own time to clear a zone [m/s²].
    a_other : float
        Acceleration assumed for the arrival of the other road user (conservative: it
        may speed up) [m/s²].
    commit_decel : float
        A yielding road user closer to its zone than its braking distance at this
        [m/s²] is committed: the zone counts as occupied by it.
    merge_clear : float
        A merge zone ends this far past the joining point on each route [m] (from there
        on the two share a lane and follow each other).
    standstill_s : float
        Deadlock breaker: after standing this long [s] a driver stops waiting for
        standing road users it has right of way over.
    stand_speed : float
        Below this speed a vehicle stands [m/s].
    margin : float
        :func:`hold_overlaps` and :func:`plan_overlaps` grow every box by this on each
        side [m].
    replan : bool
        Drivers leave out candidates that would meet another road user's plan over the
        horizon (:func:`plan_overlaps`); False: only the hold keeps boxes apart (it stops
        a vehicle dead, ≈ 100 m/s² from 10 m/s).
    stalemate_s : float
        Two vehicles that have both stood this long [s] are held only by contact of the
        boxes themselves, not of the grown ones (:func:`hold_overlaps`), and two that
        have both been slow this long stop re-planning around each other
        (:func:`plan_overlaps`).
    contact_size : tuple of float or None
        (length, width) [m] of the vehicle whose box contacts between routes whose lanes
        never meet become zones (:func:`~isgmt_data.synth.contact_zones.contact_zones`);
        None: no contact zones.
    """

    enabled: bool = False
    gap_base: float = 1.0
    gap_slope: float = 0.5
    gap_min: float = 0.2
    stop_buffer: float = 1.0
    b_stop: float = 4.0
    a_clear: float = 1.5
    a_other: float = 1.0
    commit_decel: float = 4.0
    merge_clear: float = 2.0
    standstill_s: float = 8.0
    stand_speed: float = 0.3
    margin: float = 0.3
    replan: bool = True
    stalemate_s: float = 3.0
    contact_size: tuple[float, float] | None = (5.0, 2.0)


@dataclass(frozen=True)
class ZoneTable:
    """The crossing and merge zones of every ordered pair of routes (arrays (R, R, Z)).

    Entry ``[a, b, z]`` and ``[b, a, z]`` describe the same zone seen from either route
    (two routes of a roundabout share two stretches of the ring, each with its own
    yielder).

    Attributes
    ----------
    has : ndarray of bool
        Routes ``a`` (row) and ``b`` (column) have a ``z``-th crossing or merge zone.
    s_in, s_out : ndarray
        Its extent on route ``a`` [m] (merges end ``merge_clear`` past the joining point).
    a_yields, b_yields : ndarray of bool
        Who gives way (both False: equal rank).
    ref : ndarray of shape (R, R)
        Arc on ``a`` of the pair's first conflict point of any kind, diverges included
        [m] (0 on the diagonal, NaN when the routes never meet): progress through the
        pair is measured from it.
    on_route_in, on_route_out : ndarray of shape (R, Z)
        Every zone of each route, padded with ``inf`` / ``-inf`` [m].
    """

    has: np.ndarray
    s_in: np.ndarray
    s_out: np.ndarray
    a_yields: np.ndarray
    b_yields: np.ndarray
    ref: np.ndarray
    on_route_in: np.ndarray
    on_route_out: np.ndarray


def zone_table(scene, names: list[str], merge_clear: float = 2.0, contacts: Sequence[ContactZone] = ()) -> ZoneTable:
    """The :class:`ZoneTable` of a scene's routes in the order ``names``.

    Parameters
    ----------
    scene : Scene
    names : list of str
    merge_clear : float
        A merge zone ends this far past the joining point [m].
    contacts : sequence of ContactZone
        Places where boxes touch without a conflict of the scene
        (:func:`~isgmt_data.synth.contact_zones.contact_zones`): zones with their own slot.
    """
    R = len(names)
    idx = {n: i for i, n in enumerate(names)}
    zones = [c for c in scene.conflicts if c.kind != "diverge"]
    count = np.zeros((R, R), np.int64)
    slot = []
    for c in zones:  # conflicts of one scene (at most ~100), not vehicles
        i, j = idx[c.route_a], idx[c.route_b]
        slot.append(count[i, j])
        count[i, j] += 1
        count[j, i] += 1
    slot_c = []
    for c in contacts:  # contact zones of one scene (at most ~100)
        i, j = idx[c.route_a], idx[c.route_b]
        slot_c.append(count[i, j])
        count[i, j] += 1
        count[j, i] += 1
    Z = max(int(count.max(initial=0)), 1)
    has = np.zeros((R, R, Z), bool)
    s_in = np.full((R, R, Z), np.nan)
    s_out = np.full((R, R, Z), np.nan)
    a_y = np.zeros((R, R, Z), bool)
    b_y = np.zeros((R, R, Z), bool)
    for c, z in zip(zones, slot, strict=True):
        for cc in (c, c.swapped()):
            i, j = idx[cc.route_a], idx[cc.route_b]
            has[i, j, z] = True
            s_in[i, j, z] = cc.s_a[0]
            s_out[i, j, z] = cc.s_a[1] if cc.kind == "cross" else min(cc.s_a[1], cc.point_a + merge_clear)
            a_y[i, j, z] = cc.yielder == cc.route_a
            b_y[i, j, z] = cc.yielder == cc.route_b
    for c, z in zip(contacts, slot_c, strict=True):
        for a, b, sa in ((c.route_a, c.route_b, c.s_a), (c.route_b, c.route_a, c.s_b)):
            i, j = idx[a], idx[b]
            has[i, j, z] = True
            s_in[i, j, z], s_out[i, j, z] = sa
            a_y[i, j, z] = c.yielder == a
            b_y[i, j, z] = c.yielder == b
    ref = np.full((R, R), np.nan)
    np.fill_diagonal(ref, 0.0)
    for a in names:
        for c in scene.conflicts_of(a):
            i, j = idx[a], idx[c.route_b]
            if np.isnan(ref[i, j]):
                ref[i, j] = c.point_a
    n_on = has.reshape(R, -1).sum(axis=1)
    w = max(int(n_on.max(initial=0)), 1)
    on_in = np.full((R, w), np.inf)
    on_out = np.full((R, w), -np.inf)
    for i in range(R):  # routes
        m = has[i]
        on_in[i, : m.sum()] = s_in[i][m]
        on_out[i, : m.sum()] = s_out[i][m]
    return ZoneTable(has, s_in, s_out, a_y, b_y, ref, on_in, on_out)


def _time_to_cover(dist: np.ndarray, v: np.ndarray, a: float, v_cap: np.ndarray) -> np.ndarray:
    """Time [s] to cover ``dist`` [m] from speed ``v`` accelerating at ``a`` up to ``v_cap``."""
    dist = np.maximum(dist, 0.0)
    v = np.maximum(v, 0.0)
    vc = np.maximum(v_cap, v + 1e-6)
    t1 = (vc - v) / a
    d1 = v * t1 + 0.5 * a * t1 * t1
    t_acc = (-v + np.sqrt(v * v + 2.0 * a * dist)) / a
    return np.where(dist <= d1, t_acc, t1 + (dist - d1) / vc)


def _in_box(zones: ZoneTable, cfg: RightOfWayConfig, r: np.ndarray, front: np.ndarray, rear: np.ndarray,
            zin: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Road users inside an earlier zone of their route that holds the stop line of ``zin``.

    Per pair entry: the vehicle's box is in a zone of its route that starts before
    ``zin`` [m] and ends after the rear bumper's place at the stop line of ``zin``.
    """
    on_in, on_out = zones.on_route_in[r], zones.on_route_out[r]
    inside = (front[:, None] > on_in - 0.5 * cfg.stop_buffer) & (rear[:, None] < on_out)
    holds_line = (on_in < zin[:, None]) & (on_out > (zin - cfg.stop_buffer - length)[:, None])
    return (inside & holds_line).any(axis=1)


def stop_limits(
    zones: ZoneTable,
    cfg: RightOfWayConfig,
    dec: np.ndarray,
    others: np.ndarray,
    route: np.ndarray,
    s: np.ndarray,
    v: np.ndarray,
    length: np.ndarray,
    beta: np.ndarray,
    v_cap: np.ndarray,
    standing_s: np.ndarray,
    arrival_rank: np.ndarray,
    v_free: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Farthest arc length [m] each deciding driver may plan to reach (its stop line).

    Parameters
    ----------
    zones : ZoneTable
    cfg : RightOfWayConfig
    dec : ndarray of shape (nd,), int
        Deciding vehicles (indices into the per-vehicle arrays).
    others : ndarray of shape (m,), int
        Vehicles present.
    route, s, v, length, beta : ndarray of shape (N,)
        Per vehicle: route index, arc length [m], speed [m/s], length [m], β.
    v_cap : ndarray of shape (nd,)
        Speed cap of the deciding drivers [m/s] (for their time to clear).
    standing_s : ndarray of shape (N,)
        How long each vehicle has been standing [s].
    arrival_rank : ndarray of shape (N,)
        Order of arrival (ties between equal ranks go to the earlier).
    v_free : float
        Cap of the other road users' predicted speed [m/s].

    Returns
    -------
    limit : ndarray of shape (nd,)
        Stop line (centre arc length) [m]; ``inf`` when no zone is closed.
    forced : ndarray of shape (nd,), bool
        The deadlock breaker released a wait of this driver, or the driver has stood
        ``standstill_s`` with nothing closed to it: it takes the candidate that goes
        farthest.
    """
    nd = len(dec)
    limit = np.full(nd, np.inf)
    forced = np.zeros(nd, bool)
    if nd == 0 or len(others) == 0:
        return limit, forced
    Z = zones.has.shape[2]
    pd = np.repeat(np.arange(nd), len(others) * Z)
    po = np.tile(np.repeat(others, Z), nd)
    pz = np.tile(np.arange(Z), nd * len(others))
    di = dec[pd]
    rd, ro = route[di], route[po]
    keep = (po != di) & zones.has[rd, ro, pz]
    pd, po, pz, di, rd, ro = pd[keep], po[keep], pz[keep], di[keep], rd[keep], ro[keep]
    if len(pd) == 0:
        return limit, standing_s[dec] >= cfg.standstill_s
    front_d = s[di] + 0.5 * length[di]
    rear_d = s[di] - 0.5 * length[di]
    front_o = s[po] + 0.5 * length[po]
    rear_o = s[po] - 0.5 * length[po]
    zin_d, zout_d = zones.s_in[rd, ro, pz], zones.s_out[rd, ro, pz]
    zin_o, zout_o = zones.s_in[ro, rd, pz], zones.s_out[ro, rd, pz]
    d_outside = front_d < zin_d - 0.5 * cfg.stop_buffer  # the driver can still wait before it
    o_cleared = rear_o > zout_o
    o_in = (front_o > zin_o) & ~o_cleared
    dist_o = zin_o - front_o
    o_committed = ~o_cleared & (v[po] > 0.5) & (dist_o < v[po] ** 2 / (2.0 * cfg.commit_decel) + 0.5)
    # in the box: a road user inside an earlier zone of its route that it could not
    # leave before this one (its stop line would fall in it) goes through; it is
    # committed, whatever its speed, and does not stop for this zone (it would block
    # the zone it is in: a car from the minor road that had crossed the near lane and
    # stopped for the far one held the main road and the far one's queue for good)
    d_boxed = _in_box(zones, cfg, rd, front_d, rear_d, zin_d, length[di])
    o_boxed = _in_box(zones, cfg, ro, front_o, rear_o, zin_o, length[po])
    o_committed |= o_boxed & ~o_cleared
    d_yields = zones.a_yields[rd, ro, pz]
    o_yields = zones.b_yields[rd, ro, pz]
    d_cleared = rear_d > zout_d
    equal = ~d_yields & ~o_yields
    t_o = _time_to_cover(dist_o, v[po], cfg.a_other, np.full(len(po), v_free))
    t_d_arrive = _time_to_cover(zin_d - front_d, v[di], cfg.a_clear, v_cap[pd])
    t_d_clear = _time_to_cover(zout_d - rear_d, v[di], cfg.a_clear, v_cap[pd])
    gap = np.maximum(cfg.gap_min, cfg.gap_base + cfg.gap_slope * beta[di])
    approaching = ~o_cleared & ~o_in
    wait_priority = d_yields & approaching & (t_o < t_d_clear + gap)
    first_o = (t_o < t_d_arrive) | ((t_o == t_d_arrive) & (arrival_rank[po] < arrival_rank[di]))
    wait_equal = equal & approaching & first_o & (t_o < t_d_clear + cfg.gap_min)
    # an occupied zone matters only if the driver would get there before the occupant
    # has left it (a standing occupant may stay: it always matters). Without this a
    # zone far down the route closes it, and at a roundabout, where the ring's zones
    # follow each other, "never wait in a zone" pulls that stop line back to the entry:
    # a car entering in the north waited for one leaving the ring in the south
    v_o = v[po]
    t_o_gone = np.where(v_o < cfg.stand_speed, np.inf, np.maximum(zout_o - rear_o, 0.0) / np.maximum(v_o, 1e-6))
    before_gone = t_d_arrive < t_o_gone + cfg.gap_min
    wait_committed = o_yields & o_committed & ~o_in & before_gone
    occupied = (o_in | (o_committed & ~o_yields)) & before_gone
    waits = d_outside & ~d_cleared & (occupied | wait_priority | wait_equal | wait_committed)
    # a driver in the box waits only for one in the zone itself, or for one in the box
    # that it yields to
    waits &= ~d_boxed | o_in | (o_boxed & ~o_yields)
    # deadlock breaker: a long-standing driver stops waiting for standing road users it
    # has right of way over (or, between equals, that arrived after it)
    stand = cfg.standstill_s
    long_d = standing_s[di] >= stand
    o_standing = v[po] < cfg.stand_speed
    outranks = o_yields | (equal & (arrival_rank[di] < arrival_rank[po]))
    release = long_d & o_standing & outranks & ~o_in & waits
    # and a driver that yields still goes once the priority road user has stood as long
    release |= long_d & o_standing & (standing_s[po] >= stand) & ~o_in & waits & ~outranks \
        & (arrival_rank[di] < arrival_rank[po])
    np.logical_or.at(forced, pd[release], True)
    waits &= ~release
    line = zin_d - 0.5 * length[di] - cfg.stop_buffer
    np.minimum.at(limit, pd[waits], line[waits])
    # never wait inside another zone (it would close that zone to its own traffic): a
    # stop line that falls in a zone of the route moves back before that zone
    lim_r = route[dec]
    half = 0.5 * length[dec]
    for _ in range(zones.on_route_in.shape[1]):
        front = limit + half
        inside = (front[:, None] > zones.on_route_in[lim_r] - 0.5 * cfg.stop_buffer) \
            & (limit[:, None] - half[:, None] < zones.on_route_out[lim_r]) & np.isfinite(limit)[:, None]
        # zones the driver is already in do not move the line (it cannot back out)
        inside &= (s[dec] + half)[:, None] < zones.on_route_in[lim_r] - 0.5 * cfg.stop_buffer
        if not inside.any():
            break
        back = np.where(inside, zones.on_route_in[lim_r], np.inf).min(axis=1) - half - cfg.stop_buffer
        limit = np.minimum(limit, back)
    forced &= ~np.isfinite(limit)
    # nor does a driver wait by its own choice for good: one that has stood
    # ``standstill_s`` with nothing closed to it goes (its leader still caps it)
    forced |= ~np.isfinite(limit) & (standing_s[dec] >= stand)
    return limit, forced


def allowed_candidates(
    ds: np.ndarray, v: np.ndarray, s0: np.ndarray, limit: np.ndarray, valid: np.ndarray, b_stop: float
) -> np.ndarray:
    """Candidates that can still stop before the stop line, shape (n, K).

    Parameters
    ----------
    ds, v : ndarray of shape (n, K, H + 1)
        Candidate distance from the decision point [m] and speed [m/s].
    s0 : ndarray of shape (n,)
        Arc length at the decision [m].
    limit : ndarray of shape (n,)
        Stop line [m] (``inf``: none).
    valid : ndarray of shape (n, K), bool
        Candidates that exist (twins removed).
    b_stop : float
        Braking after the horizon [m/s²].

    Returns
    -------
    ndarray of shape (n, K), bool
        Valid candidates whose end of horizon plus braking distance stays before the
        line; where none does, the valid candidate that ends shortest.
    """
    reach = stopping_reach(ds, v, b_stop)
    return or_shortest(valid & (reach <= (limit - s0)[:, None]), valid, reach)


def stopping_reach(ds: np.ndarray, v: np.ndarray, b_stop: float) -> np.ndarray:
    """Where each candidate could stop: end of its horizon plus braking at ``b_stop`` [m], (n, K)."""
    return ds[:, :, -1] + v[:, :, -1] ** 2 / (2.0 * b_stop)


def or_shortest(ok: np.ndarray, pool: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """``ok``, and in each row with none, the ``pool`` candidate of least ``reach``, (n, K)."""
    ok = ok.copy()
    none = ~ok.any(axis=1)
    if none.any():
        ok[np.nonzero(none)[0], np.argmin(np.where(pool[none], reach[none], np.inf), axis=1)] = True
    return ok


def plan_overlaps(
    dec: np.ndarray,
    ds: np.ndarray,
    others: np.ndarray,
    s_pred: np.ndarray,
    route: np.ndarray,
    s: np.ndarray,
    length: np.ndarray,
    width: np.ndarray,
    pose,
    margin: float,
    every: int = 2,
    radius: float = 60.0,
    check: np.ndarray | None = None,
    slow_s: np.ndarray | None = None,
    stalemate_s: float = np.inf,
) -> np.ndarray:
    """Candidates whose box would intersect another road user's over the horizon.

    The other road users are predicted along their current plans (what they committed
    to at their last decision). Pairs whose grown boxes touch already, and pairs that
    have both been slow for ``stalemate_s``, are left to :func:`hold_overlaps` (which
    lets the one ahead slide away, and holds a stalemate by contact only).

    Parameters
    ----------
    dec : ndarray of shape (nd,), int
        Deciding vehicles.
    ds : ndarray of shape (nd, K, H + 1)
        Their candidates' distance from the decision point [m], step 0 = now.
    others : ndarray of shape (m,), int
        Vehicles present (the deciding ones among them).
    s_pred : ndarray of shape (m, H + 1)
        Arc length of each of ``others`` at the same steps, from its current plan [m].
    route, s, length, width : ndarray of shape (N,)
        Per vehicle: route index, arc length now [m], box length and width [m].
    pose : callable
        ``pose(route_idx, s) -> (xy (n, 2), heading (n,))`` on the routes.
    margin : float
        Boxes grown by this on every side [m].
    every : int
        Check every this many steps of the horizon.
    radius : float
        Only pairs whose centres are this close now are checked [m] (two vehicles at
        50 km/h close 28 m in 2 s).
    check : ndarray of shape (nd, K), bool, optional
        Only these candidates (e.g. those the stop line allows); default all.
    slow_s : ndarray of shape (N,), optional
        How long each vehicle has been slow [s] (below
        :data:`isgmt_data.synth.traffic.SLOW_SPEED`).
    stalemate_s : float
        See above [s]: two slow vehicles, each in the other's path, would otherwise each
        leave out every candidate that moves on (a Frankenburg 4-way locked so, and at
        Heckstraße a right turner leaving the stem and a left turner entering it crept
        towards each other for good).

    Returns
    -------
    ndarray of shape (nd, K), bool
        True where the candidate meets another's plan (False for unchecked ones).
    """
    nd, K, H1 = ds.shape
    unsafe = np.zeros((nd, K), bool)
    if nd == 0 or len(others) < 2:
        return unsafe
    pd = np.repeat(np.arange(nd), len(others))
    po = np.tile(np.arange(len(others)), nd)
    di, oi = dec[pd], others[po]
    keep = di != oi
    pd, po, di, oi = pd[keep], po[keep], di[keep], oi[keep]
    xy_d, hd_d = pose(route[di], s[di])
    xy_o, hd_o = pose(route[oi], s_pred[po, 0])
    # the two can meet only if their centres are within both reaches plus what each
    # travels over the horizon
    travel = ds[pd, :, -1].max(axis=1) + np.abs(s_pred[po, -1] - s_pred[po, 0])
    reach = 0.5 * (np.hypot(length[di], width[di]) + np.hypot(length[oi], width[oi])) + 2.0 * margin
    near = np.sum((xy_d - xy_o) ** 2, axis=1) < np.minimum(reach + travel, radius) ** 2
    touching = boxes_overlap(xy_d, hd_d, length[di], width[di], xy_o, hd_o, length[oi], width[oi], margin)
    keep = near & ~touching
    if slow_s is not None:
        keep &= ~((slow_s[di] >= stalemate_s) & (slow_s[oi] >= stalemate_s))
    pd, po, di, oi = pd[keep], po[keep], di[keep], oi[keep]
    if len(pd) == 0:
        return unsafe
    steps = np.arange(every, H1, every)
    T = len(steps)
    # one row per (pair, candidate to check), T times each
    pk, kk = np.nonzero(np.ones((len(pd), K), bool) if check is None else check[pd])
    if len(pk) == 0:
        return unsafe
    pd, po, di, oi = pd[pk], po[pk], di[pk], oi[pk]
    s_d = s[di][:, None] + ds[pd, kk][:, steps]
    xy_c, hd_c = pose(np.repeat(route[di], T), s_d.ravel())
    xy_p, hd_p = pose(np.repeat(route[oi], T), s_pred[po][:, steps].ravel())
    hit = boxes_overlap(xy_c, hd_c, np.repeat(length[di], T), np.repeat(width[di], T),
                        xy_p, hd_p, np.repeat(length[oi], T), np.repeat(width[oi], T), margin)
    np.logical_or.at(unsafe, (pd, kk), hit.reshape(-1, T).any(axis=1))
    return unsafe


def hold_overlaps(
    zones: ZoneTable,
    ids: np.ndarray,
    route: np.ndarray,
    s_prev: np.ndarray,
    s_new: np.ndarray,
    length: np.ndarray,
    width: np.ndarray,
    pose,
    margin: float,
    max_passes: int = 6,
    standing: np.ndarray | None = None,
    stalemate_s: float = np.inf,
) -> np.ndarray:
    """Vehicles that must stay where they were so that no two boxes intersect.

    Parameters
    ----------
    zones : ZoneTable
    ids : ndarray of shape (m,), int
        Vehicles present.
    route, length, width : ndarray of shape (N,)
    s_prev, s_new : ndarray of shape (m,)
        Arc length before and after the step [m] (``s_prev`` is overlap-free).
    pose : callable
        ``pose(route_idx, s) -> (xy (n, 2), heading (n,))`` on the routes.
    margin : float
        Boxes grown by this on every side [m].
    standing : ndarray of shape (m,), optional
        How long each vehicle has stood [s].
    stalemate_s : float
        Two vehicles that have both stood this long [s] keep apart by the boxes
        themselves (grown by :data:`CONTACT_MARGIN` only, not ``margin``).

    Returns
    -------
    ndarray of shape (m,), bool
        Held vehicles (their arc length stays ``s_prev``).
    """
    m = len(ids)
    held = np.zeros(m, bool)
    if m < 2:
        return held
    r = route[ids]
    L, W = length[ids], width[ids]
    reach = 0.5 * np.hypot(L, W) + margin
    ia, ib = np.triu_indices(m, 1)
    # a stalemate: two boxes just outside each other's margin, each of which the margin
    # stops as soon as either moves (two trucks beside each other at a roundabout entry
    # held each other for good); without the margin the one that goes on separates them
    # (CONTACT_MARGIN: the recording's exact poses between the steps)
    pair_margin = np.full(len(ia), float(margin))
    if standing is not None:
        pair_margin[(standing[ia] >= stalemate_s) & (standing[ib] >= stalemate_s)] = CONTACT_MARGIN
    xy0, hd0 = pose(r, s_prev)
    near0 = np.sum((xy0[ia] - xy0[ib]) ** 2, axis=1) < (reach[ia] + reach[ib]) ** 2
    before = np.zeros(len(ia), bool)
    before[near0] = boxes_overlap(xy0[ia[near0]], hd0[ia[near0]], L[ia[near0]], W[ia[near0]],
                                  xy0[ib[near0]], hd0[ib[near0]], L[ib[near0]], W[ib[near0]], pair_margin[near0])
    for _ in range(max_passes):
        s_cur = np.where(held, s_prev, s_new)
        xy, hd = pose(r, s_cur)
        near = np.nonzero(np.sum((xy[ia] - xy[ib]) ** 2, axis=1) < (reach[ia] + reach[ib]) ** 2)[0]
        a, b = ia[near], ib[near]
        pre_near = before[near]
        hit = boxes_overlap(xy[a], hd[a], L[a], W[a], xy[b], hd[b], L[b], W[b], pair_margin[near])
        # boxes already within the margin before the step (grown boxes touching) hold
        # only on contact of the boxes themselves: with the margin, two vehicles that
        # graze each other on a turn would hold each other for good
        if pre_near.any():
            p = np.nonzero(pre_near & hit)[0]
            hit[p] = boxes_overlap(xy[a[p]], hd[a[p]], L[a[p]], W[a[p]], xy[b[p]], hd[b[p]], L[b[p]], W[b[p]],
                                   CONTACT_MARGIN)
        # of touching boxes the one ahead may move on (it separates them); only the one
        # behind is held
        hit &= ~(pre_near & (held[a] | held[b]))
        a, b, pre = a[hit], b[hit], pre_near[hit]
        if len(a) == 0:
            break
        prog_a = s_cur[a] - np.nan_to_num(zones.ref[r[a], r[b]], nan=0.0)
        prog_b = s_cur[b] - np.nan_to_num(zones.ref[r[b], r[a]], nan=0.0)
        loser = np.where(prog_a < prog_b, a, b)
        # the loser may already be held (it did not move): then the winner stops too
        already = held[loser] & ~pre
        held[loser] = True
        held[np.where(loser == a, b, a)[already]] = True
    return held
