"""Path geometry: polylines parametrised by arc length, the one path table, the one projection.

- :class:`Polyline`: one path (a route's lane centre line), exact lookups.
- :class:`PathTable`: many paths resampled on a common arc-length grid, padded into one
  array: the path type of the simulator (route centre lines), the synthetic generator
  (the same) and the IRL (each recorded track as its own path, :meth:`PathTable.from_flat`).
- :func:`project_to_polylines`: nearest point of points on polylines, batched; every
  projection (:meth:`Polyline.project`, :meth:`PathTable.project`, the conflicts of
  :mod:`isgmt_data.scenes.conflicts`) is this function.

Coordinates are the location's local frame of the levelX datasets [m] (x right, y up);
headings are in radians, counter-clockwise from +x. Everything is vectorised: a lookup
takes arrays of arc lengths (and path indices) of any shape.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np


def _as_points(points: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise ValueError(f"a polyline needs an (n >= 2, 2) array of points, got shape {pts.shape}")
    keep = np.r_[True, np.any(np.diff(pts, axis=0) != 0, axis=1)]
    pts = pts[keep]
    if len(pts) < 2:
        raise ValueError("a polyline needs at least two distinct points")
    return pts


@dataclass(frozen=True)
class Polyline:
    """A path through the scene: points joined by straight segments.

    Attributes
    ----------
    points : ndarray of shape (n, 2)
        Vertices [m].
    s : ndarray of shape (n,)
        Arc length at each vertex [m], ``s[0] == 0``.
    """

    points: np.ndarray
    s: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        pts = _as_points(self.points)
        object.__setattr__(self, "points", pts)
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        object.__setattr__(self, "s", np.r_[0.0, np.cumsum(seg)])

    @property
    def length(self) -> float:
        """Total arc length [m]."""
        return float(self.s[-1])

    def position(self, s: np.ndarray | float) -> np.ndarray:
        """Points at arc lengths ``s`` [m] (clipped to the path), shape ``s.shape + (2,)``."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        x = np.interp(s, self.s, self.points[:, 0])
        y = np.interp(s, self.s, self.points[:, 1])
        return np.stack([x, y], axis=-1)

    def heading(self, s: np.ndarray | float) -> np.ndarray:
        """Heading [rad] of the segment containing each arc length ``s`` [m]."""
        d = np.diff(self.points, axis=0)
        seg_heading = np.arctan2(d[:, 1], d[:, 0])
        idx = np.searchsorted(self.s, np.asarray(s, dtype=np.float64), side="right") - 1
        return seg_heading[np.clip(idx, 0, len(seg_heading) - 1)]

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest arc length and signed lateral offset (left positive) of points ``xy``.

        Parameters
        ----------
        xy : ndarray of shape (..., 2)
            Points [m].

        Returns
        -------
        s : ndarray of shape (...)
            Arc length of the nearest point on the path [m].
        offset : ndarray of shape (...)
            Signed distance to the path [m], positive to the left of the direction of travel.

        See Also
        --------
        project_to_polylines : the projection itself (every segment is tried).
        """
        xy = np.asarray(xy, dtype=np.float64)
        s, offset, _ = project_to_polylines(xy.reshape(1, -1, 2), self.points[None], self.s[None])
        return s.reshape(xy.shape[:-1]), offset.reshape(xy.shape[:-1])

    def resample(self, ds: float) -> np.ndarray:
        """Points every ``ds`` metres along the path (the last point included)."""
        n = max(int(np.ceil(self.length / ds)), 1)
        return self.position(np.linspace(0.0, self.length, n + 1))


def arc(
    centre: Sequence[float], radius: float, start_rad: float, end_rad: float, n: int = 32
) -> np.ndarray:
    """Points on a circular arc [m] from angle ``start_rad`` to ``end_rad`` (sign = direction)."""
    ang = np.linspace(start_rad, end_rad, n)
    return np.stack([centre[0] + radius * np.cos(ang), centre[1] + radius * np.sin(ang)], axis=1)



#: Above this many (point, segment) pairs on one polyline, candidate segments come from a
#: k-d tree of its vertices instead of the compiled pass over all segments.
_BRUTE_FORCE_MAX = 20_000


def _evaluate(pts, a, d, divisor, usable, candidates):
    """Exact nearest point on candidate segments (arrays of (b, p) indices, in index order).

    Returns ``(dist2, seg, t, d_seg, rel)``; of equally near candidates the first is kept.
    """
    bi = np.arange(a.shape[0])[:, None]
    best = None
    for seg in candidates:
        a_s = a[bi, seg]
        d_s = d[bi, seg]
        rel = pts - a_s
        t = np.clip(np.einsum("bpk,bpk->bp", rel, d_s) / divisor[bi, seg], 0.0, 1.0)
        dist2 = np.sum((pts - (a_s + t[..., None] * d_s)) ** 2, axis=-1)
        dist2 = np.where(usable[bi, seg], dist2, np.inf)
        cand = (dist2, seg, t, d_s, rel)
        if best is None:
            best = cand
        else:
            take = dist2 < best[0]
            best = tuple(np.where(take[..., None] if x.ndim == 3 else take, y, x) for x, y in zip(best, cand, strict=True))
    return best


def _nearest_by_tree(pts, vertices, a, d, divisor, usable, len2):
    """:func:`_evaluate` on the segments that can be nearest, found with a k-d tree (one polyline).

    The segments beside the nearest vertex give an upper bound ``u`` on the distance; a
    nearer segment has an end within ``u`` plus half the longest segment, so exactly the
    segments beside the vertices in that ball are compared (few on a finely sampled path).
    """
    from scipy.spatial import cKDTree

    n_v = int(np.flatnonzero(usable[0]).max(initial=-1)) + 2  # real vertices
    n_seg = a.shape[1]
    tree = cKDTree(vertices[0, :n_v])
    _, near = tree.query(pts[0])
    first = _evaluate(pts, a, d, divisor, usable, [np.maximum(near - 1, 0)[None], np.minimum(near, n_seg - 1)[None]])
    half = 0.5 * np.sqrt(len2[0][usable[0]].max(initial=0.0))
    radius = np.sqrt(np.where(np.isinf(first[0][0]), 0.0, first[0][0])) + half + 1e-9
    balls = tree.query_ball_point(pts[0], radius)
    counts = np.array([len(x) for x in balls])
    owner = np.repeat(np.arange(len(balls)), counts)
    verts = np.concatenate([np.asarray(x, dtype=np.int64) for x in balls])
    # every (point, segment) pair beside a vertex in the ball, each pair once
    segs = np.concatenate([np.maximum(verts - 1, 0), np.minimum(verts, n_seg - 1)])
    owner = np.concatenate([owner, owner])
    pair = np.unique(owner * n_seg + segs)
    owner, segs = pair // n_seg, pair % n_seg
    found = _evaluate(pts[:, owner], a, d, divisor, usable, [segs[None]])
    # per point the nearest pair, the lowest segment on ties (pairs are sorted by segment)
    order = np.lexsort((found[0][0], owner))
    pick = order[np.r_[True, owner[order][1:] != owner[order][:-1]]]
    best = tuple(x.copy() for x in first)
    for x, y in zip(best, found, strict=True):
        x[:, owner[pick]] = y[:, pick]
    return best


def project_to_polylines(
    points: np.ndarray,
    vertices: np.ndarray,
    arcs: np.ndarray,
    n_vertices: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest point on polyline ``b`` of each point ``points[b, p]``: the one projection.

    Every projection onto a path in isgmt is this function: :meth:`Polyline.project`,
    :meth:`PathTable.project` and the distance profiles of the conflict zones
    (:mod:`isgmt_data.scenes.conflicts`).

    Parameters
    ----------
    points : ndarray of shape (b, p, 2)
        Query points [m], ``p`` per polyline.
    vertices : ndarray of shape (b, m, 2)
        Vertices of ``b`` polylines [m] (m >= 2); rows may be padded past
        ``n_vertices[b]``.
    arcs : ndarray of shape (b, m)
        Arc length at each vertex [m], non-decreasing along a row.
    n_vertices : ndarray of shape (b,), int, optional
        Real vertices of each polyline; default ``m``.

    Returns
    -------
    s : ndarray of shape (b, p)
        Arc length of the nearest point [m], interpolated between the arc lengths of its
        segment's ends (so the path's ``position(s)`` is the nearest point).
    offset : ndarray of shape (b, p)
        Signed distance [m], positive to the left of the direction of travel (a point on
        the straight extension of a segment counts as left).
    heading : ndarray of shape (b, p)
        Heading of the nearest segment [rad].

    Notes
    -----
    Every real segment is considered, so the answer is exact for any polyline, also where a
    path comes back near itself or has long straight segments. Segments of zero length
    and the padding are skipped; of two equally near segments the earlier one is taken.
    A polyline without a segment of non-zero length projects every point onto its first
    vertex (``s`` = its arc, heading 0).
    """
    pts = np.asarray(points, dtype=np.float64)
    vertices = np.asarray(vertices, dtype=np.float64)
    arcs = np.asarray(arcs, dtype=np.float64)
    b, m = vertices.shape[:2]
    p = pts.shape[1]
    if not (b == 1 and p * (m - 1) > _BRUTE_FORCE_MAX):
        # numba is imported on first use only
        from isgmt_data.scenes._projection_kernel import project_kernel

        # one compiled pass over the segments of each point's polyline
        n_real = np.full(b, m, np.int64) if n_vertices is None else np.asarray(n_vertices, np.int64).reshape(b)
        s, offset, dx, dy = project_kernel(np.ascontiguousarray(pts), np.ascontiguousarray(vertices),
                                           np.ascontiguousarray(arcs), n_real)
        return s, offset, np.arctan2(dy, dx)
    # one long polyline and many points: candidate segments from a k-d tree
    a = vertices[:, :-1]  # segment starts (b, m - 1, 2)
    d = vertices[:, 1:] - a
    len2 = np.einsum("bmk,bmk->bm", d, d)
    usable = len2 > 0.0
    if n_vertices is not None:
        usable &= np.arange(m - 1)[None, :] < np.asarray(n_vertices)[:, None] - 1
    divisor = np.where(usable, len2, 1.0)
    dist2, seg, t, d_s, rel = _nearest_by_tree(pts, vertices, a, d, divisor, usable, len2)
    bi = np.arange(b)[:, None]
    # a polyline without any usable segment (a single point): its first vertex
    dist2 = np.where(np.isinf(dist2), np.sum(rel**2, axis=-1), dist2)
    dist = np.sqrt(dist2)
    s = arcs[bi, seg] + t * (arcs[bi, seg + 1] - arcs[bi, seg])
    cross = d_s[..., 0] * rel[..., 1] - d_s[..., 1] * rel[..., 0]
    offset = np.where(cross < 0.0, -dist, dist)
    heading = np.arctan2(d_s[..., 1], d_s[..., 0])
    return s, offset, heading


