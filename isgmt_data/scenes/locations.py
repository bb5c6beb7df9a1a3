"""Plausible road layouts of the inD and rounD locations, built from a few numbers each.

The surveyed lane maps of the levelX datasets are licensed and not available here, so
every layout below is *made up to be plausible*: lane widths, turn radii and ring radii
are typical German urban values, arm angles and lengths are chosen to fit the
background image, and none of them is claimed to match the real site. What is real is
the metadata (locationId, orthoPxToMeter, UTM origin, scene centre), read from the
ingest registry :mod:`isgmt_data.ingest.locations` (one source of truth).

Conventions: right-hand traffic. An arm is named by its compass direction from the
centre (``"W"`` is the arm that points west); a route ``"S-W"`` enters from the south
arm and leaves through the west arm. Turns are circular arcs tangent to the lanes.
Roundabouts are driven counter-clockwise (seen from above, y up).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

from isgmt_data.errors import InputError
from isgmt_data.scenes.conflicts import default_yielder, find_conflicts
from isgmt_data.scenes.geometry import Polyline, arc
from isgmt_data.scenes.scene import A_LAT_MAX, Conflict, Route, Scene

#: Lane width [m].
LANE_WIDTH: float = 3.5
#: Longest arm from the centre [m]: vehicles are tracked for several seconds before the
#: conflict zone, as in the recordings.
MAX_ARM: float = 60.0
#: Distance kept between a route's end and the border of the background image [m].
EDGE_MARGIN: float = 3.0
#: Speed limit assumed where the registry gives none (the rounD sites are urban) [m/s].
DEFAULT_SPEED_LIMIT: float = 50.0 / 3.6
#: Spacing of the vertices of turn arcs [m]; small enough that chord errors (< 1 mm)
#: stay far below the join tolerance of the conflict finder.
ARC_STEP: float = 0.2


# ---------------------------------------------------------------------------------------
# small geometry helpers


def _unit(deg: float) -> np.ndarray:
    r = math.radians(deg)
    return np.array([math.cos(r), math.sin(r)])


def _left(u: np.ndarray) -> np.ndarray:
    return np.array([-u[1], u[0]])


def _arc_pts(centre: np.ndarray, radius: float, a0: float, a1: float) -> np.ndarray:
    n = max(int(math.ceil(abs(a1 - a0) * radius / ARC_STEP)), 2) + 1
    return arc(centre, radius, a0, a1, n)


def _angle(v: np.ndarray) -> float:
    return math.atan2(v[1], v[0])


def _v_desired(r_min: float, limit: float) -> float:
    return float(min(limit, math.sqrt(A_LAT_MAX * r_min)))


def _arm_length(
    centre: np.ndarray, u: np.ndarray, box: tuple[float, float, float, float], offset: float
) -> float:
    """Longest arm along ``u`` from ``centre`` whose lanes stay ``EDGE_MARGIN`` inside ``box``."""
    xmin, xmax, ymin, ymax = box
    lim = MAX_ARM
    pad = EDGE_MARGIN + offset
    for k, (lo, hi) in enumerate(((xmin, xmax), (ymin, ymax))):
        if u[k] > 1e-9:
            lim = min(lim, (hi - pad - centre[k]) / u[k])
        elif u[k] < -1e-9:
            lim = min(lim, (lo + pad - centre[k]) / u[k])
    return float(lim)


def _fillet(
    p1: np.ndarray, d1: np.ndarray, p2: np.ndarray, d2: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Arc of ``radius`` tangent to line 1 (through p1, direction d1) then line 2.

    Returns the two tangent points, the arc points and the signed turn angle [rad]
    (positive = left).
    """
    # intersection X = p1 + t1·d1 = p2 - t2·d2
    m = np.column_stack([d1, d2])
    t1, _ = np.linalg.solve(m, p2 - p1)
    x = p1 + t1 * d1
    turn = math.atan2(d1[0] * d2[1] - d1[1] * d2[0], float(d1 @ d2))
    t = radius * math.tan(abs(turn) / 2)
    a, b = x - t * d1, x + t * d2
    side = _left(d1) if turn > 0 else -_left(d1)
    c = a + radius * side
    a0, a1 = _angle(a - c), _angle(b - c)
    if turn > 0:
        a1 = a0 + (a1 - a0) % (2 * math.pi)
    else:
        a1 = a0 - (a0 - a1) % (2 * math.pi)
    return a, b, _arc_pts(c, radius, a0, a1), turn


