"""What ``isgmt-data inspect`` reports about recordings, as plain JSON-ready data."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from isgmt_data.errors import InputError
from isgmt_data.ingest.discover import discover_dataset
from isgmt_data.ingest.errors import RecordingFormatError
from isgmt_data.ingest.load import read_recording
from isgmt_data.ingest.locations import get_location
from isgmt_data.ingest.reader import resolve_recording
from isgmt_data.ingest.recording import Recording
from isgmt_data.ingest.tracks import parked_mask, vehicle_mask


def summarize_recording(rec: Recording, dataset: str | None = None) -> dict[str, Any]:
    """Summary of one recording.

    Parameters
    ----------
    rec : Recording
    dataset : str, optional
        Dataset name, to name the location from the registry.

    Returns
    -------
    dict
        ``recordingId``, ``locationId``, ``location`` (name or None), ``locationSlug``,
        ``duration`` [s], ``frames`` (frames spanned), ``frameRate`` [Hz], ``numTracks``,
        ``numRows``, ``classes`` (class → count), ``vehicles``, ``movingVehicles``,
        ``parkedVehicles``, ``warnings``.
    """
    loc = None
    if dataset is not None:
        try:
            loc = get_location(dataset, rec.location_id)
        except InputError:
            loc = None
    cls = rec.meta_column("class").astype(str)
    names, counts = np.unique(cls, return_counts=True)
    veh = vehicle_mask(rec)
    parked = parked_mask(rec) & veh
    frames = rec.column("frame")
    return {
        "recordingId": rec.recording_id,
        "locationId": rec.location_id,
        "location": loc.name if loc else None,
        "locationSlug": loc.slug if loc else None,
        "duration": float(rec.recording_meta.get("duration", 0.0)),
        "frames": int(frames.max() - frames.min() + 1) if len(frames) else 0,
        "frameRate": rec.frame_rate,
        "numTracks": rec.n_tracks,
        "numRows": rec.n_rows,
        "classes": {str(n): int(c) for n, c in zip(names, counts, strict=True)},
        "vehicles": int(veh.sum()),
        "movingVehicles": int((veh & ~parked).sum()),
        "parkedVehicles": int(parked.sum()),
        "warnings": list(rec.warnings),
    }


def inspect_path(
    path: str | os.PathLike[str], *, on_progress: Callable[[int, int], None] | None = None
) -> dict[str, Any]:
    """Summaries of every recording under a dataset root, or of one recording file.

    Parameters
    ----------
    path : path-like
        Dataset folder / ``data/`` folder / parent of a dataset folder, or a file of one
        recording (``07_tracks.csv``…).
    on_progress : callable, optional
        Called as ``on_progress(done, total)`` after each recording.

    Returns
    -------
    dict
        ``root``, ``dataset``, ``version``, ``recordings`` (list of
        :func:`summarize_recording` dicts), ``errors`` (list of ``{recordingId,
        error}`` for recordings that failed validation), ``totals``.
    """
    p = Path(path).expanduser()
    if p.is_file():
        folder, rid = resolve_recording(p, None)
        try:
            info = discover_dataset(folder)
            dataset, version, root = info.dataset, info.version, info.root
        except InputError:
            dataset, version, root = None, None, folder
        ids: tuple[int, ...] = (rid,)
    else:
        info = discover_dataset(p)
        folder, dataset, version, root = info.data_dir, info.dataset, info.version, info.root
        ids = info.recording_ids
    recs, errors = [], []
    for k, rid in enumerate(ids):
        try:
            rec = read_recording(folder, rid, background=False)
            recs.append(summarize_recording(rec, dataset))
        except (RecordingFormatError, FileNotFoundError) as exc:
            errors.append({"recordingId": rid, "error": " ".join(str(exc).split())})
        if on_progress:
            on_progress(k + 1, len(ids))
    classes: dict[str, int] = {}
    for r in recs:
        for c, n in r["classes"].items():
            classes[c] = classes.get(c, 0) + n
    totals = {
        "recordings": len(recs),
        "duration": float(sum(r["duration"] for r in recs)),
        "numTracks": int(sum(r["numTracks"] for r in recs)),
        "movingVehicles": int(sum(r["movingVehicles"] for r in recs)),
        "classes": dict(sorted(classes.items())),
    }
    return {
        "root": str(root),
        "dataset": dataset,
        "version": version,
        "recordings": recs,
        "errors": errors,
        "totals": totals,
    }
