"""Conflicts between two paths: the distance profile and the decision model's first conflict point.

(The scene zones of :func:`find_conflicts` are tested with the scenes, in test_scenes.py.)
"""

import numpy as np
import pytest

from isgmt_data.scenes.conflicts import distance_profile, path_conflicts
from isgmt_data.scenes.geometry import PathTable

EAST = np.array([[0.0, 0.0], [100.0, 0.0]])
NORTH = np.array([[50.0, -50.0], [50.0, 50.0]])
WEST_LANE = np.array([[100.0, 3.5], [0.0, 3.5]])  # opposite direction, one lane over
MERGE = np.array([[0.0, -30.0], [40.0, -30.0], [60.0, 0.0], [100.0, 0.0]])
SPLIT = np.array([[0.0, 0.0], [40.0, 0.0], [60.0, 30.0]])


def test_distance_profile_of_a_crossing():
    table = PathTable.from_polylines([EAST, NORTH], ds=5.0)
    dist, foot = distance_profile(table.xy[[1]], table.xy[[0]], table.arcs()[[0]], table.n_points[[0]])
    k = np.arange(table.n_points[1])
    np.testing.assert_allclose(dist[0, k], np.abs(-50.0 + 5.0 * k))
    np.testing.assert_allclose(foot[0, k], 50.0)


@pytest.mark.parametrize("ds", [1.0, 2.0])
def test_conflicts_found_where_the_geometry_says(ds):
    table = PathTable.from_polylines([EAST, NORTH, WEST_LANE, MERGE, SPLIT, EAST], ds=ds)
    a = np.array([0, 1, 0, 3, 0, 0, 4])
    b = np.array([1, 0, 2, 0, 3, 5, 0])
    has, sa, sb = path_conflicts(table, a, table, b, conflict_dist=1.5)
    # crossing at right angles: first within 1.5 m of the other path, 1.5 m before
    assert has[0] and has[1]
    np.testing.assert_allclose([sa[0], sb[0]], [48.5, 50.0], atol=1e-6)
    np.testing.assert_allclose([sa[1], sb[1]], [48.5, 50.0], atol=1e-6)
    # parallel opposite lane, identical path (same lane), diverging paths: no conflict
    assert not has[2] and not has[5] and not has[6]
    assert np.isnan(sa[2]) and np.isnan(sb[2])
    # the merging path meets the straight one just before it joins (joins at arc ≈ 76.06)
    assert has[3] and 70.0 < sa[3] < 76.1 and 55.0 < sb[3] < 60.0
    assert has[4] and 55.0 < sa[4] < 60.1


def test_conflict_distance_is_the_threshold_and_batches_agree():
    table = PathTable.from_polylines([EAST, NORTH], ds=1.0)
    _, sa3, _ = path_conflicts(table, [0], table, [1], conflict_dist=3.0)
    np.testing.assert_allclose(sa3, [47.0], atol=1e-6)
    # pairs split into many small batches give the same answer as one batch
    a, b = np.array([0, 1, 0, 1]), np.array([1, 0, 0, 1])
    one = path_conflicts(table, a, table, b, conflict_dist=1.5)
    many = path_conflicts(table, a, table, b, conflict_dist=1.5, budget=1)
    for x, y in zip(one, many, strict=True):
        np.testing.assert_array_equal(x, y)
    assert list(one[0]) == [True, True, False, False]
