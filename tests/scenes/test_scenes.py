"""Scene geometry: lookup, route shape, computed conflict zones, pixel mapping, background."""

import math

import numpy as np
import pytest

from isgmt_data.errors import InputError
from isgmt_data.scenes import (
    A_LAT_MAX,
    Conflict,
    Polyline,
    Scene,
    find_conflicts,
    get_scene,
    list_scenes,
    render_background,
)
from isgmt_data.scenes.conflicts import _pair_conflicts

ALL = list_scenes()
REQUIRED = ["heckstrasse", "neukoellner", "neuweiler", "thiergarten"]


def _dist_to(scene: Scene, route: str, xy: np.ndarray) -> np.ndarray:
    return np.abs(scene.routes[route].path.project(xy)[1])


def _find(scene: Scene, a: str, b: str, kind: str) -> list[Conflict]:
    return [c for c in scene.conflicts_of(a) if c.route_b == b and c.kind == kind]


# -- lookup ------------------------------------------------------------------------------


def test_required_and_extra_scenes_are_listed():
    assert set(REQUIRED) <= set(ALL)
    assert {"bendplatz", "frankenburg", "kackertstrasse"} <= set(ALL)
    assert ALL == sorted(set(ALL), key=ALL.index)  # no duplicates


@pytest.mark.parametrize(
    "alias, slug",
    [
        ("heckstrasse", "heckstrasse"),
        ("Heckstraße", "heckstrasse"),
        ("HECKSTRASSE", "heckstrasse"),
        ("T-intersection #1", "heckstrasse"),
        ("inD:3", "heckstrasse"),
        (3, "heckstrasse"),
        ("aseag", "neukoellner"),
        ("Neuköllner Straße", "neukoellner"),
        ("neukoellner", "neukoellner"),
        ("inD:4", "neukoellner"),
        ("Neuweiler", "neuweiler"),
        ("rounD:0", "neuweiler"),
        ("roundabout #1", "neuweiler"),
        ("Thiergarten", "thiergarten"),
        ("rounD:2", "thiergarten"),
        ("Kackertstraße", "kackertstrasse"),
    ],
)
def test_aliases_resolve(alias, slug):
    assert get_scene(alias).name == slug


def test_unknown_and_ambiguous_names_are_clear_errors():
    with pytest.raises(InputError, match="known scenes: .*heckstrasse"):
        get_scene("marienplatz")
    with pytest.raises(InputError, match="ambiguous"):
        get_scene("1")  # inD 1 = bendplatz, rounD 1 = kackertstrasse
    assert get_scene("1", dataset="rounD").name == "kackertstrasse"
    with pytest.raises(ValueError):  # InputError is a ValueError for library callers
        get_scene("nowhere")


def test_metadata_comes_from_the_ingest_registry():
    from isgmt_data.ingest.locations import get_location

    for name in ALL:
        sc = get_scene(name)
        loc = get_location(sc.dataset, name)
        assert sc.location_id == loc.location_id
        assert sc.ortho_px_to_meter == loc.ortho_px_to_meter
        assert sc.centre == pytest.approx(loc.centre_xy)
        assert sc.utm_origin == loc.utm_origin
        assert sc.scale_down == {"inD": 12, "rounD": 10}[sc.dataset]


# -- routes ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ALL)
def test_routes_start_and_end_inside_extent_far_from_centre(name):
    sc = get_scene(name)
    x0, x1, y0, y1 = sc.extent
    W, H = sc.image_size
    img = (0.0, W * sc.m_per_px, -H * sc.m_per_px, 0.0)
    assert img[0] <= x0 < x1 <= img[1] and img[2] <= y0 < y1 <= img[3]
    c = np.asarray(sc.centre)
    for r in sc.routes.values():
        pts = r.path.points
        assert np.all((pts[:, 0] > x0) & (pts[:, 0] < x1) & (pts[:, 1] > y0) & (pts[:, 1] < y1))
        # arms long enough that a vehicle is tracked for seconds before the conflicts (the
        # image frame, whose origin is its top-left corner, caps the northern arms of the
        # extra 4-way sites at ~25 m)
        lo = 28.0 if name in REQUIRED else 20.0
        assert np.linalg.norm(pts[0] - c) > lo and np.linalg.norm(pts[-1] - c) > lo, r.name


