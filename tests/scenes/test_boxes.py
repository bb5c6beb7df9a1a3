"""The oriented-box overlap test against corner-by-corner separating axes."""

from __future__ import annotations

import numpy as np

from isgmt_data.scenes.boxes import boxes_overlap


def _corners(xy, h, length, width):
    u = np.stack([np.cos(h), np.sin(h)], -1)
    v = np.stack([-np.sin(h), np.cos(h)], -1)
    signs = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], float)
    return (xy[:, None, :] + signs[None, :, :1] * 0.5 * length[:, None, None] * u[:, None, :]
            + signs[None, :, 1:] * 0.5 * width[:, None, None] * v[:, None, :])


def test_boxes_overlap_matches_the_corners_on_every_axis():
    # the reference projects the four corners of both boxes on each box's two axes:
    # separated iff on some axis the intervals do not meet (independent of the
    # written-out projections of boxes_overlap); pairs within 1e-9 m of touching skipped
    rng = np.random.default_rng(7)
    n = 20000
    xy_a, xy_b = rng.uniform(-6, 6, (n, 2)), rng.uniform(-6, 6, (n, 2))
    ha, hb = rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi, np.pi, n)
    la, lb = rng.uniform(0.5, 9.0, n), rng.uniform(0.5, 9.0, n)
    wa, wb = rng.uniform(0.3, 2.6, n), rng.uniform(0.3, 2.6, n)
    margin = 0.3
    ca = _corners(xy_a, ha, la + 2 * margin, wa + 2 * margin)
    cb = _corners(xy_b, hb, lb + 2 * margin, wb + 2 * margin)
    gap = np.full(n, -np.inf)
    for h in (ha, ha + np.pi / 2, hb, hb + np.pi / 2):
        ax = np.stack([np.cos(h), np.sin(h)], -1)[:, None, :]
        pa, pb = np.sum(ca * ax, -1), np.sum(cb * ax, -1)
        gap = np.maximum(gap, np.maximum(pb.min(1) - pa.max(1), pa.min(1) - pb.max(1)))
    clear = np.abs(gap) > 1e-9
    got = boxes_overlap(xy_a, ha, la, wa, xy_b, hb, lb, wb, margin)
    np.testing.assert_array_equal(got[clear], (gap < 0)[clear])
    assert 0.2 < got.mean() < 0.8  # both outcomes well represented
