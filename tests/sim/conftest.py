"""Fixtures: a tiny hand-made crossing built from the scene module's own types."""

from __future__ import annotations

import numpy as np
import pytest

from isgmt_data.scenes import Polyline, Route, Scene, find_conflicts
from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.scenarios import build_layout


def make_cross_scene() -> Scene:
    """Main road A (west → east, y = 0, x 0..200) and a side road B (south → north, x = 100)."""
    routes = {
        "A": Route("A", Polyline(np.array([[0.0, 0.0], [200.0, 0.0]])), "W", "E", "straight", True, 10.0),
        "B": Route("B", Polyline(np.array([[100.0, -100.0], [100.0, 100.0]])), "S", "N", "straight", False, 10.0),
    }
    return Scene(
        name="cross", dataset="test", location_id=0, kind="4-way", lane_width=3.5,
        speed_limit=10.0, centre=(100.0, 0.0), extent=(0.0, 200.0, -100.0, 100.0),
        routes=routes, conflicts=find_conflicts(routes, 3.5), image_size=(10, 10),
        ortho_px_to_meter=1.0, scale_down=1, utm_origin=(0.0, 0.0), lat_lon=(0.0, 0.0),
        v_ref=10.0,
    )


@pytest.fixture(scope="session")
def cross_scene() -> Scene:
    return make_cross_scene()


@pytest.fixture(scope="session")
def cross_layout(cross_scene):
    """Ego on B (the side road), social vehicles on A (the main road)."""
    return build_layout(cross_scene, "t-intersection", ego_route="B", social_routes=("A",))


@pytest.fixture
def quiet_config():
    """No spawning, one social slot: worlds whose vehicles the test places by hand."""
    return SimConfig(n_social=1, spawn_rate=0.0, initial_gap_mean=0.0, speed_jitter=0.0)
