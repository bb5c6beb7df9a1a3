"""Lane geometry primitives: polylines parametrised by arc length, batched lookups.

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
        """
        xy = np.asarray(xy, dtype=np.float64)
        flat = xy.reshape(-1, 2)
        a = self.points[:-1]
        d = np.diff(self.points, axis=0)
        seg_len2 = np.einsum("ij,ij->i", d, d)
        rel = flat[:, None, :] - a[None, :, :]
        t = np.clip(np.einsum("pij,ij->pi", rel, d) / seg_len2, 0.0, 1.0)
        foot = a[None] + t[..., None] * d[None]
        dist2 = np.sum((flat[:, None, :] - foot) ** 2, axis=-1)
        best = np.argmin(dist2, axis=1)
        rows = np.arange(len(flat))
        s = self.s[best] + t[rows, best] * np.sqrt(seg_len2[best])
        cross = d[best, 0] * rel[rows, best, 1] - d[best, 1] * rel[rows, best, 0]
        offset = np.sign(cross) * np.sqrt(dist2[rows, best])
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


@dataclass(frozen=True)
class PathTable:
    """Many polylines resampled on a common arc-length grid, for batched lookups.

    ``position(path_idx, s)`` and ``heading(path_idx, s)`` take integer path indices and arc
    lengths of the same shape (e.g. ``(n_worlds, n_vehicles)``) and cost O(1) per element,
    so the simulator never loops over vehicles.

    Attributes
    ----------
    ds : float
        Grid spacing [m].
    xy : ndarray of shape (n_paths, n_grid, 2)
        Resampled points [m]; rows of short paths are padded with their last point.
    yaw : ndarray of shape (n_paths, n_grid)
        Heading at each grid point [rad].
    lengths : ndarray of shape (n_paths,)
        Arc length of each path [m].
    """

    ds: float
    xy: np.ndarray
    yaw: np.ndarray
    lengths: np.ndarray

    @classmethod
    def from_polylines(cls, paths: Sequence[Polyline], ds: float = 0.25) -> PathTable:
        """Resample ``paths`` every ``ds`` metres."""
        if not paths:
            raise ValueError("PathTable needs at least one path")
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
        return cls(ds=ds, xy=xy, yaw=yaw, lengths=lengths)

    def _index(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u = np.clip(np.asarray(s, dtype=np.float64) / self.ds, 0.0, self.xy.shape[1] - 1.000001)
        i = u.astype(np.int64)
        return i, u - i

    def position(self, path_idx: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Points [m] of shape ``s.shape + (2,)`` at arc lengths ``s`` on paths ``path_idx``."""
        i, f = self._index(s)
        p0 = self.xy[path_idx, i]
        p1 = self.xy[path_idx, i + 1]
        return p0 + f[..., None] * (p1 - p0)

    def heading(self, path_idx: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Heading [rad] at arc lengths ``s`` on paths ``path_idx`` (nearest grid point below)."""
        i, _ = self._index(s)
        return self.yaw[path_idx, i]