@pytest.mark.parametrize("name", ALL)
def test_routes_have_no_kinks_and_v_desired_follows_curvature(name):
    sc = get_scene(name)
    for r in sc.routes.values():
        ds = 0.5
        xy = r.path.position(np.arange(0.0, r.length, ds))
        step = np.diff(xy, axis=0)
        yaw = np.arctan2(step[:, 1], step[:, 0])  # chord headings every 0.5 m
        dyaw = np.abs((np.diff(yaw) + np.pi) % (2 * np.pi) - np.pi)
        # heading changes at most like the tightest designed arc (plus sampling slack)
        r_seen = ds / max(dyaw.max(), 1e-12)
        assert dyaw.max() < ds / 5.0 + 0.02, (
            f"{name} {r.name} kink {np.degrees(dyaw.max()):.1f} deg"
        )
        if r.turn == "straight" and sc.kind != "roundabout":
            assert dyaw.max() < 1e-9 and r.v_desired == pytest.approx(sc.speed_limit)
        else:
            # the radius seen in the geometry matches the one the speed was computed from
            assert r_seen == pytest.approx(r.r_min, rel=0.1)
            assert r.v_desired == pytest.approx(
                min(sc.speed_limit, math.sqrt(A_LAT_MAX * r_seen)), rel=0.06
            )
            assert r.v_desired < sc.speed_limit
    assert sc.v_ref == pytest.approx(max(r.v_desired for r in sc.routes.values()))


def test_heckstrasse_routes_and_right_hand_traffic():
    sc = get_scene("heckstrasse")
    assert sc.kind == "t-intersection"
    assert sc.route_names() == ["E-S", "E-W", "S-E", "S-W", "W-E", "W-S"]
    turns = {n: r.turn for n, r in sc.routes.items()}
    assert turns == {
        "E-S": "left",
        "E-W": "straight",
        "S-E": "right",
        "S-W": "left",
        "W-E": "straight",
        "W-S": "right",
    }
    assert [n for n, r in sc.routes.items() if r.priority] == ["E-S", "E-W", "W-E", "W-S"]
    cy = sc.centre[1]
    # drive on the right: eastbound south of the centre line, westbound north of it
    assert np.allclose(sc.routes["W-E"].path.points[:, 1], cy - sc.lane_width / 2)
    assert np.allclose(sc.routes["E-W"].path.points[:, 1], cy + sc.lane_width / 2)
    # the stem is to the south; the ego's route S-W starts there and ends in the west
    sw = sc.routes["S-W"].path
    assert sw.points[0, 1] < cy - 30 and sw.points[-1, 0] < sc.centre[0] - 30


@pytest.mark.parametrize("name", ["neuweiler", "thiergarten", "kackertstrasse"])
def test_roundabout_routes_go_counter_clockwise_on_the_ring(name):
    sc = get_scene(name)
    assert sc.kind == "roundabout" and len(sc.routes) == 12
    r_island, r_ring, r_outer = sc.ring
    assert r_island < r_ring < r_outer
    c = np.asarray(sc.centre)
    for r in sc.routes.values():
        xy = r.path.resample(0.5) - c
        rad = np.hypot(xy[:, 0], xy[:, 1])
        assert rad.min() == pytest.approx(r_ring, abs=0.05)  # on the ring, never inside it
        ang = np.unwrap(np.arctan2(xy[:, 1], xy[:, 0]))
        on_ring = rad < r_ring + 0.05
        assert np.all(np.diff(ang[on_ring]) > 0), r.name  # counter-clockwise
        swept = ang[on_ring][-1] - ang[on_ring][0]
        expect = {"right": 90, "straight": 180, "left": 270}[r.turn]
        assert abs(np.degrees(swept) - expect) < 65, (r.name, np.degrees(swept))
    nw = get_scene("neuweiler")
    assert nw.ring == (15.6, 20.0, 25.0)


# -- conflicts ---------------------------------------------------------------------------


def test_heckstrasse_stem_left_turn_crosses_near_lane_and_merges_into_far_lane():
    sc = get_scene("heckstrasse")
    (cross,) = _find(sc, "S-W", "W-E", "cross")
    (merge,) = _find(sc, "S-W", "E-W", "merge")
    assert cross.yielder == "S-W" and merge.yielder == "S-W"
    assert cross.point_a < merge.point_a  # first the near lane, then the far one
    # the crossing point lies on both centre lines
    pa = sc.routes["S-W"].path.position(cross.point_a)
    pb = sc.routes["W-E"].path.position(cross.point_b)
    assert np.linalg.norm(pa - pb) < 0.05
    # the merge point is where S-W reaches the E-W lane: on it from there on
    sw = sc.routes["S-W"].path
    after = sw.position(np.linspace(merge.point_a, sw.length, 20))
    assert _dist_to(sc, "E-W", after).max() < 0.02
    assert _dist_to(sc, "E-W", sw.position(merge.point_a - 2.0)) > 0.1
    # E-S (main-road left turn) crosses the oncoming W-E lane and yields
    (c2,) = _find(sc, "E-S", "W-E", "cross")
    assert c2.yielder == "E-S"
    # shared entries split
    assert len(_find(sc, "W-E", "W-S", "diverge")) == 1
    assert len(_find(sc, "S-W", "S-E", "diverge")) == 1
    # the two straight directions never conflict (adjacent lanes, one lane width apart)
    assert not [c for c in sc.conflicts if {c.route_a, c.route_b} == {"W-E", "E-W"}]


