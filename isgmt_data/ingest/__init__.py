"""Read, validate and write levelX drone recordings (inD, rounD, uniD, exiD).

Public API:

- :class:`Recording` — one recording as columns plus per-track offsets (the boundary type
  of this stage), :func:`read_recording`, :func:`write_recording`.
- :func:`discover_dataset` / :class:`DatasetInfo` — find the recordings under a root.
- :class:`Location`, :func:`get_location`, :func:`list_locations`,
  :func:`normalize_dataset` — the location registry.
- :data:`TRACKS_COLUMNS`, :data:`TRACKS_META_COLUMNS`, :data:`RECORDING_META_COLUMNS` —
  the published columns and their types.
- :class:`RecordingFormatError` and its subclasses — validation failures.
"""

from isgmt_data.ingest.locations import (
    BACKGROUND_SCALE,
    DATASETS,
    Location,
    get_location,
    list_locations,
    location_for_recording,
    normalize_dataset,
)

__all__ = [
    "BACKGROUND_SCALE",
    "DATASETS",
    "Location",
    "get_location",
    "list_locations",
    "location_for_recording",
    "normalize_dataset",
]
