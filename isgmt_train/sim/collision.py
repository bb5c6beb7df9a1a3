"""Collisions of oriented boxes by the separating axis theorem.

Every unordered pair ``i < j`` of present vehicles of every world is tested in a compiled
kernel (:func:`isgmt_train.sim._kernels.collisions`): a bounding-circle test first (centres
closer than a box diagonal), the separating axis test only for the pairs it keeps.
"""

from __future__ import annotations

import numpy as np

from isgmt_train.sim import _kernels


def obb_overlap(xa, ya, yawa, xb, yb, yawb, length: float, width: float):
    """Whether two oriented boxes (length × width, centred on their positions) overlap.

    Parameters
    ----------
    xa, ya, yawa, xb, yb, yawb : array-like, broadcastable
        Centres [m] and headings [rad] of the boxes.
    length, width : float
        Box size [m].

    Returns
    -------
    ndarray of bool of the broadcast shape (a 0-d array for scalars)
        True when the boxes intersect (touching within 1 mm counts as apart).
    """
    xa, ya, yawa, xb, yb, yawb = (np.asarray(a, np.float64) for a in (xa, ya, yawa, xb, yb, yawb))
    shape = np.broadcast_shapes(xa.shape, ya.shape, yawa.shape, xb.shape, yb.shape, yawb.shape)
    flat = lambda a: np.ascontiguousarray(np.broadcast_to(a, shape)).reshape(-1)  # noqa: E731
    out = np.empty(int(np.prod(shape)), bool)
    _kernels.boxes_overlap(flat(xb - xa), flat(yb - ya), flat(np.cos(yawa)), flat(np.sin(yawa)),
                           flat(np.cos(yawb)), flat(np.sin(yawb)), 0.5 * length, 0.5 * width, out)
    return out.reshape(shape)


def collisions(valid, x, y, yaw, length: float, width: float, trig=None):
    """Vehicles in contact with another vehicle of the same world.

    Parameters
    ----------
    valid, x, y, yaw : ndarray of shape (n_worlds, n_vehicles)
        Occupied slots, centres [m], headings [rad].
    length, width : float
        Box size of every vehicle [m].
    trig : tuple of two ndarrays of shape (n_worlds, n_vehicles), optional
        ``cos(yaw)``, ``sin(yaw)`` when the caller has them (the step gathers them from
        the layout's tables); computed here otherwise.

    Returns
    -------
    hit : ndarray of shape (n_worlds, n_vehicles), bool
        True for every vehicle overlapping at least one other.
    hit_ego : ndarray of shape (n_worlds, n_vehicles), bool
        True for the social vehicles (slots >= 1) overlapping the ego (slot 0).
    """
    cy, sy = (np.cos(yaw), np.sin(yaw)) if trig is None else trig
    hit = np.empty(np.shape(x), bool)
    hit_ego = np.empty(np.shape(x), bool)
    boxes = tuple(np.asarray(a, np.float64) for a in (x, y, cy, sy))
    _kernels.collisions(np.asarray(valid, bool), boxes, float(length), float(width), hit, hit_ego)
    return hit, hit_ego