# ---------------------------------------------------------------------------------------
# location specifications


@dataclass(frozen=True)
class IntersectionSpec:
    """A T or 4-way intersection of straight roads meeting at the centre.

    Attributes
    ----------
    arms : mapping of str to float
        Arm name → direction from the centre [deg, counter-clockwise from +x].
    main : tuple of str
        The two arms of the main road (priority); the others yield.
    r_left, r_right : float
        Centre-line radius of left and right turns [m].
    """

    arms: Mapping[str, float]
    main: tuple[str, str]
    r_left: float = 9.0
    r_right: float = 6.5


@dataclass(frozen=True)
class RoundaboutSpec:
    """A single-lane roundabout.

    Attributes
    ----------
    arms : mapping of str to float
        Arm name → direction from the centre [deg].
    r_ring : float
        Ring centre-line radius [m].
    r_island, r_outer : float
        Radii of the central island and of the outer edge of the ring road [m].
    r_entry, r_exit : float
        Radii of the entry and exit arcs [m] (tangent to arm lane and ring).
    """

    arms: Mapping[str, float]
    r_ring: float = 20.0
    r_island: float = 15.6
    r_outer: float = 25.0
    r_entry: float = 12.0
    r_exit: float = 15.0


@dataclass(frozen=True)
class _Site:
    slug: str
    dataset: str
    image_size: tuple[int, int]
    spec: IntersectionSpec | RoundaboutSpec
    note: str


#: Every scene. Image sizes are chosen so the registry's centre lands on its pixel and
#: the arms fit; inD backgrounds are ~1000-1300 x 620-790 px.
_SITES: dict[str, _Site] = {
    s.slug: s
    for s in (
        _Site(
            "heckstrasse",
            "inD",
            (1100, 700),
            IntersectionSpec({"W": 180.0, "E": 0.0, "S": 270.0}, ("W", "E")),
            "main road west-east, the stem joins from the south",
        ),
        _Site(
            "neukoellner",
            "inD",
            (1300, 760),
            IntersectionSpec({"W": 185.0, "E": 5.0, "N": 100.0}, ("W", "E")),
            "main road west-east (tilted 5 deg), the stem joins from the north",
        ),
        _Site(
            "bendplatz",
            "inD",
            (1100, 700),
            IntersectionSpec({"E": 0.0, "N": 95.0, "W": 180.0, "S": 275.0}, ("W", "E")),
            "main road west-east, minor road north-south crossing at 95 deg",
        ),
        _Site(
            "frankenburg",
            "inD",
            (1000, 620),
            IntersectionSpec({"E": 10.0, "N": 90.0, "W": 190.0, "S": 270.0}, ("N", "S")),
            "main road north-south, minor road crossing at 80 deg",
        ),
        _Site(
            "neuweiler",
            "rounD",
            (1600, 926),
            RoundaboutSpec({"E": 0.0, "N": 90.0, "W": 180.0, "S": 270.0}),
            "four arms at right angles",
        ),
        _Site(
            "kackertstrasse",
            "rounD",
            (1560, 954),
            RoundaboutSpec(
                {"E": 10.0, "N": 100.0, "W": 190.0, "S": 280.0},
                r_ring=16.0,
                r_island=12.5,
                r_outer=19.5,
                r_entry=11.0,
                r_exit=13.0,
            ),
            "a smaller ring, arms rotated by 10 deg",
        ),
        _Site(
            "thiergarten",
            "rounD",
            (2026, 898),
            RoundaboutSpec(
                {"E": 15.0, "N": 100.0, "W": 195.0, "S": 285.0},
                r_ring=19.0,
                r_island=15.0,
                r_outer=23.0,
            ),
            "four arms, rotated by 15 deg (the north arm by 10 deg)",
        ),
    )
}


