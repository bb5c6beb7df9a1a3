"""Registry of the levelX locations (inD, rounD, uniD, exiD) and name normalisation.

Every location of ``reference/levelx.md`` is listed with its ids, recording range, shape
and the numbers the reference gives; numbers it does not give are ``None``, never guessed.
Lookup is forgiving about spelling: case, umlauts written as ``ä``/``ae``/``a``, ``ß`` as
``ss``, spaces and punctuation do not matter, and the numeric ``locationId`` works too.
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass, field

from isgmt_data.errors import InputError
from isgmt_data.shapes import (
    CAMPUS,
    FOUR_WAY,
    HIGHWAY_RAMP,
    ROUNDABOUT,
    T_INTERSECTION,
    normalize_shape,
)

#: Canonical spelling of each supported dataset name.
DATASETS: tuple[str, ...] = ("inD", "rounD", "uniD", "exiD")

#: Scale-down factor ``s`` of each dataset's background image relative to the full-size
#: ortho image: pixel = (x / orthoPxToMeter, -y / orthoPxToMeter) / s. exiD ≤ 2.0 uses 6
#: (2.1 uses 1).
BACKGROUND_SCALE: dict[str, float] = {"inD": 12.0, "rounD": 10.0, "exiD": 6.0, "uniD": 2.0}

#: 50 km/h in m/s, the speed limit at the inD sites.
_KMH50 = 50.0 / 3.6


def normalize_dataset(name: str) -> str:
    """Canonical dataset name from any capitalisation (``"ind"`` → ``"inD"``).

    Parameters
    ----------
    name : str
        Dataset name, case-insensitive; a folder name such as ``inD-dataset-v1.1`` is
        accepted as well.

    Returns
    -------
    str
        One of :data:`DATASETS`.

    Raises
    ------
    InputError
        When the name is not a supported levelX dataset.
    """
    if not isinstance(name, str):
        raise InputError(f"dataset must be a string such as 'inD', got {name!r}")
    key = name.strip().casefold()
    key = re.sub(r"-dataset.*$", "", key)
    for ds in DATASETS:
        if key == ds.casefold():
            return ds
    hint = " (highD is a different format and not supported)" if key == "highd" else ""
    raise InputError(
        f"unknown dataset {name!r}{hint}; use one of {', '.join(DATASETS)} (case-insensitive)"
    )


def _fold(text: str) -> str:
    """Spelling-insensitive key: case, umlauts (ä/ae/a), ß/ss and punctuation folded away."""
    s = text.casefold()  # also turns ß into ss
    # Umlauts typed as digraphs (ae, oe, ue) and as bare vowels must meet: fold digraphs
    # first, then drop the diaeresis, so "Neuköllner", "Neukoellner", "neukollner" agree.
    s = s.replace("ae", "a").replace("oe", "o").replace("ue", "u")
    s = unicodedata.normalize("NFKD", s)
    s = "".join(c for c in s if not unicodedata.combining(c))
    return re.sub(r"[^0-9a-z]+", "", s)


@dataclass(frozen=True)
class Location:
    """One recording site of a levelX dataset.

    Attributes
    ----------
    dataset : str
        Canonical dataset name (``inD``, ``rounD``, ``uniD``, ``exiD``).
    location_id : int
        ``locationId`` of the recordingMeta files.
    name : str
        Site name as published (with umlauts), e.g. ``"Heckstraße"``.
    slug : str
        ASCII identifier used in file names and on the command line, e.g. ``heckstrasse``.
    aliases : tuple of str
        Further accepted names (paper names such as ``"T-intersection #1"``, bus-company
        names such as ``aseag``). Lookup folds case, umlauts and punctuation.
    recording_ids : tuple of int or None
        Recording ids recorded here, ``None`` when not known.
    shape : str
        The road layout, one of :data:`isgmt_data.shapes.SHAPES` (``"t-intersection"``,
        ``"4-way"``, ``"roundabout"``, ``"campus"``, ``"highway ramp"``); an alias such
        as ``"T"`` is normalised on construction.
    ortho_px_to_meter : float or None
        Size of one pixel of the full-size ortho image [m/px].
    centre_xy : tuple of float or None
        Approximate scene centre in the local frame [m] (x right, y up; y mostly negative).
    utm_origin : tuple of float or None
        Approximate UTM zone 32 origin ``(xUtmOrigin, yUtmOrigin)`` [m].
    speed_limit : float or None
        Posted speed limit [m/s].
    city : str
        Town of the site.
    paper_name : str or None
        Name used in the IS-guided meta-training paper, when the paper uses the site.
    notes : str
        Caveats (construction maps, radii, ...).
    """

    dataset: str
    location_id: int
    name: str
    slug: str
    aliases: tuple[str, ...] = ()
    recording_ids: tuple[int, ...] | None = None
    shape: str = ""
    ortho_px_to_meter: float | None = None
    centre_xy: tuple[float, float] | None = None
    utm_origin: tuple[float, float] | None = None
    speed_limit: float | None = None
    city: str = ""
    paper_name: str | None = None
    notes: str = ""
    _keys: frozenset[str] = field(default=frozenset(), repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "shape", normalize_shape(self.shape))
        names = (self.name, self.slug, self.city and f"{self.name} {self.city}", *self.aliases)
        keys = {_fold(n) for n in names if n}
        if self.paper_name:
            keys.add(_fold(self.paper_name))
        object.__setattr__(self, "_keys", frozenset(keys))

    @property
    def background_scale(self) -> float:
        """Scale-down factor of the dataset's background image (see :data:`BACKGROUND_SCALE`)."""
        return BACKGROUND_SCALE[self.dataset]

    def matches(self, name_or_id: str | int) -> bool:
        """Whether ``name_or_id`` names this location (same rules as :func:`get_location`)."""
        if isinstance(name_or_id, bool):
            return False
        if isinstance(name_or_id, int):
            return name_or_id == self.location_id
        text = str(name_or_id).strip()
        m = re.fullmatch(r"(?:location)?\s*0*(\d+)", text, flags=re.IGNORECASE)
        if m:
            return int(m.group(1)) == self.location_id
        return _fold(text) in self._keys


