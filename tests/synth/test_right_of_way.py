"""Right of way, stop lines, the deadlock breaker and the no-overlap hold of the drivers."""

from __future__ import annotations

import numpy as np
import pytest

from isgmt_data.scenes import get_scene
from isgmt_data.scenes.boxes import boxes_overlap, near_pairs
from isgmt_data.synth.right_of_way import (
    RightOfWayConfig,
    allowed_candidates,
    hold_overlaps,
    stop_limits,
    zone_table,
)


@pytest.fixture(scope="module")
def heck():
    sc = get_scene("heckstrasse")
    return sc, sc.route_names()


def test_zone_table_follows_the_scene(heck):
    sc, names = heck
    z = zone_table(sc, names)
    i, j = names.index("S-W"), names.index("W-E")
    c = next(c for c in sc.conflicts_of("S-W") if c.route_b == "W-E")
    assert z.has[i, j, 0] and z.has[j, i, 0] and not z.has[i, j, 1:].any()
    assert z.s_in[i, j, 0] == pytest.approx(c.s_a[0]) and z.s_out[i, j, 0] == pytest.approx(c.s_a[1])
    assert z.s_in[j, i, 0] == pytest.approx(c.s_b[0])
    assert z.a_yields[i, j, 0] and z.b_yields[j, i, 0] and not z.a_yields[j, i, 0]
    # diverges are not zones: S-W and S-E share the stem and split
    assert not z.has[i, names.index("S-E")].any()
    # roundabout: every ring merge of the scene is in the table, seen the same from both
    # routes, entering yielding to circulating; two routes can share two stretches
    rb = get_scene("neuweiler")
    rn = rb.route_names()
    zr = zone_table(rb, rn)
    merges = [c for c in rb.conflicts if c.kind == "merge"]
    assert zr.has.sum() == 2 * len(merges) and zr.has.shape[2] == 2
    for c in merges:
        a, b = rn.index(c.route_a), rn.index(c.route_b)
        (k,) = np.nonzero(np.isclose(zr.s_in[a, b], c.s_a[0]))[0]
        assert zr.s_in[b, a, k] == pytest.approx(c.s_b[0])
        assert zr.a_yields[a, b, k] == (c.yielder == c.route_a)
        assert zr.b_yields[b, a, k] == (c.yielder == c.route_a)


def _state(names, entries):
    """Per-vehicle arrays for (route, s, v, length, beta, standing) tuples."""
    r = np.array([names.index(e[0]) for e in entries])
    s, v, L, b, st = (np.array([e[k] for e in entries], dtype=float) for k in range(1, 6))
    return r, s, v, L, b, st


def test_minor_road_waits_for_a_close_main_road_vehicle_and_goes_in_a_gap(heck):
    sc, names = heck
    z = zone_table(sc, names)
    cfg = RightOfWayConfig()
    zin = z.s_in[names.index("S-W"), names.index("W-E"), 0]
    zin_e = z.s_in[names.index("S-W"), names.index("E-S"), 0]
    line = min(zin, zin_e) - 2.25 - cfg.stop_buffer
    for w_e_s, want_wait in ((15.0, True), (-400.0, False)):  # W-E 13 m before its zone / far away
        r, s, v, L, b, st = _state(names, [("S-W", 20.0, 3.0, 4.5, 0.5, 0.0), ("W-E", w_e_s, 13.9, 4.5, 0.5, 0.0)])
        lim, forced = stop_limits(z, cfg, np.array([0]), np.array([0, 1]), r, s, v, L, b,
                                  np.array([5.2]), st, np.arange(2), 13.9)
        if want_wait:
            assert lim[0] == pytest.approx(line)
        else:
            assert np.isinf(lim[0])
        assert not forced[0]
    # the main road vehicle never waits for the minor one that stands at its line
    r, s, v, L, b, st = _state(names, [("S-W", line, 0.0, 4.5, 0.5, 0.0), ("W-E", 15.0, 13.9, 4.5, 0.5, 0.0)])
    lim, _ = stop_limits(z, cfg, np.array([1]), np.array([0, 1]), r, s, v, L, b,
                         np.array([13.9]), st, np.arange(2), 13.9)
    assert np.isinf(lim[0])


