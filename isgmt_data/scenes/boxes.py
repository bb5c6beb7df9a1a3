"""Oriented boxes of road users: the exact overlap test and the near pairs of a frame set.

A road user at one frame is a rectangle: centre (x, y) [m], heading [rad], length along
the heading and width across it [m] (VRUs of the levelX data have size 0: a point). Two
rectangles intersect exactly when no axis among the four edge normals separates their
projections (the separating-axis theorem); :func:`boxes_overlap` evaluates that for many
pairs at once. :func:`near_pairs` finds the pairs of rows that share a frame and lie
within a distance, through a spatial hash (cells of that distance), without forming all
pairs of a frame. Both serve the synthetic generator (no two boxes may ever intersect)
and the realism report (:mod:`isgmt_data.realism`), which counts the pairs that do.
"""

from __future__ import annotations

import numpy as np

__all__ = ["boxes_overlap", "near_pairs"]


def boxes_overlap(
    xy_a: np.ndarray, heading_a: np.ndarray, length_a: np.ndarray, width_a: np.ndarray,
    xy_b: np.ndarray, heading_b: np.ndarray, length_b: np.ndarray, width_b: np.ndarray,
    margin: float = 0.0,
) -> np.ndarray:
    """Whether oriented rectangles ``a`` and ``b`` intersect, pair by pair.

    Parameters
    ----------
    xy_a, xy_b : ndarray of shape (n, 2)
        Centres [m].
    heading_a, heading_b : ndarray of shape (n,)
        Headings [rad] (direction of the length).
    length_a, width_a, length_b, width_b : ndarray of shape (n,)
        Sizes [m] (0 is a point or a segment).
    margin : float
        Each box is grown by this on every side [m] (0: the exact test; touching edges
        do not count as overlap).

    Returns
    -------
    ndarray of shape (n,), bool
    """
    d = np.asarray(xy_b, dtype=np.float64) - np.asarray(xy_a, dtype=np.float64)
    dx, dy = d[..., 0], d[..., 1]
    ha, hb = np.asarray(heading_a, dtype=np.float64), np.asarray(heading_b, dtype=np.float64)
    ca, sa, cb, sb = np.cos(ha), np.sin(ha), np.cos(hb), np.sin(hb)
    la, wa = 0.5 * np.asarray(length_a) + margin, 0.5 * np.asarray(width_a) + margin
    lb, wb = 0.5 * np.asarray(length_b) + margin, 0.5 * np.asarray(width_b) + margin
    # the four candidate separating axes (each box's length and width directions), with
    # the projections written out: |cos|, |sin| of the relative heading give every one
    # (one pass of elementwise arithmetic instead of stacked vectors and axis sums,
    # ≈ 3x faster; the hold and the re-plan call this every step)
    c = np.abs(ca * cb + sa * sb)
    s = np.abs(ca * sb - sa * cb)
    return ((np.abs(dx * ca + dy * sa) < la + lb * c + wb * s)
            & (np.abs(dy * ca - dx * sa) < wa + lb * s + wb * c)
            & (np.abs(dx * cb + dy * sb) < lb + la * c + wa * s)
            & (np.abs(dy * cb - dx * sb) < wb + la * s + wa * c))


def near_pairs(frame: np.ndarray, xy: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of rows at the same frame whose centres are within ``radius`` [m].

    Parameters
    ----------
    frame : ndarray of shape (n,), int
        Frame (or step) of each row.
    xy : ndarray of shape (n, 2)
        Centre of each row [m].
    radius : float
        [m]; also the cell size of the spatial hash.

    Returns
    -------
    i, j : ndarray of shape (n_pairs,), int
        Row indices with ``i < j``, each pair once.
    """
    frame = np.asarray(frame, dtype=np.int64)
    xy = np.asarray(xy, dtype=np.float64)
    n = len(frame)
    if n < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    cx = np.floor(xy[:, 0] / radius).astype(np.int64)
    cy = np.floor(xy[:, 1] / radius).astype(np.int64)
    cx -= cx.min() - 1
    cy -= cy.min() - 1
    ny = int(cy.max()) + 2
    nx = int(cx.max()) + 2
    key = (frame - frame.min()) * (nx * ny) + cx * ny + cy
    order = np.argsort(key, kind="stable")
    skey = key[order]
    out_i, out_j = [], []
    # the cell itself and four of its eight neighbours: each neighbouring pair of cells once
    for ox, oy in ((0, 0), (1, -1), (1, 0), (1, 1), (0, 1)):
        target = key + ox * ny + oy
        lo = np.searchsorted(skey, target, side="left")
        hi = np.searchsorted(skey, target, side="right")
        cnt = hi - lo
        if cnt.sum() == 0:
            continue
        src = np.repeat(np.arange(n), cnt)
        dst = order[np.repeat(lo, cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))]
        keep = src < dst if (ox, oy) == (0, 0) else np.ones(len(src), bool)
        src, dst = src[keep], dst[keep]
        close = np.sum((xy[src] - xy[dst]) ** 2, axis=1) <= radius * radius
        out_i.append(src[close])
        out_j.append(dst[close])
    i = np.concatenate(out_i) if out_i else np.zeros(0, np.int64)
    j = np.concatenate(out_j) if out_j else np.zeros(0, np.int64)
    lo_, hi_ = np.minimum(i, j), np.maximum(i, j)
    return lo_, hi_