@pytest.mark.parametrize("name", ALL)
def test_conflict_intervals_are_where_centre_lines_are_closer_than_a_lane(name):
    sc = get_scene(name)
    w = sc.lane_width
    for c in sc.conflicts:
        a, b = sc.routes[c.route_a].path, sc.routes[c.route_b].path
        for (lo, hi), p, pa, pb in ((c.s_a, a, a, b), (c.s_b, b, b, a)):
            assert 0 <= lo <= hi <= p.length + 1e-9
            inside = pa.position(np.linspace(lo, hi, 25)[1:-1])
            assert np.all(np.abs(pb.project(inside)[1]) < w + 1e-6), (c, "inside")
        assert c.s_a[0] - 1e-6 <= c.point_a <= c.s_a[1] + 1e-6
        assert c.s_b[0] - 1e-6 <= c.point_b <= c.s_b[1] + 1e-6
        # the two conflict points are the closest approach (the same place on the ground
        # where the centre lines cross or join)
        gap = np.linalg.norm(a.position(c.point_a) - b.position(c.point_b))
        closest = np.abs(b.project(a.position(np.linspace(*c.s_a, 200)))[1]).min()
        assert gap < closest + 0.05, (c, gap, closest)


@pytest.mark.parametrize("name", ["heckstrasse", "neuweiler", "bendplatz"])
def test_conflicts_are_symmetric(name):
    sc = get_scene(name)
    names = sc.route_names()
    for i, na in enumerate(names):
        for nb in names[i + 1 :]:
            ab = _pair_conflicts(sc.routes[na], sc.routes[nb], sc.lane_width, 0.25)
            ba = _pair_conflicts(sc.routes[nb], sc.routes[na], sc.lane_width, 0.25)
            assert len(ab) == len(ba), (na, nb)
            ab = sorted(ab, key=lambda t: t[3])
            ba = sorted(ba, key=lambda t: t[4])
            for x, y in zip(ab, ba, strict=True):
                assert x[0] == y[0]
                np.testing.assert_allclose(x[1], y[2], atol=0.3)
                np.testing.assert_allclose(x[2], y[1], atol=0.3)
                np.testing.assert_allclose([x[3], x[4]], [y[4], y[3]], atol=0.6)


@pytest.mark.parametrize("name", ["neuweiler", "thiergarten", "kackertstrasse"])
def test_every_roundabout_entry_merges_with_the_ring_and_yields(name):
    sc = get_scene(name)
    assert not [c for c in sc.conflicts if c.kind == "cross"]
    c0 = np.asarray(sc.centre)
    for r in sc.routes.values():
        merges = [c for c in sc.conflicts_of(r.name) if c.kind == "merge" and c.yielder == r.name]
        assert merges, r.name
        # the first yielding merge is where the route reaches the ring
        first = min(m.point_a for m in merges)
        rad = np.linalg.norm(r.path.position(first) - c0)
        assert rad == pytest.approx(sc.ring[1], abs=0.3)
        # it yields there to exactly the routes of other arms that pass its entry point
        entry_pt = r.path.position(first)
        passing = {
            o.name
            for o in sc.routes.values()
            if o.entry != r.entry and _dist_to(sc, o.name, entry_pt) < 0.3
        }
        yielded_to = {m.route_b for m in merges if abs(m.point_a - first) < 1.0}
        assert yielded_to == passing and len(passing) >= 3, r.name
    # a right turn and the next arm's straight route share the ring segment
    (m,) = _find(sc, "E-N", "S-N", "merge")
    assert m.yielder == "E-N"


