"""Scene types: routes through a location, their conflict zones, and the scene itself.

A :class:`Scene` is the one description of a location's road layout that the synthetic
generator, the IRL and the simulator share. Coordinates are the location's local frame
of the levelX datasets [m] (x right, y up, origin near the top-left of the background
image, so y is mostly negative); arc lengths are in metres along a route's lane centre
line; headings in radians, counter-clockwise from +x.

Conflict zones are *computed* from the route geometry (:func:`find_conflicts`), never
typed by hand, so they stay consistent when a layout changes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np

from isgmt_data.scenes.geometry import PathTable, Polyline

Turn = Literal["straight", "left", "right", "ring"]
ConflictKind = Literal["cross", "merge", "diverge"]

#: Largest lateral acceleration drivers accept in a turn [m/s²]; sets turning speeds.
A_LAT_MAX: float = 3.0
#: Sampling step used to find conflict zones [m].
CONFLICT_DS: float = 0.25
#: Two centre lines closer than this are "joined" (same lane) [m].
JOIN_TOL: float = 0.02
#: Offset below which a sample counts as exactly on the other lane, for placing the
#: joining / splitting point [m] (well above the < 1 mm chord error of the arcs).
POINT_TOL: float = 0.003
#: Heading difference above which a conflict is a crossing, not a merge / diverge [rad].
CROSS_ANGLE: float = np.deg2rad(20.0)


@dataclass(frozen=True)
class Route:
    """One way through the scene: a lane centre line from an entry arm to an exit arm.

    Attributes
    ----------
    name : str
        ``"<entry>-<exit>"``, e.g. ``"W-E"`` or ``"S-W"`` (arm names are compass letters).
    path : Polyline
        Lane centre line [m] from the scene's entry boundary to its exit boundary.
    entry, exit : str
        Arm names.
    turn : {"straight", "left", "right", "ring"}
        Manoeuvre. At a roundabout, the first exit counter-clockwise is ``"right"``, the
        second ``"straight"``, the third ``"left"``; ``"ring"`` marks a route that leaves
        where it entered (a U-turn around the island; not built by default).
    priority : bool
        True on the main road (or, at a roundabout, never: every route enters from a
        yielding approach; who yields at each conflict is in :attr:`Conflict.yielder`).
    v_desired : float
        Typical free speed on the route [m/s]: ``min(speed_limit, sqrt(A_LAT_MAX · R_min))``
        with ``R_min`` the tightest turn radius on the route.
    r_min : float
        Tightest turn radius on the route [m] (``inf`` for a straight route).
    v_free : float
        Free speed on the straight parts [m/s] (the speed limit; ``inf`` if unknown).
    """

    name: str
    path: Polyline
    entry: str
    exit: str
    turn: Turn
    priority: bool
    v_desired: float
    r_min: float = float("inf")
    v_free: float = float("inf")

    @property
    def length(self) -> float:
        """Arc length of the route [m]."""
        return self.path.length

    @cached_property
    def _kappa_grid(self) -> tuple[np.ndarray, np.ndarray]:
        # curvature from chord headings 0.5 m apart: smooth enough for polyline arcs
        ds = 0.5
        s = np.arange(0.0, self.length + ds, ds)
        xy = self.path.position(s)
        d = np.diff(xy, axis=0)
        yaw = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        kappa = np.zeros_like(s)
        kappa[1:-1] = np.diff(yaw) / np.maximum(np.hypot(*d[1:].T), 1e-9)
        return s, kappa

    def curvature(self, s: np.ndarray | float) -> np.ndarray:
        """Signed curvature [1/m] at arc lengths ``s`` [m] (positive = turning left)."""
        grid, kappa = self._kappa_grid
        return np.interp(np.asarray(s, dtype=np.float64), grid, kappa)

    def max_speed(self, s: np.ndarray | float, a_lat: float = A_LAT_MAX) -> np.ndarray:
        """Curvature speed cap ``min(v_free, sqrt(a_lat / |κ(s)|))`` [m/s] at arc lengths ``s``.

        Lets a driver model run at the free speed on the arms and slow down only in the
        turn; its minimum over the route is :attr:`v_desired`.
        """
        k = np.abs(self.curvature(s))
        with np.errstate(divide="ignore"):
            v = np.sqrt(a_lat / k)
        return np.minimum(v, self.v_free)


@dataclass(frozen=True)
class Conflict:
    """A zone where two routes come closer than one lane width.

    Attributes
    ----------
    route_a, route_b : str
        Route names.
    kind : {"cross", "merge", "diverge"}
        ``"cross"``: the centre lines cross (or pass closer than a lane width) at an
        angle; ``"merge"``: the routes join and then share a lane; ``"diverge"``: they
        share a lane and then split.
    s_a, s_b : tuple of float
        Arc-length interval [m] on each route where the centre lines are closer than one
        lane width (for a shared segment that both joins and splits, the merge and the
        diverge each take their half of it).
    point_a, point_b : float
        Arc length [m] on each route of the crossing point / closest approach (cross),
        of the joining point (merge), or of the splitting point (diverge).
    yielder : str or None
        Name of the route that must give way, or None (diverge, or equal rank).
    """

    route_a: str
    route_b: str
    kind: ConflictKind
    s_a: tuple[float, float]
    s_b: tuple[float, float]
    point_a: float
    point_b: float
    yielder: str | None = None

    def swapped(self) -> Conflict:
        """The same conflict seen from ``route_b`` (a and b exchanged)."""
        return Conflict(
            self.route_b,
            self.route_a,
            self.kind,
            self.s_b,
            self.s_a,
            self.point_b,
            self.point_a,
            self.yielder,
        )

    def involves(self, route: str) -> bool:
        """Whether ``route`` is one of the two routes."""
        return route in (self.route_a, self.route_b)


@dataclass(frozen=True)
class Scene:
    """A location's road layout in its local frame, with the recording metadata.

    Attributes
    ----------
    name : str
        Slug, e.g. ``"heckstrasse"``.
    dataset : {"inD", "rounD"}
    location_id : int
        ``locationId`` of the dataset's recordingMeta.
    kind : str
        Road layout, a shape of :mod:`isgmt_data.shapes` (``"t-intersection"``,
        ``"roundabout"``, ``"4-way"``): the ingest registry's ``Location.shape``.
    lane_width : float
        Lane width [m].
    speed_limit : float
        [m/s].
    centre : tuple of float
        Scene centre (x, y) [m].
    extent : tuple of float
        (xmin, xmax, ymin, ymax) [m]: bounding box of all lanes, padded by 5 m and
        clipped to the background image.
    routes : dict of str to Route
    conflicts : tuple of Conflict
        Every conflict between two routes, each unordered pair listed once.
    image_size : tuple of int
        (W, H) [px] of the background image at the dataset's scale-down.
    ortho_px_to_meter : float
        [m/px] of the full-size ortho image.
    scale_down : int
        Background scale-down factor (12 inD, 10 rounD).
    utm_origin : tuple of float
        (x, y) UTM-32 [m] added to local coordinates.
    lat_lon : tuple of float
        Rough site position (lat, lon) [deg].
    v_ref : float
        The scenario's top desired speed [m/s] (``behaviour.RewardParams.v_ref``).
    ring : tuple of float or None
        Roundabouts: (inner island radius, ring centre-line radius, outer radius) [m].
    description : str
        How the layout was made (plausible, not surveyed) and which route is which.
    """

    name: str
    dataset: str
    location_id: int
    kind: str
    lane_width: float
    speed_limit: float
    centre: tuple[float, float]
    extent: tuple[float, float, float, float]
    routes: Mapping[str, Route]
    conflicts: tuple[Conflict, ...]
    image_size: tuple[int, int]
    ortho_px_to_meter: float
    scale_down: int
    utm_origin: tuple[float, float]
    lat_lon: tuple[float, float]
    v_ref: float
    ring: tuple[float, float, float] | None = None
    description: str = field(default="", repr=False)

    @property
    def m_per_px(self) -> float:
        """Size of one background pixel [m]."""
        return self.ortho_px_to_meter * self.scale_down

    def route_names(self) -> list[str]:
        """Sorted route names."""
        return sorted(self.routes)

    def path_table(self, ds: float = 0.25) -> tuple[PathTable, list[str]]:
        """All routes resampled every ``ds`` metres, in :meth:`route_names` order.

        Returns
        -------
        table : PathTable
            Row ``i`` is the route ``names[i]``.
        names : list of str
        """
        names = self.route_names()
        return PathTable.from_polylines([self.routes[n].path for n in names], ds=ds), names

    def conflicts_of(self, route: str) -> list[Conflict]:
        """Conflicts involving ``route``, oriented so that ``route_a == route``.

        Sorted by ``point_a`` (the order the vehicle meets them).
        """
        if route not in self.routes:
            from isgmt_data.errors import InputError

            raise InputError(
                f"scene {self.name!r} has no route {route!r}; routes: {', '.join(self.route_names())}"
            )
        out = [
            c if c.route_a == route else c.swapped() for c in self.conflicts if c.involves(route)
        ]
        return sorted(out, key=lambda c: c.point_a)

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """Background pixel coordinates of local points (levelX mapping).

        Parameters
        ----------
        xy : array-like of shape (..., 2)
            Local points [m].

        Returns
        -------
        ndarray of shape (..., 2)
            ``(x / ortho, -y / ortho) / scale_down`` [px], column then row.
        """
        xy = np.asarray(xy, dtype=np.float64)
        return np.stack([xy[..., 0], -xy[..., 1]], axis=-1) / self.m_per_px

    def from_pixels(self, px: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`to_pixels`: local points [m] of pixel coordinates ``(..., 2)``."""
        px = np.asarray(px, dtype=np.float64) * self.m_per_px
        return np.stack([px[..., 0], -px[..., 1]], axis=-1)


