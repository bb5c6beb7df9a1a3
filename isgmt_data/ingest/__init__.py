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

from isgmt_data.ingest.discover import DatasetInfo, discover_dataset
from isgmt_data.ingest.errors import (
    EmptyFileError,
    MalformedRowError,
    MissingColumnError,
    NonContiguousFramesError,
    NonFiniteValueError,
    NonNumericValueError,
    RecordingFormatError,
    RecordingIdMismatchError,
    TrackMetaInconsistentError,
    TrackMismatchError,
    TruncatedFileError,
)
from isgmt_data.ingest.load import read_recording
from isgmt_data.ingest.locations import (
    BACKGROUND_SCALE,
    DATASETS,
    Location,
    get_location,
    list_locations,
    location_for_recording,
    normalize_dataset,
)
from isgmt_data.ingest.recording import Recording
from isgmt_data.ingest.schema import (
    RECORDING_META_COLUMNS,
    TRACKS_COLUMNS,
    TRACKS_META_COLUMNS,
    VEHICLE_CLASSES,
    VRU_CLASSES,
)
from isgmt_data.ingest.writer import write_recording

__all__ = [
    "BACKGROUND_SCALE",
    "DATASETS",
    "RECORDING_META_COLUMNS",
    "TRACKS_COLUMNS",
    "TRACKS_META_COLUMNS",
    "VEHICLE_CLASSES",
    "VRU_CLASSES",
    "DatasetInfo",
    "EmptyFileError",
    "Location",
    "MalformedRowError",
    "MissingColumnError",
    "NonContiguousFramesError",
    "NonFiniteValueError",
    "NonNumericValueError",
    "Recording",
    "RecordingFormatError",
    "RecordingIdMismatchError",
    "TrackMetaInconsistentError",
    "TrackMismatchError",
    "TruncatedFileError",
    "discover_dataset",
    "get_location",
    "list_locations",
    "location_for_recording",
    "normalize_dataset",
    "read_recording",
    "write_recording",
]