def test_conflicts_of_orients_and_sorts():
    sc = get_scene("heckstrasse")
    cs = sc.conflicts_of("S-W")
    assert all(c.route_a == "S-W" for c in cs)
    assert [c.point_a for c in cs] == sorted(c.point_a for c in cs)
    assert {c.route_b for c in cs} == {"S-E", "W-E", "E-W", "E-S"}
    with pytest.raises(InputError, match="no route"):
        sc.conflicts_of("N-S")


def test_find_conflicts_on_hand_made_crossing():
    from isgmt_data.scenes import Polyline, Route

    a = Route("a", Polyline([[-20, 0], [20, 0]]), "W", "E", "straight", True, 10.0)
    b = Route("b", Polyline([[5, -20], [5, 20]]), "S", "N", "straight", False, 10.0)
    (c,) = find_conflicts({"a": a, "b": b}, lane_width=3.5)
    assert c.kind == "cross" and c.yielder == "b"
    assert c.point_a == pytest.approx(25.0, abs=1e-6) and c.point_b == pytest.approx(20.0, abs=1e-6)
    # closer than 3.5 m within ±3.5 m of the crossing (at right angles)
    np.testing.assert_allclose(c.s_a, (21.5, 28.5), atol=0.26)
    np.testing.assert_allclose(c.s_b, (16.5, 23.5), atol=0.26)


# -- pixels and background ---------------------------------------------------------------


@pytest.mark.parametrize("name", ALL)
def test_pixel_mapping_and_image_size(name):
    sc = get_scene(name)
    m = sc.ortho_px_to_meter * sc.scale_down
    px = sc.to_pixels(np.array([sc.centre, [0.0, 0.0]]))
    np.testing.assert_allclose(px[0], [sc.centre[0] / m, -sc.centre[1] / m])
    np.testing.assert_allclose(px[1], [0.0, 0.0])
    np.testing.assert_allclose(sc.from_pixels(px), [sc.centre, [0.0, 0.0]], atol=1e-9)
    W, H = sc.image_size
    assert 0 < px[0, 0] < W and 0 < px[0, 1] < H
    if sc.dataset == "inD":
        assert 1000 <= W <= 1300 and 620 <= H <= 790


@pytest.mark.parametrize("name", ALL)
def test_background_has_road_under_every_route_and_grass_away_from_it(name):
    sc = get_scene(name)
    img = render_background(sc)
    W, H = sc.image_size
    assert img.shape == (H, W, 3) and img.dtype == np.uint8
    rgb = img.astype(int)
    grey = (np.abs(rgb[..., 0] - rgb[..., 2]) < 20) & (np.abs(rgb[..., 1] - rgb[..., 0]) < 20)
    green = rgb[..., 1] > rgb[..., 0] + 20
    for r in sc.routes.values():
        px = np.floor(sc.to_pixels(r.path.resample(1.0))).astype(int)
        assert grey[px[:, 1], px[:, 0]].all(), r.name
    # pixels 8 m or more from every lane centre (and off the ring road) are grass; the
    # arms' roads run on past the routes' ends, off the image
    rows, cols = np.mgrid[0:H:31, 0:W:31]
    xy = sc.from_pixels(np.stack([cols + 0.5, rows + 0.5], axis=-1).reshape(-1, 2))
    d = np.full(len(xy), np.inf)
    for r in sc.routes.values():
        p = r.path.points
        u0 = (p[0] - p[1]) / np.linalg.norm(p[0] - p[1])
        u1 = (p[-1] - p[-2]) / np.linalg.norm(p[-1] - p[-2])
        ext = Polyline(np.vstack([p[0] + 100 * u0, p, p[-1] + 100 * u1]))
        d = np.minimum(d, np.abs(ext.project(xy)[1]))
    far = d > 8.0
    if sc.ring is not None:
        far &= np.abs(np.linalg.norm(xy - np.asarray(sc.centre), axis=1) - sc.ring[1]) > 8.0
    assert far.sum() > 100
    assert green[rows.ravel()[far], cols.ravel()[far]].all()


