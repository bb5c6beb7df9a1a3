"""Location registry: names, aliases, umlaut spellings, ids, dataset names."""

import pytest

from isgmt_data.errors import InputError
from isgmt_data.ingest import get_location, list_locations, normalize_dataset


@pytest.mark.parametrize(
    "query",
    [
        "heckstrasse",
        "Heckstraße",
        "HECKSTRASSE",
        "heckstraße",
        "Heckstrasse, Aachen",
        "3",
        3,
        "03",
        "T-intersection #1",
        "t-intersection-1",
    ],
)
def test_heckstrasse_spellings(query):
    loc = get_location("inD", query)
    assert (loc.location_id, loc.slug, loc.name) == (3, "heckstrasse", "Heckstraße")


@pytest.mark.parametrize(
    "query",
    [
        "aseag",
        "ASEAG",
        "neukoellner",
        "Neuköllner Straße",
        "Neukoellner Strasse",
        "neukollner strasse",
        "Neuköllner Str.",
        "4",
        "T-intersection #2",
    ],
)
def test_neukoellner_spellings(query):
    assert get_location("ind", query).location_id == 4


@pytest.mark.parametrize(
    ("dataset", "query", "loc_id"),
    [
        ("rounD", "neuweiler", 0),
        ("round", "Kackertstraße", 1),
        ("ROUND", "kackertstrasse", 1),
        ("rounD", "Thiergarten", 2),
        ("rounD", "Roundabout #2", 2),
        ("inD", "Bendplatz", 1),
        ("inD", "frankenburg", 2),
    ],
)
def test_other_locations(dataset, query, loc_id):
    assert get_location(dataset, query).location_id == loc_id


def test_unknown_name_lists_valid_names():
    with pytest.raises(InputError) as exc:
        get_location("inD", "bogusplatz")
    msg = str(exc.value)
    for slug in ("bendplatz", "frankenburg", "heckstrasse", "neukoellner"):
        assert slug in msg
    with pytest.raises(InputError):
        get_location("inD", 9)
    with pytest.raises(InputError):  # a rounD name is not an inD location
        get_location("inD", "neuweiler")


def test_normalize_dataset():
    assert normalize_dataset("ind") == "inD"
    assert normalize_dataset("ROUND") == "rounD"
    assert normalize_dataset(" exid ") == "exiD"
    assert normalize_dataset("uniD") == "uniD"
    assert normalize_dataset("inD-dataset-v1.1") == "inD"
    with pytest.raises(InputError, match="highD"):
        normalize_dataset("highd")
    with pytest.raises(InputError):
        normalize_dataset("foo")


def test_registry_covers_reference_recordings():
    ind = list_locations("inD")
    ids = sorted(r for loc in ind for r in loc.recording_ids)
    assert ids == list(range(33))  # inD has recordings 00..32, each at one location
    rnd = sorted(r for loc in list_locations("rounD") for r in loc.recording_ids)
    assert rnd == list(range(24))
    assert get_location("inD", "aseag").ortho_px_to_meter == pytest.approx(0.0127)
    assert get_location("inD", 3).speed_limit == pytest.approx(50 / 3.6)
    assert get_location("rounD", 0).shape == "roundabout"
    assert get_location("inD", 1).shape == "4-way"
    assert all(
        loc.dataset in ("uniD", "exiD") for loc in list_locations() if loc.recording_ids is None
    )
    assert get_location("inD", 3).background_scale == 12
