"""Polyline, PathTable and the one projection: arc length, interpolation, batched lookups."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from isgmt_data.scenes.geometry import PathTable, Polyline, arc, project_to_polylines

EAST = np.array([[0.0, 0.0], [100.0, 0.0]])
MERGE = np.array([[0.0, -30.0], [40.0, -30.0], [60.0, 0.0], [100.0, 0.0]])


def test_length_position_heading_of_an_l_shape():
    p = Polyline([[0, 0], [10, 0], [10, 5]])
    assert p.length == pytest.approx(15.0)
    np.testing.assert_allclose(p.position([0, 5, 12, 99]), [[0, 0], [5, 0], [10, 2], [10, 5]])
    np.testing.assert_allclose(p.heading([1.0, 11.0]), [0.0, np.pi / 2])


def test_duplicate_points_are_dropped_and_degenerate_paths_refused():
    assert len(Polyline([[0, 0], [0, 0], [1, 0]]).points) == 2
    with pytest.raises(ValueError):
        Polyline([[1, 1], [1, 1]])
    with pytest.raises(ValueError):
        Polyline([[1, 1, 1], [2, 2, 2]])


def test_project_gives_arc_length_and_signed_offset():
    p = Polyline([[0, 0], [10, 0]])
    s, off = p.project(np.array([[3.0, 2.0], [7.0, -1.5]]))
    np.testing.assert_allclose(s, [3.0, 7.0])
    np.testing.assert_allclose(off, [2.0, -1.5])  # left of travel direction is positive


def test_arc_points_lie_on_the_circle():
    pts = arc((1.0, -2.0), 20.0, 0.0, np.pi / 2, n=17)
    np.testing.assert_allclose(np.hypot(pts[:, 0] - 1.0, pts[:, 1] + 2.0), 20.0)
    assert Polyline(pts).length == pytest.approx(20.0 * np.pi / 2, rel=2e-3)


@settings(max_examples=30, deadline=None)
@given(st.floats(0.0, 60.0), st.integers(0, 1))
def test_path_table_matches_polyline_lookup(s, idx):
    paths = [Polyline([[0, 0], [30, 0], [30, 20]]), Polyline(arc((0, 0), 15, 0, np.pi, n=64))]
    table = PathTable.from_polylines(paths, ds=0.05)
    got = table.position(np.array([idx]), np.array([s]))[0]
    want = paths[idx].position(s)
    # the grid cuts a polyline's corners by at most ds·sin(turn)/4; here < 1e-3 m
    np.testing.assert_allclose(got, want, atol=1e-3)
    if idx == 0 and abs(s - 30.0) > 0.05:  # away from the corner the lookup is exact
        np.testing.assert_allclose(got, want, atol=1e-9)


def test_path_table_batched_shapes_and_end_heading():
    paths = [Polyline([[0, 0], [10, 0]]), Polyline([[0, 0], [0, 40]])]
    table = PathTable.from_polylines(paths, ds=0.5)
    idx = np.array([[0, 1, 1], [1, 0, 0]])
    s = np.array([[2.0, 3.0, 100.0], [0.0, 10.0, 5.0]])
    assert table.position(idx, s).shape == (2, 3, 2)
    h = table.heading(idx, s)
    np.testing.assert_allclose(h, [[0, np.pi / 2, np.pi / 2], [np.pi / 2, 0, 0]])


@pytest.mark.parametrize("build", ["polylines", "flat"])
def test_path_table_resamples_every_path_at_once(build):
    paths = [EAST, MERGE, np.array([[5.0, 5.0], [5.0, 5.0], [5.0, 8.0]])]
    if build == "polylines":
        table = PathTable.from_polylines(paths, ds=1.0)
    else:
        table = PathTable.from_flat(np.concatenate(paths), np.array([len(p) for p in paths]), ds=1.0)
    np.testing.assert_allclose(table.lengths, [100.0, 40.0 + np.hypot(20, 30) + 40.0, 3.0])
    np.testing.assert_allclose(table.position(np.array([0, 1]), np.array([42.5, 40.0])), [[42.5, 0.0], [40.0, -30.0]])
    s, off, hd = table.project(np.array([0, 0]), np.array([[30.0, 2.0], [70.0, -1.0]]))
    np.testing.assert_allclose(s, [30.0, 70.0])
    np.testing.assert_allclose(off, [2.0, -1.0])  # left of travel is positive
    np.testing.assert_allclose(hd, 0.0)
    # common width ceil(max length / ds) + 2, real points up to each path's end
    assert table.xy.shape == (3, int(np.ceil(table.lengths.max())) + 2, 2)
    np.testing.assert_array_equal(table.n_points, [101, int(np.ceil(table.lengths[1])) + 1, 4])
    np.testing.assert_allclose(table.arcs()[2, :6], [0.0, 1.0, 2.0, 3.0, 3.0, 3.0])
    np.testing.assert_allclose(table.heading(np.array([2, 2]), np.array([1.0, 50.0])), np.pi / 2)


def test_both_constructors_give_the_same_table():
    paths = [MERGE, arc((0.0, 0.0), 15.0, 0.0, np.pi, n=40), EAST]
    a = PathTable.from_polylines(paths, ds=2.0)
    b = PathTable.from_flat(np.concatenate(paths), np.array([len(p) for p in paths]), ds=2.0)
    assert a.xy.shape == b.xy.shape
    np.testing.assert_allclose(a.xy, b.xy, atol=1e-6)
    np.testing.assert_allclose(a.yaw, b.yaw, atol=1e-6)  # from_flat shifts arcs by 1e-9 m per point
    np.testing.assert_allclose(a.lengths, b.lengths, rtol=1e-12)
    np.testing.assert_array_equal(a.n_points, b.n_points)


def test_from_polylines_samples_the_polylines_themselves():
    # the simulator's compiled kernels read these arrays: they are the polyline's own
    # interpolation on the grid, padded with the last point and its heading
    p = Polyline(arc((1.0, 2.0), 12.0, 0.0, np.pi / 2, n=20))
    table = PathTable.from_polylines([p, Polyline(EAST)], ds=0.25)
    grid = np.arange(table.xy.shape[1]) * 0.25
    np.testing.assert_array_equal(table.xy[0], p.position(grid))
    last = int(p.length // 0.25)
    np.testing.assert_array_equal(table.yaw[0, last:], p.heading(p.length))


def test_position_is_exact_on_the_short_last_segment():
    table = PathTable.from_polylines([np.array([[0.0, 0.0], [10.3, 0.0]])], ds=1.0)
    s = np.array([10.0, 10.15, 10.3, 12.0])
    np.testing.assert_allclose(table.position(np.zeros(4, int), s), [[10.0, 0], [10.15, 0], [10.3, 0], [10.3, 0]], atol=1e-12)


def test_projection_is_the_inverse_of_position_on_a_curve():
    table = PathTable.from_polylines([arc((0.0, 0.0), 15.0, -np.pi / 2, np.pi / 2, n=64)], ds=2.0)
    s_true = np.linspace(0.0, table.lengths[0], 37)
    on = table.position(np.zeros(37, int), s_true)
    s, off, _ = table.project(np.zeros(37, int), on)
    np.testing.assert_allclose(s, s_true, atol=1e-9)
    np.testing.assert_allclose(off, 0.0, atol=1e-9)
    # off the path: the nearest point maps back onto the path through position(s)
    pts = np.array([[3.0, 1.0], [20.0, -4.0], [-4.0, 13.0]])
    s, off, _ = table.project(np.zeros(3, int), pts)
    foot = table.position(np.zeros(3, int), s)
    np.testing.assert_allclose(np.hypot(*(pts - foot).T), np.abs(off), rtol=1e-12)


def test_projection_tries_every_segment():
    # the nearest vertex (52, 10) is not an end of the nearest segment ([0, 0]-[100, 0])
    hook = Polyline([[0.0, 0.0], [100.0, 0.0], [100.0, 10.0], [52.0, 10.0]])
    s, off = hook.project(np.array([50.0, 4.0]))
    assert s == pytest.approx(50.0) and off == pytest.approx(4.0)


def test_project_to_polylines_skips_padding_and_zero_length_segments():
    # path 0 has 3 real vertices, the rest repeats the end; path 1 starts with a repeat
    vertices = np.array([
        [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 0.0], [2.0, 0.0]],
        [[0.0, 0.0], [0.0, 0.0], [0.0, 1.0], [0.0, 2.0], [0.0, 3.0]],
    ])
    arcs = np.array([[0.0, 1.0, 2.0, 2.0, 2.0], [0.0, 0.0, 1.0, 2.0, 3.0]])
    pts = np.array([[[2.5, 0.0], [3.0, 1.0]], [[0.0, -1.0], [1.0, 0.0]]])
    s, off, hd = project_to_polylines(pts, vertices, arcs, np.array([3, 5]))
    np.testing.assert_allclose(s, [[2.0, 2.0], [0.0, 0.0]])
    np.testing.assert_allclose(off, [[0.5, np.sqrt(2.0)], [1.0, -1.0]])  # on a segment's extension: +
    np.testing.assert_allclose(hd, [[0.0, 0.0], [np.pi / 2, np.pi / 2]])  # never a zero-length segment's 0


@pytest.mark.parametrize("n_points", [30, 3000])  # ranked over all segments / k-d tree candidates
def test_projection_matches_a_plain_search_over_all_segments(n_points):
    rng = np.random.default_rng(4)
    ang = np.linspace(0.0, 1.8 * np.pi, 400)
    line = np.stack([20 * np.cos(ang), 20 * np.sin(ang) + 0.5 * ang], axis=1)  # comes back near itself
    pts = rng.uniform(-40.0, 40.0, (n_points, 2))
    arcs = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))]
    s, off, hd = project_to_polylines(pts[None], line[None], arcs[None])
    a, d = line[:-1], np.diff(line, axis=0)
    t = np.clip(np.einsum("pmk,mk->pm", pts[:, None] - a, d) / np.einsum("mk,mk->m", d, d), 0.0, 1.0)
    dist = np.linalg.norm(pts[:, None] - (a + t[..., None] * d), axis=-1)
    j = np.argmin(dist, axis=1)
    np.testing.assert_allclose(np.abs(off[0]), dist[np.arange(n_points), j], atol=1e-12)
    np.testing.assert_allclose(s[0], arcs[j] + t[np.arange(n_points), j] * np.diff(arcs)[j], atol=1e-9)
    np.testing.assert_allclose(hd[0], np.arctan2(d[j, 1], d[j, 0]), atol=1e-12)


def test_batched_projection_is_the_plain_search_exactly():
    # many padded polylines at once (the compiled pass): every usable segment tried, the
    # same float64 numbers as a plain array search over all segments, lowest segment on ties
    rng = np.random.default_rng(7)
    b, m, p = 40, 30, 5
    v = np.cumsum(rng.normal(0.0, 3.0, (b, m, 2)), axis=1)  # wander and cross themselves
    n_v = rng.integers(1, m + 1, b)
    n_v[:2] = 1  # no segment at all
    for i in range(b):
        v[i, n_v[i]:] = v[i, n_v[i] - 1]  # padding repeats the end
    arcs = np.concatenate([np.zeros((b, 1)), np.cumsum(np.linalg.norm(np.diff(v, axis=1), axis=2), axis=1)], axis=1)
    pts = rng.normal(0.0, 8.0, (b, p, 2))
    pts[:, 0] = v[:, 2]  # exactly on a vertex: two equally near segments
    s, off, hd = project_to_polylines(pts, v, arcs, n_v)
    a, d = v[:, :-1], np.diff(v, axis=1)
    len2 = np.einsum("bmk,bmk->bm", d, d)
    usable = (len2 > 0) & (np.arange(m - 1)[None] < n_v[:, None] - 1)
    rel = pts[:, :, None] - a[:, None]
    t = np.clip(np.einsum("bpmk,bmk->bpm", rel, d) / np.where(usable, len2, 1.0)[:, None], 0.0, 1.0)
    dist2 = np.sum((pts[:, :, None] - (a[:, None] + t[..., None] * d[:, None])) ** 2, axis=-1)
    dist2 = np.where(usable[:, None], dist2, np.inf)
    j = np.argmin(dist2, axis=2)  # the first of equal minima
    bi, pi = np.arange(b)[:, None], np.arange(p)[None]
    lone = ~usable.any(axis=1)  # a single point: its first vertex
    assert lone.any() and (~lone).sum() > 30
    t_j = t[bi, pi, j]
    np.testing.assert_array_equal(s[~lone], (arcs[bi, j] + t_j * (arcs[bi, j + 1] - arcs[bi, j]))[~lone])
    np.testing.assert_array_equal(np.abs(off)[~lone], np.sqrt(dist2[bi, pi, j])[~lone])
    np.testing.assert_array_equal(hd[~lone], np.arctan2(d[bi, j, 1], d[bi, j, 0])[~lone])
    np.testing.assert_array_equal(np.abs(off)[lone], np.linalg.norm(pts - v[:, :1], axis=2)[lone])
    side = np.sign(d[bi, j, 0] * rel[bi, pi, j, 1] - d[bi, j, 1] * rel[bi, pi, j, 0])
    np.testing.assert_array_equal(off[~lone], np.where(side < 0, -np.abs(off), np.abs(off))[~lone])
