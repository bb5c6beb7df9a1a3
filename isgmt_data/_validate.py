"""Scalar argument checks shared by the estimators and samplers (one-line InputErrors)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from isgmt_data.errors import InputError


def check_int(name: str, value: Any, minimum: int = 0) -> int:
    """``value`` as an int ≥ ``minimum`` (bools refused), else :class:`InputError`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_finite(name: str, value: Any) -> float:
    """``value`` as a finite float, else :class:`InputError`."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise InputError(f"{name} must be finite, got {value!r}")
    return v


def check_positive(name: str, value: Any) -> float:
    """``value`` as a finite float > 0, else :class:`InputError`."""
    v = check_finite(name, value)
    if not v > 0:
        raise InputError(f"{name} must be > 0, got {value!r}")
    return v