def _r(a: int, b: int) -> tuple[int, ...]:
    return tuple(range(a, b + 1))


# fmt: off
_LOCATIONS: tuple[Location, ...] = (
    # inD: four intersections in Aachen; orthoPxToMeter from the recordingMeta files.
    Location(
        dataset="inD", location_id=1, name="Bendplatz", slug="bendplatz",
        recording_ids=_r(7, 17), shape=FOUR_WAY, ortho_px_to_meter=0.0081464,
        centre_xy=(55.7, -32.8), speed_limit=_KMH50, city="Aachen",
        notes="recordings 11-17 have a construction-site map",
    ),
    Location(
        dataset="inD", location_id=2, name="Frankenburg", slug="frankenburg",
        recording_ids=_r(18, 29), shape=FOUR_WAY, ortho_px_to_meter=0.0081464,
        centre_xy=(47.4, -28.8), speed_limit=_KMH50, city="Aachen",
    ),
    Location(
        dataset="inD", location_id=3, name="Heckstraße", slug="heckstrasse",
        aliases=("t-intersection-1", "t1"), recording_ids=_r(30, 32), shape=T_INTERSECTION,
        ortho_px_to_meter=0.0081464, centre_xy=(40.1, -25.4),
        utm_origin=(300127.0, 5629091.0), speed_limit=_KMH50, city="Aachen",
        paper_name="T-intersection #1",
    ),
    Location(
        dataset="inD", location_id=4, name="Neuköllner Straße", slug="neukoellner",
        aliases=("aseag", "neukoellner strasse", "neuköllner str", "t-intersection-2", "t2"),
        recording_ids=_r(0, 6), shape=T_INTERSECTION, ortho_px_to_meter=0.0127,
        centre_xy=(143.3, -57.9), utm_origin=(297630.0, 5629917.0), speed_limit=_KMH50,
        city="Aachen", paper_name="T-intersection #2",
        notes="called 'aseag' in the official maps (the bus depot beside it)",
    ),
    # rounD: three roundabouts.
    Location(
        dataset="rounD", location_id=0, name="Neuweiler", slug="neuweiler",
        aliases=("roundabout-1", "r1"), recording_ids=_r(2, 23), shape=ROUNDABOUT,
        ortho_px_to_meter=0.01014, centre_xy=(81.0, -46.9),
        utm_origin=(301221.0, 5641501.0), city="Aachen", paper_name="Roundabout #1",
        notes="outer radius ≈ 25 m, inner radius ≈ 15.6 m; orthoPxToMeter approximate",
    ),
    Location(
        dataset="rounD", location_id=1, name="Kackertstraße", slug="kackertstrasse",
        recording_ids=(0,), shape=ROUNDABOUT, ortho_px_to_meter=0.0148,
        centre_xy=(115.5, -70.6), city="Aachen", notes="orthoPxToMeter approximate",
    ),
    Location(
        dataset="rounD", location_id=2, name="Thiergarten", slug="thiergarten",
        aliases=("roundabout-2", "r2", "alsdorf"), recording_ids=(1,), shape=ROUNDABOUT,
        ortho_px_to_meter=0.0136, centre_xy=(137.8, -61.1),
        utm_origin=(296310.0, 5639852.0), city="Alsdorf", paper_name="Roundabout #2",
        notes="orthoPxToMeter approximate",
    ),
    # uniD: one campus site; exiD: highway entries/exits. The reference gives no names or
    # numbers for them, so nothing is guessed: the recordingMeta files carry the numbers.
    Location(
        dataset="uniD", location_id=0, name="RWTH campus", slug="campus",
        aliases=("unid", "university"), shape=CAMPUS, city="Aachen",
        notes="numbers read from the recordingMeta files",
    ),
    *(
        Location(
            dataset="exiD", location_id=i, name=f"exiD location {i}", slug=f"exid-{i}",
            shape=HIGHWAY_RAMP, notes="numbers read from the recordingMeta files",
        )
        for i in range(7)
    ),
)
# fmt: on


