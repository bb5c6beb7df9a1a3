"""Collisions of oriented boxes by the separating axis theorem, vectorised over pairs.

Every unordered pair ``i < j`` of present vehicles of every world is tested. A cheap
bounding-circle test first keeps only pairs whose centres are closer than a box
diagonal; SAT then runs on those candidates only (a compact index list), so the cost
stays low with many worlds.
"""

from __future__ import annotations

import functools

import numpy as np

from isgmt_train.sim.dynamics import _flat_grids, _upper, candidate_pairs

#: Occupancy above which the dense float32 |dx| prefilter on the (w, i, j) grid beats the
#: compact list of present pairs i < j (half the cells of an ordered grid, so the
#: crossover sits higher than ``dynamics.DENSE_ROW_FRACTION``; measured: roundabout ≈ 0.7
#: occupied is faster dense, T-intersection ≈ 0.4 compact).
DENSE_FRACTION = 0.5


@functools.lru_cache(maxsize=8)
def pair_index(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays ``(i, j)`` of the ``n·(n-1)/2`` unordered pairs with ``i < j``."""
    i, j = np.triu_indices(n, k=1)
    return i, j


def obb_overlap(xa, ya, yawa, xb, yb, yawb, length: float, width: float):
    """Whether two oriented boxes (length × width, centred on their positions) overlap.

    Parameters
    ----------
    xa, ya, yawa, xb, yb, yawb : ndarray of the same shape
        Centres [m] and headings [rad] of the boxes.
    length, width : float
        Box size [m].

    Returns
    -------
    ndarray of bool of the same shape
        True when the boxes intersect (touching within 1 mm counts as apart).
    """
    hl, hw = 0.5 * length, 0.5 * width
    dx, dy = xb - xa, yb - ya
    ca, sa, cb, sb = np.cos(yawa), np.sin(yawa), np.cos(yawb), np.sin(yawb)
    # |cos| of the angles between the two boxes' axes
    c_aa = np.abs(ca * cb + sa * sb)  # a.long · b.long  (= a.lat · b.lat)
    c_ab = np.abs(ca * -sb + sa * cb)  # a.long · b.lat  (= a.lat · b.long)
    sep = np.zeros(np.shape(dx), bool)
    # axes of a: projections of b's half-extents onto a.long and a.lat
    sep |= np.abs(dx * ca + dy * sa) > hl + hl * c_aa + hw * c_ab + 1e-3
    sep |= np.abs(-dx * sa + dy * ca) > hw + hl * c_ab + hw * c_aa + 1e-3
    sep |= np.abs(dx * cb + dy * sb) > hl + hl * c_aa + hw * c_ab + 1e-3
    sep |= np.abs(-dx * sb + dy * cb) > hw + hl * c_ab + hw * c_aa + 1e-3
    return ~sep


def collisions(valid, x, y, yaw, length: float, width: float, pairs=None):
    """Vehicles in contact with another vehicle of the same world.

    Parameters
    ----------
    valid, x, y, yaw : ndarray of shape (n_worlds, n_vehicles)
        Occupied slots, centres [m], headings [rad].
    length, width : float
        Box size of every vehicle [m].
    pairs : tuple of two int arrays, optional
        Candidate unordered pairs as flat indices ``(w·n + i, w·n + j)``, ``i < j`` (e.g.
        from the step's pair list); default every pair of present vehicles.

    Returns
    -------
    hit : ndarray of shape (n_worlds, n_vehicles), bool
        True for every vehicle overlapping at least one other.
    hit_ego : ndarray of shape (n_worlds, n_vehicles), bool
        True for the social vehicles (slots >= 1) overlapping the ego (slot 0).
    """
    n_w, n_v = x.shape
    hit = np.zeros(n_w * n_v, bool)
    hit_ego = np.zeros(n_w * n_v, bool)
    if n_v < 2:
        return hit.reshape(n_w, n_v), hit_ego.reshape(n_w, n_v)
    xf, yf = x.reshape(-1), y.reshape(-1)
    reach = length * length + width * width  # squared box diagonal: farther never touches
    if pairs is None and np.count_nonzero(valid) < DENSE_FRACTION * valid.size:
        # few vehicles per world: the present pairs i < j from the compact row list are
        # fewer than the dense grid's cells, and go straight to the exact test below
        ci, cj = candidate_pairs(valid, valid, upper=True)
    elif pairs is None:
        # coarse broad phase on the dense (w, i, j) grid: |dx| below the box diagonal (one
        # float32 difference per cell, with a margin for its rounding, no gathers); the
        # exact test below then runs on the few pairs left
        x32 = x.astype(np.float32)
        adx = x32[:, :, None] - x32[:, None, :]
        np.abs(adx, out=adx)
        m = adx < np.float32(1.01 * np.sqrt(reach))
        m &= valid[:, :, None]
        m &= valid[:, None, :]
        m &= _upper(n_v)
        idx = np.flatnonzero(m)
        gi, gj = _flat_grids(n_w, n_v)
        ci, cj = gi.take(idx), gj.take(idx)
    else:
        fi, fj = pairs
        live = valid.reshape(-1)
        both = live.take(fi) & live.take(fj)
        ci, cj = fi[both], fj[both]
    # broad phase on present vehicles only (exact, float64), then SAT on the few candidates
    dx = xf.take(cj) - xf.take(ci)
    dy = yf.take(cj) - yf.take(ci)
    near = np.flatnonzero(dx * dx + dy * dy < reach)
    if len(near) == 0:
        return hit.reshape(n_w, n_v), hit_ego.reshape(n_w, n_v)
    i, j = ci[near], cj[near]
    yf_ = yaw.reshape(-1)
    over = obb_overlap(xf[i], yf[i], yf_[i], xf[j], yf[j], yf_[j], length, width)
    i, j = i[over], j[over]
    hit[i] = True
    hit[j] = True
    ego = (i % n_v) == 0
    hit_ego[j[ego]] = True
    return hit.reshape(n_w, n_v), hit_ego.reshape(n_w, n_v)