# ---------------------------------------------------------------------------------------
# builders


def _intersection_routes(
    spec: IntersectionSpec, centre: np.ndarray, box, w: float, limit: float
) -> dict[str, Route]:
    h = w / 2
    u = {a: _unit(d) for a, d in spec.arms.items()}
    length = {a: _arm_length(centre, u[a], box, h) for a in spec.arms}
    routes: dict[str, Route] = {}
    for a in spec.arms:
        for b in spec.arms:
            if a == b:
                continue
            # inbound lane of arm a: heading -u, on its right (= +left(u) side of the arm)
            d1, d2 = -u[a], u[b]
            p1 = centre + u[a] * length[a] + _left(u[a]) * h
            p2 = centre + u[b] * length[b] - _left(u[b]) * h
            cross = d1[0] * d2[1] - d1[1] * d2[0]
            if abs(cross) < 1e-9 and d1 @ d2 > 0:
                pts, turn, r_min = np.stack([p1, p2]), "straight", float("inf")
            else:
                r = spec.r_left if cross > 0 else spec.r_right
                ta, tb, arc_pts, ang = _fillet(p1, d1, p2, d2, r)
                if abs(math.degrees(ang)) < 30:
                    turn = "straight"
                else:
                    turn = "left" if ang > 0 else "right"
                pts, r_min = np.vstack([p1, arc_pts, p2]), r
            priority = a in spec.main
            routes[f"{a}-{b}"] = Route(
                f"{a}-{b}",
                Polyline(pts),
                a,
                b,
                turn,
                priority,
                _v_desired(r_min, limit),
                r_min,
                limit,
            )
    return routes


def _roundabout_routes(
    spec: RoundaboutSpec, centre: np.ndarray, box, w: float, limit: float
) -> tuple[dict[str, Route], dict[str, float]]:
    """Routes from every arm to every other arm, counter-clockwise round the ring.

    Returns the routes and, per route, the arc length where it joins the ring (the
    entering vehicle yields there).
    """
    h, rr = w / 2, spec.r_ring
    names = sorted(spec.arms, key=lambda a: spec.arms[a] % 360)
    geo = {}
    for a in names:
        u = _unit(spec.arms[a])
        n = _left(u)
        # entry arc: turns right (clockwise) off the inbound lane (+n side), externally
        # tangent to the ring: |centre_e - C| = r_ring + r_entry
        re, rx = spec.r_entry, spec.r_exit
        te = math.sqrt((rr + re) ** 2 - (h + re) ** 2)
        ce = centre + u * te + n * (h + re)
        a0 = _angle(-n)
        a1 = _angle(centre - ce)
        a1 = a0 - (a0 - a1) % (2 * math.pi)
        entry_arc = _arc_pts(ce, re, a0, a1)
        th_in = _angle(ce - centre)
        tx = math.sqrt((rr + rx) ** 2 - (h + rx) ** 2)
        cx = centre + u * tx - n * (h + rx)
        b0 = _angle(centre - cx)
        b1 = _angle(n)
        b1 = b0 - (b0 - b1) % (2 * math.pi)
        exit_arc = _arc_pts(cx, rx, b0, b1)
        th_out = _angle(cx - centre)
        length = _arm_length(centre, u, box, h)
        if length < max(te, tx) + 1.0:
            raise ValueError(f"arm {a} too short for its entry/exit arcs ({length:.1f} m)")
        p_in = centre + u * length + n * h
        p_out = centre + u * length - n * h
        geo[a] = (p_in, entry_arc, th_in, exit_arc, th_out, p_out)
    routes, ring_in = {}, {}
    k = len(names)
    for i, a in enumerate(names):
        p_in, entry_arc, th_in, _, _, _ = geo[a]
        for step in range(1, k):
            b = names[(i + step) % k]
            _, _, _, exit_arc, th_out, p_out = geo[b]
            t1 = th_in + (th_out - th_in) % (2 * math.pi)
            ring = _arc_pts(centre, rr, th_in, t1)
            pts = np.vstack([p_in, entry_arc, ring[1:-1], exit_arc, p_out])
            turn = "right" if step == 1 else ("left" if step == k - 1 else "straight")
            r_min = min(spec.r_entry, spec.r_exit, rr)
            name = f"{a}-{b}"
            path = Polyline(pts)
            routes[name] = Route(
                name, path, a, b, turn, False, _v_desired(r_min, limit), r_min, limit
            )
            ring_in[name] = float(path.project(entry_arc[-1])[0])
    return routes, ring_in


