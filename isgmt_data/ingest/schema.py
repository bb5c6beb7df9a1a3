"""The published columns of the three levelX CSV files, their types and units.

Declared types are used for parsing (no inference across files), validation and writing.
Integers (ids, frames) are ``int32`` in the tables; physical values are ``float64``.
"""

from __future__ import annotations

import pyarrow as pa

_I = pa.int32()
_F = pa.float64()
_S = pa.string()

#: ``XX_tracks.csv``: one row per track per frame, in published header order.
#: Units: xCenter/yCenter/width/length [m] (local frame, x right, y up), heading [deg]
#: in [0, 360) counter-clockwise from +x, velocities [m/s], accelerations [m/s²].
TRACKS_COLUMNS: dict[str, pa.DataType] = {
    "recordingId": _I,
    "trackId": _I,
    "frame": _I,
    "trackLifetime": _I,
    "xCenter": _F,
    "yCenter": _F,
    "heading": _F,
    "width": _F,
    "length": _F,
    "xVelocity": _F,
    "yVelocity": _F,
    "xAcceleration": _F,
    "yAcceleration": _F,
    "lonVelocity": _F,
    "latVelocity": _F,
    "lonAcceleration": _F,
    "latAcceleration": _F,
}

#: ``XX_tracksMeta.csv``: one row per track. width/length [m] (0 for VRUs).
TRACKS_META_COLUMNS: dict[str, pa.DataType] = {
    "recordingId": _I,
    "trackId": _I,
    "initialFrame": _I,
    "finalFrame": _I,
    "numFrames": _I,
    "width": _F,
    "length": _F,
    "class": _S,
}

#: ``XX_recordingMeta.csv`` (one row) as Python types. frameRate [Hz], speedLimit [m/s],
#: startTime [h], duration [s], lat/lonLocation [deg], x/yUtmOrigin [m] (UTM zone 32),
#: orthoPxToMeter [m/px]. ``exportVersion`` is optional.
RECORDING_META_COLUMNS: dict[str, type] = {
    "recordingId": int,
    "locationId": int,
    "frameRate": float,
    "speedLimit": float,
    "weekday": str,
    "startTime": float,
    "duration": float,
    "numTracks": int,
    "numVehicles": int,
    "numVRUs": int,
    "latLocation": float,
    "lonLocation": float,
    "xUtmOrigin": float,
    "yUtmOrigin": float,
    "orthoPxToMeter": float,
    "exportVersion": str,
}

#: recordingMeta columns that may be absent.
OPTIONAL_RECORDING_META: frozenset[str] = frozenset({"exportVersion"})

#: Misspellings found in format descriptions, mapped to the published name.
RECORDING_META_ALIASES: dict[str, str] = {"numVrus": "numVRUs"}

#: Columns that must be finite in every row (positions, heading, velocities).
FINITE_COLUMNS: tuple[str, ...] = (
    "xCenter",
    "yCenter",
    "heading",
    "xVelocity",
    "yVelocity",
    "lonVelocity",
    "latVelocity",
)

#: levelX road-user classes per dataset, and which of them are vulnerable road users
#: (zero width/length in the files). Motorcycles appear as ``bicycle`` in inD.
CLASSES: dict[str, tuple[str, ...]] = {
    "inD": ("car", "truck_bus", "pedestrian", "bicycle"),
    "rounD": ("car", "van", "truck", "bus", "trailer", "motorcycle", "bicycle", "pedestrian"),
    "uniD": ("car", "truck_bus", "pedestrian", "bicycle", "animal"),
    "exiD": ("car", "van", "truck", "bus", "trailer", "motorcycle"),
}
VRU_CLASSES: frozenset[str] = frozenset({"pedestrian", "bicycle", "motorcycle", "animal"})
VEHICLE_CLASSES: frozenset[str] = frozenset({"car", "truck_bus", "van", "truck", "bus", "trailer"})

#: File name suffixes of one recording (``07_tracks.csv`` …).
FILE_SUFFIXES: dict[str, str] = {
    "tracks": "_tracks.csv",
    "tracks_meta": "_tracksMeta.csv",
    "recording_meta": "_recordingMeta.csv",
    "background": "_background.png",
}


def recording_file(data_dir, recording_id: int, kind: str):
    """Path of one file of a recording: ``data_dir / f"{id:02d}{suffix}"``."""
    from pathlib import Path

    return Path(data_dir) / f"{int(recording_id):02d}{FILE_SUFFIXES[kind]}"


def to_numpy(col: pa.ChunkedArray | pa.Array):
    """A table column as a numpy array, zero-copy for single-chunk numeric columns without nulls."""
    if isinstance(col, pa.ChunkedArray):
        col = col.chunk(0) if col.num_chunks == 1 else col.combine_chunks()
    return col.to_numpy(zero_copy_only=False)