def test_beta_sets_the_accepted_gap(heck):
    """An aggressive driver (β = −1) goes in a gap that a cooperative one (β = 2) waits for."""
    sc, names = heck
    z = zone_table(sc, names)
    cfg = RightOfWayConfig()
    ws = np.linspace(-150.0, 20.0, 341)
    waits = {}
    for beta in (-1.0, 2.0):
        w = []
        for x in ws:
            r, s, v, L, b, st = _state(names, [("S-W", 20.0, 3.0, 4.5, beta, 0.0), ("W-E", x, 13.9, 4.5, 0.5, 0.0)])
            lim, _ = stop_limits(z, cfg, np.array([0]), np.array([0, 1]), r, s, v, L, b,
                                 np.array([5.2]), st, np.arange(2), 13.9)
            w.append(np.isfinite(lim[0]))
        waits[beta] = np.array(w)
    # the cooperative driver waits for every gap the aggressive one waits for, and more
    assert (waits[2.0] >= waits[-1.0]).all() and waits[2.0].sum() > waits[-1.0].sum()
    # the difference in accepted gap is (2 − (−1))·gap_slope = 1.5 s, i.e. ≈ 21 m at 13.9 m/s
    extra_m = (waits[2.0].sum() - waits[-1.0].sum()) * (ws[1] - ws[0])
    assert extra_m == pytest.approx(3.0 * cfg.gap_slope * 13.9, rel=0.35)


def test_deadlock_breaker_lets_the_right_of_way_vehicle_go(heck):
    sc, names = heck
    z = zone_table(sc, names)
    cfg = RightOfWayConfig(standstill_s=8.0)
    # E-S (left turn from the main road) stands before the W-E zone, its stop line for
    # the merge with W-S moved back before it; W-S, which it yields to at their merge,
    # stands too; after 8 s E-S is not released (W-S has right of way), but once W-S has
    # stood 8 s as well, the earlier arrival goes
    zin = z.s_in[names.index("E-S"), names.index("W-E"), 0]
    for st_es, st_ws, want in ((9.0, 0.0, False), (9.0, 9.0, True), (3.0, 9.0, False)):
        r, s, v, L, b, st = _state(names, [("E-S", zin - 4.0, 0.0, 4.5, 0.5, st_es),
                                           ("W-S", 14.0, 0.0, 4.5, 0.5, st_ws)])
        lim, forced = stop_limits(z, cfg, np.array([0]), np.array([0, 1]), r, s, v, L, b,
                                  np.array([5.2]), st, np.arange(2), 13.9)
        assert forced[0] == want and np.isinf(lim[0]) == want


def test_a_driver_in_the_box_goes_through_and_the_main_road_waits(heck):
    sc, names = heck
    z = zone_table(sc, names)
    cfg = RightOfWayConfig()
    iw, ie = names.index("S-W"), names.index("E-W")
    merge = next(k for k in range(z.has.shape[2]) if z.has[iw, ie, k])
    cross = next(c for c in sc.conflicts_of("S-W") if c.route_b == "W-E")
    # S-W has crossed into the W-E lane (front past the crossing's start) and stands; E-W,
    # which S-W yields to at their merge, comes at 8 m/s 30 m before the merge
    s_sw = cross.s_a[0] + 1.0
    s_ew = z.s_in[ie, iw, merge] - 30.0
    r, s, v, L, b, st = _state(names, [("S-W", s_sw, 0.0, 4.5, 0.5, 0.0), ("E-W", s_ew, 8.0, 4.5, 0.5, 0.0)])
    lim, _ = stop_limits(z, cfg, np.array([0, 1]), np.array([0, 1]), r, s, v, L, b,
                         np.array([5.0, 13.9]), st, np.arange(2), 13.9)
    assert np.isinf(lim[0])  # S-W does not stop in the box for the merge
    assert lim[1] <= z.s_in[ie, iw, merge] - 0.5 * 4.5  # E-W stops before it
    # outside the box, before its first zone, the same S-W waits for E-W
    first = z.on_route_in[iw].min()
    s[0] = first - 4.0
    lim, _ = stop_limits(z, cfg, np.array([0]), np.array([0, 1]), r, s, v, L, b,
                         np.array([5.0]), st, np.arange(2), 13.9)
    assert lim[0] <= first - 0.5 * 4.5


