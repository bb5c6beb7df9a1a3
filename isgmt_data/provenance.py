"""Provenance helpers shared by every artifact writer: the package version, JSON of numpy values.

One home for what each output file records about how it was made (``betas.parquet``
metadata, ``kde.pkl``, the policy sidecars, reports), so the encodings cannot drift apart.
"""

from __future__ import annotations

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


__all__ = ["json_default", "package_version"]