# ---------------------------------------------------------------------------------------
# conflict detection


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive index ranges of the True runs of a 1-d boolean mask."""
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _wrap(a: np.ndarray | float) -> np.ndarray | float:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True)
class _Side:
    s: np.ndarray  # sample arc lengths on this route
    d: np.ndarray  # distance of each sample to the other route
    foot: np.ndarray  # arc length of the nearest point on the other route


def _side(p: Polyline, q: Polyline, ds: float) -> _Side:
    """Distance from samples of ``p`` to ``q`` and the arc length of their feet on ``q``.

    ``q`` is resampled every ``ds / 2`` metres (chord error < 1 mm at the radii used);
    a k-d tree finds each sample's nearest resampled vertex and the exact foot is then
    taken on the two segments beside it, so the cost is O(n log n), not O(n · m).
    """
    from scipy.spatial import cKDTree

    s = np.linspace(0.0, p.length, max(int(np.ceil(p.length / ds)), 1) + 1)
    xy = p.position(s)
    nq = max(int(np.ceil(q.length / (ds / 2))), 1) + 1
    sq = np.linspace(0.0, q.length, nq)
    vq = q.position(sq)
    _, k = cKDTree(vq).query(xy)
    best_d = np.full(len(s), np.inf)
    best_f = np.zeros(len(s))
    for lo in (k - 1, k):  # the segments [k-1, k] and [k, k+1]
        i = np.clip(lo, 0, nq - 2)
        a, b = vq[i], vq[i + 1]
        d = b - a
        len2 = np.einsum("ij,ij->i", d, d)
        t = np.clip(np.einsum("ij,ij->i", xy - a, d) / len2, 0.0, 1.0)
        dist = np.linalg.norm(a + t[:, None] * d - xy, axis=1)
        better = dist < best_d
        best_d = np.where(better, dist, best_d)
        best_f = np.where(better, sq[i] + t * (sq[i + 1] - sq[i]), best_f)
    return _Side(s, best_d, best_f)


def _pair_conflicts(
    a: Route, b: Route, lane_width: float, ds: float
) -> list[tuple[str, tuple[float, float], tuple[float, float], float, float]]:
    """Conflict zones of one ordered pair: ``(kind, s_a, s_b, point_a, point_b)`` each."""
    # adjacent parallel lanes are exactly one lane width apart: they must not count
    thr = lane_width - 1e-6
    sa, sb = _side(a.path, b.path, ds), _side(b.path, a.path, ds)
    runs_b = _runs(sb.d < thr)
    out = []
    for i0, i1 in _runs(sa.d < thr):
        k = i0 + int(np.argmin(sa.d[i0 : i1 + 1]))
        # the b-run holding the foot of a's closest point is the same zone seen from b
        fb = sa.foot[k]
        cand = [r for r in runs_b if sb.s[r[0]] - ds <= fb <= sb.s[r[1]] + ds]
        if not cand:
            continue
        j0, j1 = cand[0]
        seg_a = (float(sa.s[i0]), float(sa.s[i1]))
        seg_b = (float(sb.s[j0]), float(sb.s[j1]))
        dh = abs(_wrap(a.path.heading(sa.s[k]) - b.path.heading(fb)))
        if dh > CROSS_ANGLE:
            pa = _refine_crossing(a.path, b.path, float(sa.s[k]), fb)
            out.append(("cross", seg_a, seg_b, pa[0], pa[1]))
            continue
        ja = np.flatnonzero(sa.d[i0 : i1 + 1] < JOIN_TOL) + i0
        jb = np.flatnonzero(sb.d[j0 : j1 + 1] < JOIN_TOL) + j0
        if len(ja) == 0 or len(jb) == 0:
            # close and parallel but never in the same lane: a near miss of two lanes
            out.append(("cross", seg_a, seg_b, float(sa.s[k]), float(fb)))
            continue
        # the joining / splitting point: where the offset falls below POINT_TOL (tangent
        # arcs leave a lane quadratically, so JOIN_TOL alone would place it ~0.5 m early)
        # on b, take the feet of a's points, so both name the same place on the ground
        (join_a, split_a), (join_b, split_b) = _ends(sa, ja, i0, i1)
        joins = ja[0] > i0 or jb[0] > j0  # apart before the shared stretch
        splits = ja[-1] < i1 or jb[-1] < j1  # apart after it
        if joins and splits:
            mid_a, mid_b = 0.5 * (join_a + split_a), 0.5 * (join_b + split_b)
            out.append(("merge", (seg_a[0], mid_a), (seg_b[0], mid_b), join_a, join_b))
            out.append(("diverge", (mid_a, seg_a[1]), (mid_b, seg_b[1]), split_a, split_b))
        elif joins:
            out.append(("merge", seg_a, seg_b, join_a, join_b))
        elif splits:
            out.append(("diverge", seg_a, seg_b, split_a, split_b))
        # neither: the same lane throughout, i.e. a duplicate route: nothing to resolve
    return out


def _ends(side: _Side, joined: np.ndarray, lo: int, hi: int):
    """(first, last) arc length of the shared stretch on this route and their feet on the other."""
    tight = np.flatnonzero(side.d[lo : hi + 1] < POINT_TOL) + lo
    idx = tight if len(tight) else joined
    k0, k1 = idx[0], idx[-1]
    return (float(side.s[k0]), float(side.s[k1])), (float(side.foot[k0]), float(side.foot[k1]))


def _refine_crossing(p: Polyline, q: Polyline, sp: float, sq: float) -> tuple[float, float]:
    """Arc lengths of the exact closest approach near (sp, sq): a few alternating projections."""
    for _ in range(4):
        sq = float(q.project(p.position(sp))[0])
        sp = float(p.project(q.position(sq))[0])
    return sp, sq


def find_conflicts(
    routes: Mapping[str, Route],
    lane_width: float,
    yielder=None,
    ds: float = CONFLICT_DS,
) -> tuple[Conflict, ...]:
    """Every conflict zone between pairs of routes, computed from their centre lines.

    Parameters
    ----------
    routes : mapping of str to Route
    lane_width : float
        Two centre lines closer than this [m] conflict.
    yielder : callable, optional
        ``yielder(kind, route_a, route_b, point_a, point_b) -> str | None`` deciding who
        gives way; default :func:`default_yielder`.
    ds : float
        Sampling step along each route [m].

    Returns
    -------
    tuple of Conflict
        Each unordered pair once (``route_a < route_b``), ordered by route names then
        ``point_a``.
    """
    yielder = yielder or default_yielder
    names = sorted(routes)
    out: list[Conflict] = []
    for i, na in enumerate(names):
        for nb in names[i + 1 :]:
            a, b = routes[na], routes[nb]
            for kind, s_a, s_b, pa, pb in _pair_conflicts(a, b, lane_width, ds):
                out.append(Conflict(na, nb, kind, s_a, s_b, pa, pb, yielder(kind, a, b, pa, pb)))
    return tuple(out)


def default_yielder(kind: str, a: Route, b: Route, point_a: float, point_b: float) -> str | None:
    """Right of way at an intersection: the main road first, then straight before turning.

    A diverge needs no yielding. Otherwise a non-priority route yields to a priority one;
    between equal ranks a left turn yields to oncoming traffic (straight or right).
    """
    if kind == "diverge":
        return None
    if a.priority != b.priority:
        return b.name if a.priority else a.name
    rank = {"straight": 0, "right": 1, "left": 2, "ring": 3}
    if rank[a.turn] == rank[b.turn]:
        return None
    return a.name if rank[a.turn] > rank[b.turn] else b.name