def test_allowed_candidates_stop_before_the_line():
    # three candidates at 10 m/s over 2 s: keep speed, −2, −5 m/s²
    t = np.arange(21) * 0.1
    acc = np.array([0.0, -2.0, -5.0])
    v = np.maximum(10.0 + acc[:, None] * t[None], 0.0)
    ds = np.concatenate([np.zeros((3, 1)), np.cumsum(0.5 * (v[:, 1:] + v[:, :-1]) * 0.1, axis=1)], axis=1)
    ok = np.ones((1, 3), bool)
    # braking at 4 m/s² after the horizon: reach = ds(2 s) + v²/8
    reach = ds[:, -1] + v[:, -1] ** 2 / 8.0
    for limit, want in ((reach[0] + 0.1, [1, 1, 1]), (reach[1] + 0.1, [0, 1, 1]), (reach[2] + 0.1, [0, 0, 1])):
        got = allowed_candidates(ds[None], v[None], np.zeros(1), np.array([limit]), ok, 4.0)
        assert got[0].astype(int).tolist() == want
    # nothing fits: the one that ends shortest
    got = allowed_candidates(ds[None], v[None], np.zeros(1), np.array([1.0]), ok, 4.0)
    assert got[0].astype(int).tolist() == [0, 0, 1]


def test_hold_keeps_boxes_apart_and_lets_the_one_ahead_pass(heck):
    sc, names = heck
    z = zone_table(sc, names)
    routes = [sc.routes[n] for n in names]

    def pose(r, s):
        xy = np.stack([routes[k].path.position([si])[0] for k, si in zip(r, s, strict=True)])
        hd = np.array([float(routes[k].path.heading(min(si, routes[k].path.length - 1e-9))) for k, si in zip(r, s, strict=True)])
        return xy, hd

    route = np.array([names.index("S-W"), names.index("W-E")])
    L = np.array([4.5, 4.5])
    W = np.array([1.8, 1.8])
    c = next(c for c in sc.conflicts_of("S-W") if c.route_b == "W-E")
    # W-E is at the crossing point, S-W would step into it
    s_prev = np.array([c.point_a - 4.0, c.point_b])
    s_new = np.array([c.point_a - 1.0, c.point_b + 1.0])
    held = hold_overlaps(z, np.array([0, 1]), route, s_prev, s_new, L, W, pose, 0.3)
    assert held.tolist() == [True, False]
    xy, hd = pose(route, np.where(held, s_prev, s_new))
    assert not boxes_overlap(xy[:1], hd[:1], L[:1], W[:1], xy[1:], hd[1:], L[1:], W[1:])[0]


_DUR = 240.0


@pytest.fixture(scope="module", params=[("heckstrasse", 11), ("neuweiler", 11), ("neuweiler", 5),
                                        ("kackertstrasse", 11), ("kackertstrasse", 5),
                                        ("thiergarten", 11), ("thiergarten", 1)], ids=str)
def row_traffic(request):
    from isgmt_data.synth.traffic import TrafficConfig, simulate_traffic

    loc, seed = request.param
    sc = get_scene(loc)
    tr = simulate_traffic(sc, duration_s=_DUR, seed=seed,
                          config=TrafficConfig(right_of_way=RightOfWayConfig(enabled=True)))
    return loc, sc, tr