def _roundabout_yielder(ring_in: Mapping[str, float]) -> Callable[..., str | None]:
    """At a roundabout the vehicle that is entering yields to the one already circulating."""

    def yielder(kind: str, a: Route, b: Route, pa: float, pb: float) -> str | None:
        if kind == "diverge":
            return None
        # the entering one is at (or just before) its own ring entry point
        da, db = abs(pa - ring_in[a.name]), abs(pb - ring_in[b.name])
        return a.name if da < db else b.name

    return yielder


def _lat_lon(
    utm: tuple[float, float] | None, centre: Sequence[float]
) -> tuple[float, float] | None:
    """Latitude, longitude [deg] of the scene centre from UTM zone 32N (WGS84)."""
    if utm is None:
        return None
    e, n = utm[0] + centre[0] - 500000.0, utm[1] + centre[1]
    k0, a, f = 0.9996, 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    ep2 = e2 / (1 - e2)
    m = n / k0
    mu = m / (a * (1 - e2 / 4 - 3 * e2**2 / 64 - 5 * e2**3 / 256))
    e1 = (1 - math.sqrt(1 - e2)) / (1 + math.sqrt(1 - e2))
    phi1 = (
        mu
        + (3 * e1 / 2 - 27 * e1**3 / 32) * math.sin(2 * mu)
        + (21 * e1**2 / 16 - 55 * e1**4 / 32) * math.sin(4 * mu)
        + (151 * e1**3 / 96) * math.sin(6 * mu)
    )
    c1 = ep2 * math.cos(phi1) ** 2
    t1 = math.tan(phi1) ** 2
    n1 = a / math.sqrt(1 - e2 * math.sin(phi1) ** 2)
    r1 = a * (1 - e2) / (1 - e2 * math.sin(phi1) ** 2) ** 1.5
    d = e / (n1 * k0)
    lat = phi1 - (n1 * math.tan(phi1) / r1) * (
        d**2 / 2
        - (5 + 3 * t1 + 10 * c1 - 4 * c1**2 - 9 * ep2) * d**4 / 24
        + (61 + 90 * t1 + 298 * c1 + 45 * t1**2 - 252 * ep2 - 3 * c1**2) * d**6 / 720
    )
    lon = (
        d
        - (1 + 2 * t1 + c1) * d**3 / 6
        + (5 - 2 * c1 + 28 * t1 - 3 * c1**2 + 8 * ep2 + 24 * t1**2) * d**5 / 120
    ) / math.cos(phi1)
    return (round(math.degrees(lat), 6), round(9.0 + math.degrees(lon), 6))


