"""Find the recordings of a levelX dataset under a folder.

Accepted roots: the dataset folder (``inD-dataset-v1.1/``, holding ``data/``), its
``data/`` folder, or a folder holding exactly one dataset folder. The dataset and version
come from the folder name ``<dataset>-dataset-v<major>.<minor>``; when no folder says it,
the dataset is inferred from the (recordingId, locationId) pairs of the recordingMeta
files and the location registry.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from isgmt_data.errors import InputError, MissingInputError
from isgmt_data.ingest.locations import DATASETS, list_locations, normalize_dataset

_TRACKS_RE = re.compile(r"^(\d+)_tracks\.csv$")
_ROOT_RE = re.compile(r"^(?P<ds>[A-Za-z]+)-dataset-v(?P<ver>\d+\.\d+)", re.IGNORECASE)
#: Map folder names used by the different dataset versions, most specific first.
_MAP_DIRS = ("maps/lanelets", "maps/lanelet2", "maps", "lanelets", "lanelet2", "lanelet")


@dataclass(frozen=True)
class DatasetInfo:
    """What :func:`discover_dataset` found.

    Attributes
    ----------
    dataset : str or None
        Canonical dataset name (``inD``…), None when it cannot be told.
    version : str or None
        ``"1.1"`` from the folder name; None when the folder does not say.
    root : Path
        The dataset folder (parent of ``data/``).
    data_dir : Path
        Folder holding the ``XX_*.csv`` files.
    recording_ids : tuple of int
        Recordings with a tracks file, ascending.
    location_ids : dict of int to int
        recordingId → locationId from each recordingMeta file (absent when unreadable).
    map_dir : Path or None
        Lanelet map folder, when there is one.
    """

    dataset: str | None
    version: str | None
    root: Path
    data_dir: Path
    recording_ids: tuple[int, ...]
    location_ids: dict[int, int] = field(default_factory=dict)
    map_dir: Path | None = None

    def recordings_at(self, location_id: int) -> tuple[int, ...]:
        """Recording ids recorded at ``location_id``."""
        return tuple(r for r in self.recording_ids if self.location_ids.get(r) == location_id)


def _recording_ids(folder: Path) -> list[int]:
    try:
        names = os.listdir(folder)
    except OSError:
        return []
    return sorted({int(m.group(1)) for n in names if (m := _TRACKS_RE.match(n))})


def _read_location_id(path: Path) -> int | None:
    """locationId of one recordingMeta file (cheap: header + first row only)."""
    try:
        with path.open(encoding="utf-8-sig") as fh:
            header = fh.readline().strip().split(",")
            row = fh.readline().strip().split(",")
        return int(float(row[header.index("locationId")]))
    except (OSError, ValueError, IndexError):
        return None


def _find_data_dir(root: Path) -> Path:
    if _recording_ids(root):
        return root
    if _recording_ids(root / "data"):
        return root / "data"
    children = [c for c in sorted(root.iterdir()) if c.is_dir()] if root.is_dir() else []
    found = [c / "data" for c in children if _recording_ids(c / "data")]
    found += [c for c in children if _recording_ids(c)]
    if len(found) == 1:
        return found[0]
    if len(found) > 1:
        raise InputError(
            f"{root}: holds several datasets ({', '.join(str(f.relative_to(root)) for f in found)}); "
            "point at one of them"
        )
    raise InputError(
        f"{root}: no levelX recordings found (expected data/XX_tracks.csv under the dataset "
        "folder, e.g. inD-dataset-v1.1/data/00_tracks.csv)"
    )


def _infer_dataset(location_ids: dict[int, int]) -> str | None:
    """The one dataset whose registry agrees with every (recordingId, locationId) pair."""
    if not location_ids:
        return None
    fits = []
    for ds in DATASETS:
        table = {r: loc.location_id for loc in list_locations(ds) for r in loc.recording_ids or ()}
        if table and all(table.get(r) == lid for r, lid in location_ids.items()):
            fits.append(ds)
    return fits[0] if len(fits) == 1 else None


def discover_dataset(root: str | os.PathLike[str]) -> DatasetInfo:
    """Find a dataset's recordings, name, version and map folder.

    Parameters
    ----------
    root : path-like
        Dataset folder, its ``data/`` folder, or a folder holding one dataset folder.

    Returns
    -------
    DatasetInfo

    Raises
    ------
    MissingInputError
        ``root`` does not exist.
    InputError
        No recordings, or several dataset folders, under ``root``.
    """
    root = Path(root).expanduser()
    if not root.exists():
        raise MissingInputError(f"{root}: no such folder")
    if root.is_file():
        raise InputError(f"{root}: is a file; pass the dataset folder (or use the file directly)")
    data_dir = _find_data_dir(root)
    ds_root = data_dir.parent if data_dir.name == "data" else data_dir
    ids = tuple(_recording_ids(data_dir))
    locs = {}
    for r in ids:
        lid = _read_location_id(data_dir / f"{r:02d}_recordingMeta.csv")
        if lid is not None:
            locs[r] = lid
    dataset = version = None
    for folder in (ds_root, data_dir, *ds_root.parents[:2]):
        m = _ROOT_RE.match(folder.name)
        if m:
            try:
                dataset = normalize_dataset(m.group("ds"))
            except InputError:
                continue
            version = m.group("ver")
            break
    if dataset is None:
        dataset = _infer_dataset(locs)
    map_dir = next((ds_root / d for d in _MAP_DIRS if (ds_root / d).is_dir()), None)
    return DatasetInfo(
        dataset=dataset,
        version=version,
        root=ds_root,
        data_dir=data_dir,
        recording_ids=ids,
        location_ids=locs,
        map_dir=map_dir,
    )