def list_locations(dataset: str | None = None) -> tuple[Location, ...]:
    """All registered locations, optionally of one dataset.

    Parameters
    ----------
    dataset : str, optional
        Dataset name (case-insensitive); all datasets when omitted.

    Returns
    -------
    tuple of Location
        In registry order (by dataset, then locationId).
    """
    if dataset is None:
        return _LOCATIONS
    ds = normalize_dataset(dataset)
    return tuple(loc for loc in _LOCATIONS if loc.dataset == ds)


def get_location(dataset: str, name_or_id: str | int) -> Location:
    """Find a location by name, alias or ``locationId``.

    Parameters
    ----------
    dataset : str
        Dataset name, case-insensitive (``inD``, ``ind``, ``rounD``...).
    name_or_id : str or int
        ``"heckstrasse"``, ``"Heckstraße"``, ``"HECKSTRASSE"``, ``"T-intersection #1"``,
        ``3``, ``"3"``, ``"03"``, ``"aseag"``, ``"Neuköllner Straße"``...

    Returns
    -------
    Location

    Raises
    ------
    InputError
        When no location of ``dataset`` matches; the message lists the valid names.
    """
    ds = normalize_dataset(dataset)
    candidates = list_locations(ds)
    for loc in candidates:
        if loc.matches(name_or_id):
            return loc
    valid = ", ".join(f"{loc.slug} ({loc.location_id})" for loc in candidates)
    raise InputError(f"unknown {ds} location {name_or_id!r}; valid: {valid}")


def location_for_recording(dataset: str, recording_id: int) -> Location | None:
    """The location whose published recording range contains ``recording_id``, if known."""
    for loc in list_locations(dataset):
        if loc.recording_ids is not None and int(recording_id) in loc.recording_ids:
            return loc
    return None