def test_simulated_traffic_never_overlaps(row_traffic):
    from isgmt_data.synth.traffic import route_heading_exact, route_position_exact

    _, sc, tr = row_traffic
    routes = [sc.routes[n] for n in tr.route_names]
    nst = np.diff(tr.offsets)
    veh = np.repeat(np.arange(len(nst)), nst)
    step = tr.spawn_step[veh] + (np.arange(len(veh)) - tr.offsets[:-1][veh])
    r = tr.route[veh]
    s = np.minimum(tr.s, np.array([x.path.length for x in routes])[r])
    xy = route_position_exact(routes, r, s)
    hd = route_heading_exact(routes, r, s)
    i, j = near_pairs(step, xy, 13.0)
    hit = boxes_overlap(xy[i], hd[i], tr.length[veh[i]], tr.width[veh[i]],
                        xy[j], hd[j], tr.length[veh[j]], tr.width[veh[j]])
    assert hit.sum() == 0 and len(nst) > 30


def test_simulated_traffic_always_leaves(row_traffic):
    # every roundabout and the T-intersection, several seeds: nobody waits for good
    # (Neuweiler 5, Kackertstraße 11 and Thiergarten 11 locked before the stalemate rule
    # of the hold and the contact zones at diverges)
    loc, _, tr = row_traffic
    nst = np.diff(tr.offsets)
    end = tr.spawn_step + nst
    early = tr.spawn_step * 0.1 < _DUR - 90.0
    # every vehicle that arrived more than 90 s before the end has left, within 90 s
    assert (end[early] < int(_DUR / 0.1) - 1).all()
    assert (nst[early] * 0.1 < 90.0).all()


def test_two_standing_vehicles_in_a_stalemate_are_held_by_their_boxes_only(heck):
    # two lanes converging at 10°, the boxes just outside each other's margin: any step
    # of either brings the grown boxes together, so the margin alone would hold both for
    # good (two trucks at a Neuweiler entry did); once both have stood stalemate_s, only
    # contact of the boxes themselves holds, and the one that goes separates them
    sc, names = heck
    z = zone_table(sc, names)
    cfg = RightOfWayConfig()
    theta = np.radians(10.0)
    L, W = np.array([4.5, 4.5]), np.array([1.8, 1.8])

    def make_pose(y0):
        def pose(r, s):
            r, s = np.asarray(r), np.asarray(s, float)
            x = np.where(r == 0, s, s * np.cos(theta))
            y = np.where(r == 0, 0.0, y0 - s * np.sin(theta))
            return np.stack([x, y], axis=1), np.where(r == 0, 0.0, -theta)
        return pose

    def grown_touch(y0):
        xy, hd = make_pose(y0)(np.array([0, 1]), np.array([10.0, 10.0]))
        return boxes_overlap(xy[:1], hd[:1], L[:1], W[:1], xy[1:], hd[1:], L[1:], W[1:], cfg.margin)[0]

    lo, hi = 1.8, 6.0  # lateral offset where the grown boxes just stop touching
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if grown_touch(mid) else (lo, mid)
    pose = make_pose(hi + 0.005)
    route, ids = np.array([0, 1]), np.array([0, 1])
    s_prev, s_new = np.array([10.0, 10.0]), np.array([10.1, 10.1])
    fresh = hold_overlaps(z, ids, route, s_prev, s_new, L, W, pose, cfg.margin,
                          standing=np.zeros(2), stalemate_s=cfg.stalemate_s)
    assert fresh.tolist() == [True, True]  # the stalemate the rule is for
    long = hold_overlaps(z, ids, route, s_prev, s_new, L, W, pose, cfg.margin,
                         standing=np.full(2, cfg.stalemate_s), stalemate_s=cfg.stalemate_s)
    assert not long.all()
    xy, hd = pose(route, np.where(long, s_prev, s_new))
    assert not boxes_overlap(xy[:1], hd[:1], L[:1], W[:1], xy[1:], hd[1:], L[1:], W[1:])[0]
