"""Compiled nearest-segment search of :func:`isgmt_data.scenes.geometry.project_to_polylines`.

Kept apart so that importing the scenes (every CLI start, the simulator) does not import
numba; the kernel is compiled on first use and cached on disk (``cache=True``). Per query
point it visits every usable segment of its polyline once, with the exact distance of the
array version it replaced (the same operations in the same order, so the same float64
results: ``tests/scenes/test_geometry.py`` holds them equal), instead of that version's
ranking pass over all segments, three exact passes and their ``(b, p, m)`` temporaries.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, error_model="numpy")
def project_kernel(pts, vertices, arcs, n_vertices):  # pragma: no cover - compiled; its parity test runs it
    """Nearest point on polyline ``b`` of each point ``pts[b, p]``.

    Parameters
    ----------
    pts : ndarray of shape (b, p, 2)
        Query points [m].
    vertices : ndarray of shape (b, m, 2)
        Polyline vertices [m].
    arcs : ndarray of shape (b, m)
        Arc length at each vertex [m].
    n_vertices : ndarray of shape (b,), int64
        Real vertices of each polyline (segments from ``n_vertices[b] - 1`` on are padding).

    Returns
    -------
    s, offset : ndarray of shape (b, p)
        Arc length of the nearest point [m] and signed distance [m] (left positive).
    dx, dy : ndarray of shape (b, p)
        Vector of the nearest segment [m] (its heading is ``arctan2(dy, dx)``).

    Notes
    -----
    Segments of zero length and the padding are skipped; of equally near segments the
    lowest is taken. Without a usable segment, segment 0 is used with its unnormalised
    position (clipped to [0, 1]), as the array version did.
    """
    nb, npt = pts.shape[0], pts.shape[1]
    nseg = vertices.shape[1] - 1
    s_out = np.empty((nb, npt))
    off_out = np.empty((nb, npt))
    dx_out = np.empty((nb, npt))
    dy_out = np.empty((nb, npt))
    for b in range(nb):
        n_real = min(nseg, n_vertices[b] - 1)
        for p in range(npt):
            px = pts[b, p, 0]
            py = pts[b, p, 1]
            best = np.inf
            best_j = 0
            best_t = 0.0
            for j in range(n_real):
                ax = vertices[b, j, 0]
                ay = vertices[b, j, 1]
                dx = vertices[b, j + 1, 0] - ax
                dy = vertices[b, j + 1, 1] - ay
                len2 = dx * dx + dy * dy
                if not len2 > 0.0:
                    continue
                t = ((px - ax) * dx + (py - ay) * dy) / len2
                t = min(max(t, 0.0), 1.0)
                ex = px - (ax + t * dx)
                ey = py - (ay + t * dy)
                dist2 = ex * ex + ey * ey
                if dist2 < best:
                    best = dist2
                    best_j = j
                    best_t = t
            ax = vertices[b, best_j, 0]
            ay = vertices[b, best_j, 1]
            dx = vertices[b, best_j + 1, 0] - ax
            dy = vertices[b, best_j + 1, 1] - ay
            rx = px - ax
            ry = py - ay
            if best == np.inf:  # no usable segment: segment 0, its first vertex's distance
                best_t = min(max(rx * dx + ry * dy, 0.0), 1.0)
                best = rx * rx + ry * ry
            dist = math.sqrt(best)
            s_out[b, p] = arcs[b, best_j] + best_t * (arcs[b, best_j + 1] - arcs[b, best_j])
            off_out[b, p] = -dist if dx * ry - dy * rx < 0.0 else dist
            dx_out[b, p] = dx
            dy_out[b, p] = dy
    return s_out, off_out, dx_out, dy_out