def _build(site: _Site) -> Scene:
    from isgmt_data.ingest.locations import get_location

    loc = get_location(site.dataset, site.slug)
    scale = int(loc.background_scale)
    m_px = loc.ortho_px_to_meter * scale
    W, H = site.image_size
    box = (0.0, W * m_px, -H * m_px, 0.0)
    centre = np.asarray(loc.centre_xy, dtype=np.float64)
    limit = loc.speed_limit if loc.speed_limit is not None else DEFAULT_SPEED_LIMIT
    w = LANE_WIDTH
    ring = None
    if isinstance(site.spec, RoundaboutSpec):
        routes, ring_in = _roundabout_routes(site.spec, centre, box, w, limit)
        conflicts = find_conflicts(routes, w, _roundabout_yielder(ring_in))
        ring = (site.spec.r_island, site.spec.r_ring, site.spec.r_outer)
    else:
        routes = _intersection_routes(site.spec, centre, box, w, limit)
        conflicts = find_conflicts(routes, w, default_yielder)
    pts = np.vstack([r.path.points for r in routes.values()])
    pad = w / 2 + 5.0
    if ring is not None:
        pts = np.vstack([pts, centre - ring[2], centre + ring[2]])
    extent = (
        max(box[0], float(pts[:, 0].min()) - pad),
        min(box[1], float(pts[:, 0].max()) + pad),
        max(box[2], float(pts[:, 1].min()) - pad),
        min(box[3], float(pts[:, 1].max()) + pad),
    )
    desc = (
        f"{loc.name} ({site.dataset} location {loc.location_id}), {loc.shape}: {site.note}. "
        "Plausible made-up geometry (lane width 3.5 m, circular turns, right-hand traffic); "
        "only the metadata (ids, orthoPxToMeter, UTM origin, centre) is the real site's."
    )
    return Scene(
        name=site.slug,
        dataset=site.dataset,
        location_id=loc.location_id,
        kind=loc.shape,
        lane_width=w,
        speed_limit=float(limit),
        centre=(float(centre[0]), float(centre[1])),
        extent=extent,
        routes=dict(sorted(routes.items())),
        conflicts=conflicts,
        image_size=(W, H),
        ortho_px_to_meter=loc.ortho_px_to_meter,
        scale_down=scale,
        utm_origin=loc.utm_origin,
        lat_lon=_lat_lon(loc.utm_origin, centre),
        v_ref=max(r.v_desired for r in routes.values()),
        ring=ring,
        description=desc,
    )


@cache
def _scene(slug: str) -> Scene:
    return _build(_SITES[slug])


def list_scenes() -> list[str]:
    """Slugs of every scene, inD first then rounD, by locationId."""
    from isgmt_data.ingest.locations import get_location

    return sorted(
        _SITES,
        key=lambda s: (_SITES[s].dataset != "inD", get_location(_SITES[s].dataset, s).location_id),
    )


def get_scene(name: str | int, dataset: str | None = None) -> Scene:
    """The scene of a location, by slug, alias or id.

    Parameters
    ----------
    name : str or int
        ``"heckstrasse"``, ``"Heckstraße"``, ``"aseag"``, ``"Neuköllner Straße"``,
        ``"T-intersection #1"``, ``"roundabout-1"``, a dataset-prefixed id such as
        ``"inD:3"`` or ``"rounD:0"``, or a bare id when only one dataset has it.
    dataset : str, optional
        Restrict the lookup to one dataset (``"inD"``, ``"rounD"``, case-insensitive).

    Returns
    -------
    Scene
        Built once per process and cached (scenes are immutable).

    Raises
    ------
    InputError
        When no scene matches (the message lists the known scenes) or a bare id is
        ambiguous between datasets.
    """
    from isgmt_data.ingest.locations import get_location, normalize_dataset

    key: str | int = name
    if isinstance(name, str) and ":" in name:
        dataset, key = name.split(":", 1)
    if dataset is not None:
        dataset = normalize_dataset(dataset)
    hits = []
    for slug, site in _SITES.items():
        if dataset is not None and site.dataset != dataset:
            continue
        if get_location(site.dataset, slug).matches(key):
            hits.append(slug)
    if len(hits) == 1:
        return _scene(hits[0])
    known = ", ".join(
        f"{s} ({_SITES[s].dataset}:{get_location(_SITES[s].dataset, s).location_id})"
        for s in list_scenes()
    )
    if len(hits) > 1:
        raise InputError(
            f"scene {name!r} is ambiguous ({', '.join(hits)}); prefix the dataset, "
            f"e.g. 'inD:{key}'; known scenes: {known}"
        )
    raise InputError(f"unknown scene {name!r}; known scenes: {known}")


__all__ = [
    "Conflict",
    "Route",
    "Scene",
    "get_scene",
    "list_scenes",
    "IntersectionSpec",
    "RoundaboutSpec",
    "LANE_WIDTH",
]