def test_background_is_deterministic_per_seed():
    sc = get_scene("heckstrasse")
    a, b, c = (
        render_background(sc, seed=1),
        render_background(sc, seed=1),
        render_background(sc, seed=2),
    )
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_max_speed_is_free_on_the_arms_and_capped_in_the_turn():
    sc = get_scene("heckstrasse")
    r = sc.routes["S-W"]
    s = np.linspace(0.0, r.length, 600)
    v = r.max_speed(s)
    assert v[0] == pytest.approx(sc.speed_limit) and v[-1] == pytest.approx(sc.speed_limit)
    assert v.min() == pytest.approx(r.v_desired, rel=0.05)
    # the slow part is the 9 m arc: a left turn of a quarter circle, 14.1 m long
    slow = s[v < 0.9 * sc.speed_limit]
    assert slow.max() - slow.min() == pytest.approx(9.0 * np.pi / 2, abs=1.5)
    assert np.all(r.curvature(slow) > 0)  # left turn: positive curvature
    assert np.all(sc.routes["S-E"].curvature(r.length / 2) <= 0)
    ring = get_scene("neuweiler")
    rr = ring.routes["E-W"]
    on_ring = rr.max_speed(rr.length / 2)  # half-way round: on the ring
    assert on_ring == pytest.approx(math.sqrt(A_LAT_MAX * ring.ring[1]), rel=0.05)


def test_scene_is_immutable_and_path_table_follows_route_names():
    sc = get_scene("neuweiler")
    with pytest.raises(AttributeError):
        sc.name = "x"
    table, names = sc.path_table(ds=0.5)
    assert names == sc.route_names()
    idx = np.arange(len(names))
    np.testing.assert_allclose(
        table.position(idx, np.zeros(len(names))),
        [sc.routes[n].path.points[0] for n in names],
    )
    np.testing.assert_allclose(table.lengths, [sc.routes[n].length for n in names])


def test_save_background_and_figure(tmp_path):
    from PIL import Image

    from isgmt_data.scenes.render import save_background, save_scene_figure

    sc = get_scene("heckstrasse")
    save_background(sc, tmp_path / "30_background.png", seed=3)
    img = np.asarray(Image.open(tmp_path / "30_background.png"))
    assert np.array_equal(img, render_background(sc, seed=3))
    save_scene_figure(sc, tmp_path / "fig.png", highlight="S-W")
    assert Image.open(tmp_path / "fig.png").size[0] > 500
    assert sorted(p.name for p in tmp_path.iterdir()) == ["30_background.png", "fig.png"]


def test_find_conflicts_on_hand_made_merge_and_diverge():
    from isgmt_data.scenes import Polyline, Route, arc

    # a right turn (radius 10) onto a straight lane x in [-30, 40] at y = 0, joining at x = 0
    main = Route("main", Polyline([[-30.0, 0.0], [40.0, 0.0]]), "W", "E", "straight", True, 14.0)
    # ramp: north along x = -10, then a quarter circle from (-10, -10) to (0, 0), then east
    quarter = arc((0.0, -10.0), 10.0, np.pi, np.pi / 2, 200)
    ramp_pts = np.vstack([[[-10.0, -30.0]], quarter, [[40.0, 0.0]]])
    ramp = Route("ramp", Polyline(ramp_pts), "S", "E", "right", False, 5.0)
    (m,) = find_conflicts({"main": main, "ramp": ramp}, lane_width=3.5)
    assert m.kind == "merge" and m.yielder == "ramp" and m.route_a == "main"
    # joins at (0, 0): s = 30 on main, 20 + 10·π/2 on the ramp (within the 2 cm offset band)
    assert m.point_a == pytest.approx(30.0, abs=0.25)
    assert m.point_b == pytest.approx(20.0 + 5 * np.pi, abs=0.25)
    assert m.s_a[1] == pytest.approx(main.length) and m.s_b[1] == pytest.approx(ramp.length)
    # reversing both routes turns the merge into a diverge at the same place
    rev = {
        "main": Route("main", Polyline(main.path.points[::-1]), "E", "W", "straight", True, 14.0),
        "ramp": Route("ramp", Polyline(ramp.path.points[::-1]), "E", "S", "left", False, 5.0),
    }
    (d,) = find_conflicts(rev, lane_width=3.5)
    assert d.kind == "diverge" and d.yielder is None
    assert d.point_a == pytest.approx(main.length - m.point_a, abs=0.25)
    assert d.s_a[0] == 0.0 and d.s_b[0] == 0.0


def test_lat_lon_from_utm_on_the_central_meridian():
    from isgmt_data.scenes.locations import _lat_lon

    # 50°N on zone 32's central meridian (9°E): northing 0.9996 · 5 540 847.04 m
    lat, lon = _lat_lon((500000.0, 0.9996 * 5540847.04), (0.0, 0.0))
    assert lat == pytest.approx(50.0, abs=1e-4) and lon == pytest.approx(9.0, abs=1e-6)
    lat, lon = get_scene("heckstrasse").lat_lon
    assert 50.5 < lat < 51.0 and 5.9 < lon < 6.4  # near Aachen
