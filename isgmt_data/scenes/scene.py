"""Scene types: routes through a location, their conflict zones, and the scene itself.

A :class:`Scene` is the one description of a location's road layout that the synthetic
generator, the IRL and the simulator share. Coordinates are the location's local frame
of the levelX datasets [m] (x right, y up, origin near the top-left of the background
image, so y is mostly negative); arc lengths are in metres along a route's lane centre
line; headings in radians, counter-clockwise from +x.

Conflict zones are *computed* from the route geometry
(:func:`isgmt_data.scenes.conflicts.find_conflicts`), never typed by hand, so they stay
consistent when a layout changes.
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
