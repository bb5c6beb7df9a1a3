"""The one vocabulary of road layout shapes: registry shapes, scene kinds, simulator scenarios."""

from __future__ import annotations

import pytest

from isgmt_data.errors import InputError
from isgmt_data.ingest.locations import get_location, list_locations
from isgmt_data.shapes import FOUR_WAY, ROUNDABOUT, SHAPES, T_INTERSECTION, normalize_shape


@pytest.mark.parametrize(
    ("name", "shape"),
    [("T", T_INTERSECTION), ("t-intersection", T_INTERSECTION), ("T_Intersection", T_INTERSECTION),
     ("intersection", T_INTERSECTION), (" Roundabout ", ROUNDABOUT), ("4-way", FOUR_WAY),
     ("four way", FOUR_WAY)],
)
def test_aliases_fold_to_one_name(name, shape):
    assert normalize_shape(name) == shape


def test_unknown_and_disallowed_names_are_refused():
    with pytest.raises(InputError, match="unknown shape 'highway'"):
        normalize_shape("highway")
    with pytest.raises(InputError, match="unknown scenario '4-way'"):
        normalize_shape("4-way", (T_INTERSECTION, ROUNDABOUT), what="scenario")


def test_registry_shapes_and_scene_kinds_are_the_same_words():
    from isgmt_data.scenes import get_scene, list_scenes

    assert all(loc.shape in SHAPES for loc in list_locations())
    assert get_location("inD", "heckstrasse").shape == T_INTERSECTION
    for name in list_scenes():
        scene = get_scene(name)
        assert scene.kind == get_location(scene.dataset, name).shape


def test_simulator_scenarios_are_shapes_and_normalised_by_the_config():
    from isgmt_train.sim.config import SCENARIOS, SimConfig, normalise_scenario
    from isgmt_train.sim.registration import env_id

    assert set(SCENARIOS) <= set(SHAPES)
    assert SimConfig(scenario="T").scenario == T_INTERSECTION
    assert SimConfig(scenario="Roundabout").scenario == ROUNDABOUT
    assert normalise_scenario("t_intersection") == T_INTERSECTION
    with pytest.raises(InputError, match="unknown scenario"):
        SimConfig(scenario="4-way")
    assert env_id(T_INTERSECTION) == "isgmt/TIntersection-v0"
    assert env_id(ROUNDABOUT) == "isgmt/Roundabout-v0"