@dataclass(frozen=True)
class PathTable:
    """Many paths resampled every ``ds`` metres into one padded array, for batched geometry.

    Point ``k`` of path ``i`` sits at arc length ``min(k·ds, lengths[i])``: the last real
    point is the path's end, the last real segment is shorter than ``ds``, and the rows of
    shorter paths repeat their last point up to the common width
    ``ceil(max(lengths) / ds) + 2``. Lookups take integer path indices and arc lengths of
    the same shape (e.g. ``(n_worlds, n_vehicles)``) and cost O(1) per element, so no
    caller loops over vehicles. The simulator's compiled kernels read :attr:`xy`,
    :attr:`yaw` and :attr:`lengths` directly.

    Attributes
    ----------
    ds : float
        Grid spacing [m].
    xy : ndarray of shape (n_paths, n_grid, 2)
        Resampled points [m]; rows of short paths are padded with their last point.
    yaw : ndarray of shape (n_paths, n_grid)
        Heading at each grid point [rad]: of the chord to the next point, and from the
        last whole step on that of the path's own last segment.
    lengths : ndarray of shape (n_paths,)
        Arc length of each path [m] (that of the original polyline).
    """

    ds: float
    xy: np.ndarray
    yaw: np.ndarray
    lengths: np.ndarray

    @classmethod
    def from_polylines(cls, paths: Sequence[Polyline | np.ndarray], ds: float = 0.25) -> PathTable:
        """Resample ``paths`` (Polylines, or ``(m_i, 2)`` arrays of points [m]) every ``ds`` metres."""
        if len(paths) == 0:
            raise ValueError("PathTable needs at least one path")
        paths = [p if isinstance(p, Polyline) else Polyline(p) for p in paths]
        lengths = np.array([p.length for p in paths])
        n_grid = int(np.ceil(lengths.max() / ds)) + 2
        grid = np.arange(n_grid) * ds
        xy = np.stack([p.position(grid) for p in paths])
        d = np.diff(xy, axis=1)
        yaw = np.arctan2(d[..., 1], d[..., 0])
        # grid points past the end of a path repeat the last point: keep the final heading
        for i, p in enumerate(paths):
            last = min(int(p.length // ds), n_grid - 2)
            yaw[i, last:] = p.heading(p.length)
        yaw = np.concatenate([yaw, yaw[:, -1:]], axis=1)
        return cls(ds=float(ds), xy=xy, yaw=yaw, lengths=lengths)

    @classmethod
    def from_flat(cls, pts: np.ndarray, sizes: np.ndarray, ds: float = 1.0) -> PathTable:
        """Resample paths given as consecutive points every ``ds`` metres.

        Parameters
        ----------
        pts : ndarray of shape (n_points, 2)
            Points of all paths, path after path [m] (e.g. recorded tracks; repeated
            points, a standing vehicle, are allowed).
        sizes : ndarray of shape (n_paths,), int
            Number of points of each path (each >= 1).
        ds : float
            Spacing [m].

        Notes
        -----
        One vectorised interpolation over all paths (no loop over paths): the arc lengths
        of path ``i`` are shifted by ``i · (max length + 1)`` so that one ``np.interp``
        over the concatenation serves every path.
        """
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        sizes = np.asarray(sizes, dtype=np.int64)
        if len(sizes) == 0 or np.any(sizes < 1) or sizes.sum() != len(pts):
            raise ValueError("sizes must be >= 1 and sum to the number of points")
        n_paths = len(sizes)
        owner = np.repeat(np.arange(n_paths), sizes)
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        seg[owner[1:] != owner[:-1]] = 0.0  # no segment across two paths
        arc = np.r_[0.0, np.cumsum(seg)]
        start = np.r_[0, np.cumsum(sizes)[:-1]]
        end = start + sizes - 1
        arc -= np.repeat(arc[start], sizes)
        lengths = arc[end]
        n_grid = int(np.ceil(lengths.max() / ds)) + 2
        q = np.minimum(np.arange(n_grid)[None, :] * ds, lengths[:, None])  # (n_paths, n_grid)
        # a tiny increasing shift keeps np.interp well defined where a path repeats a
        # point (a standing vehicle)
        eps = 1e-9 * np.arange(len(pts))
        big = float(lengths.max()) + 1.0
        gx = arc + owner * big + eps
        gq = (q + np.arange(n_paths)[:, None] * big).reshape(-1)
        x = np.interp(gq, gx, pts[:, 0]).reshape(q.shape)
        y = np.interp(gq, gx, pts[:, 1]).reshape(q.shape)
        xy = np.stack([x, y], axis=-1)
        # headings as in from_polylines: chords, then the heading of the last segment of
        # non-zero length (0 for a path that never moves)
        d = np.diff(xy, axis=1)
        yaw = np.arctan2(d[..., 1], d[..., 0])
        moved = np.maximum.accumulate(np.where(seg > 0.0, np.arange(len(seg)), -1)) if len(seg) else np.zeros(0, int)
        last_seg = moved[np.maximum(end - 1, 0)] if len(seg) else np.full(n_paths, -1)
        last_seg = np.where((sizes > 1) & (last_seg >= start), last_seg, -1)
        dl = pts[np.maximum(last_seg, 0) + 1] - pts[np.maximum(last_seg, 0)]
        final = np.where(last_seg >= 0, np.arctan2(dl[:, 1], dl[:, 0]), 0.0)
        last = np.minimum(np.floor(lengths / ds).astype(np.int64), n_grid - 2)
        past = np.arange(n_grid - 1)[None, :] >= last[:, None]
        yaw = np.where(past, final[:, None], yaw)
        yaw = np.concatenate([yaw, yaw[:, -1:]], axis=1)
        return cls(ds=float(ds), xy=xy, yaw=yaw, lengths=lengths)

    @property
    def n_paths(self) -> int:
        """Number of paths."""
        return len(self.lengths)

    @property
    def n_points(self) -> np.ndarray:
        """Number of real points of each path (up to its end), shape ``(n_paths,)``, int64."""
        n = np.ceil(self.lengths / self.ds).astype(np.int64) + 1
        return np.clip(n, 2, self.xy.shape[1])

    def arcs(self) -> np.ndarray:
        """Arc length [m] of every grid point, shape ``(n_paths, n_grid)``."""
        return np.minimum(np.arange(self.xy.shape[1])[None, :] * self.ds, self.lengths[:, None])

    def _index(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u = np.clip(np.asarray(s, dtype=np.float64) / self.ds, 0.0, self.xy.shape[1] - 1.000001)
        i = u.astype(np.int64)
        return i, u - i

    def position(self, path_idx: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Points [m] of shape ``s.shape + (2,)`` at arc lengths ``s`` on paths ``path_idx``.

        ``s`` is clipped to the path; on the last segment, shorter than ``ds``, the
        interpolation uses its own length, so the lookup is exact up to the path's end.
        """
        path = np.asarray(path_idx, dtype=np.int64)
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.lengths[path])
        i = np.minimum((s / self.ds).astype(np.int64), self.xy.shape[1] - 2)
        p0 = self.xy[path, i]
        p1 = self.xy[path, i + 1]
        seg_arc = np.minimum(self.ds, self.lengths[path] - i * self.ds)
        f = np.clip((s - i * self.ds) / np.maximum(seg_arc, 1e-12), 0.0, 1.0)
        return p0 + f[..., None] * (p1 - p0)

    def heading(self, path_idx: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Heading [rad] at arc lengths ``s`` on paths ``path_idx`` (grid point below)."""
        i, _ = self._index(s)
        return self.yaw[path_idx, i]

    def project(
        self, path_idx: np.ndarray, xy: np.ndarray, chunk: int = 2048
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest point on path ``path_idx[q]`` of each query point ``xy[q]``.

        Parameters
        ----------
        path_idx : ndarray of shape (q,), int
        xy : ndarray of shape (q, 2)
            Points [m].
        chunk : int
            Queries per batch of :func:`project_to_polylines` (bounds memory).

        Returns
        -------
        s : ndarray of shape (q,)
            Arc length of the nearest point [m].
        offset : ndarray of shape (q,)
            Signed distance [m], positive to the left of the direction of travel.
        heading : ndarray of shape (q,)
            Heading of the nearest resampled segment [rad].
        """
        path = np.asarray(path_idx, dtype=np.int64).reshape(-1)
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        arcs = self.arcs()
        n_pts = self.n_points
        out = np.empty((3, len(path)))
        for lo in range(0, len(path), chunk):
            sl = slice(lo, lo + chunk)
            res = project_to_polylines(xy[sl][:, None, :], self.xy[path[sl]], arcs[path[sl]], n_pts[path[sl]])
            out[:, sl] = np.stack(res)[:, :, 0]
        return out[0], out[1], out[2]


__all__ = ["PathTable", "Polyline", "arc", "project_to_polylines"]
