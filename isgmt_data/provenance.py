"""Provenance helpers shared by every artifact writer: the package version, JSON of numpy values.

One home for what each output file records about how it was made (``betas.parquet``
metadata, ``kde.pkl``, the policy sidecars, reports), so the encodings cannot drift apart.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import PurePath
from typing import Any

import numpy as np


def package_version() -> str:
    """Version of the installed ``isgmt`` distribution (``isgmt_data.__version__``)."""
    from isgmt_data import __version__

    return __version__


def json_default(obj: Any) -> Any:
    """``json.dumps(default=...)`` hook: numpy scalars and arrays as Python values, paths as str.

    Raises
    ------
    TypeError
        For any other type, as ``json`` expects (nothing is silently stringified).
    """
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, PurePath):
        return os.fspath(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def file_sha256(path: str | os.PathLike[str]) -> str:
    """sha256 (hex) of a file's bytes, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def file_record(path: str | os.PathLike[str]) -> dict[str, str]:
    """How an artifact names an input file: ``{"name": file name, "sha256": hex}``.

    The file name and the hash, not the path: the same input gives the same record on
    every host and in every folder, so artifacts made from it hash the same.
    """
    return {"name": PurePath(os.fspath(path)).name, "sha256": file_sha256(path)}


def source_record(source: str | os.PathLike[str] | None) -> dict[str, str] | None:
    """How a sidecar records a ``--natural``-like option: a file by name + sha256, else the spec.

    Parameters
    ----------
    source : str or path-like or None
        A file (``kde.pkl``) or a closed-form spec (``normal:1.5,0.5``); None stays None
        (JSON null, not the string "None").

    Returns
    -------
    dict or None
        ``{"name", "sha256"}`` for an existing file, ``{"spec": text}`` otherwise.
    """
    if source is None:
        return None
    if os.path.isfile(source):
        return file_record(source)
    return {"spec": os.fspath(source)}


__all__ = ["file_record", "file_sha256", "json_default", "package_version", "source_record"]
