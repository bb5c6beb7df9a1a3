"""Polyline and PathTable: arc length, interpolation, projection, batched lookups."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from isgmt_data.scenes.geometry import PathTable, Polyline, arc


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
