"""Road layout shapes: the one vocabulary of site shapes and simulator scenario names.

A location's shape (``Location.shape`` of the ingest registry), a scene's kind
(``Scene.kind``) and a simulator scenario (``SimConfig.scenario``) are the same words:
the canonical names below. Everything a user types is folded to one of them by
:func:`normalize_shape` (case, spaces, hyphens and underscores do not matter, and a few
aliases such as ``"T"`` or ``"intersection"`` are accepted). The simulator has scenarios
for some of the shapes only (``isgmt_train.sim.config.SCENARIOS``).

Like :mod:`isgmt_data.behaviour` and :mod:`isgmt_data.idm` it sits below every stage
(``ingest``, the lowest that uses the words, included) and imports nothing heavy, so the
ingest registry, the scenes and the simulator all read the words from here.
"""

from __future__ import annotations

import re

from isgmt_data.errors import InputError

#: A minor road joining a main road from one side (inD Heckstraße, Neuköllner Straße).
T_INTERSECTION = "t-intersection"
#: Two roads crossing (inD Bendplatz, Frankenburg).
FOUR_WAY = "4-way"
#: A ring with arms (rounD).
ROUNDABOUT = "roundabout"
#: The uniD university campus.
CAMPUS = "campus"
#: A highway entry or exit (exiD).
HIGHWAY_RAMP = "highway ramp"

#: Every canonical shape name.
SHAPES: tuple[str, ...] = (T_INTERSECTION, FOUR_WAY, ROUNDABOUT, CAMPUS, HIGHWAY_RAMP)


def _fold(name: str) -> str:
    """Spelling-insensitive key: lower case, everything but letters and digits dropped."""
    return re.sub(r"[^0-9a-z]+", "", name.strip().casefold())


#: Accepted spellings, folded (see :func:`_fold`), and the shape each names.
_ALIASES: dict[str, str] = {
    **{_fold(s): s for s in SHAPES},
    "t": T_INTERSECTION,
    "tjunction": T_INTERSECTION,
    "intersection": T_INTERSECTION,
    "fourway": FOUR_WAY,
    "crossroads": FOUR_WAY,
    "ramp": HIGHWAY_RAMP,
}


def normalize_shape(name: str, allowed: tuple[str, ...] = SHAPES, *, what: str = "shape") -> str:
    """Canonical shape name from any accepted spelling.

    Parameters
    ----------
    name : str
        A shape or one of its aliases, e.g. ``"T"``, ``"T-intersection"``,
        ``"t_intersection"``, ``"Roundabout"``, ``"4-way"``.
    allowed : tuple of str
        The canonical names accepted here (default: all of :data:`SHAPES`); the
        simulator passes its scenarios.
    what : str
        What the name is, for the error message (``"scenario"`` in the simulator).

    Returns
    -------
    str
        One of ``allowed``.

    Raises
    ------
    InputError
        When the name is no shape, or a shape not in ``allowed``.
    """
    shape = _ALIASES.get(_fold(name)) if isinstance(name, str) else None
    if shape is None or shape not in allowed:
        raise InputError(f"unknown {what} {name!r}; use one of {', '.join(allowed)}")
    return shape


__all__ = [
    "CAMPUS", "FOUR_WAY", "HIGHWAY_RAMP", "ROUNDABOUT", "SHAPES", "T_INTERSECTION", "normalize_shape",
]
