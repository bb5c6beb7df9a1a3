"""Episode outcomes of the ego: the one definition of their codes and names.

The simulator writes the code into ``info["outcome"]`` (``int8``); evaluation, training
and reports read the names. Code 0 means the episode is still running; the three terminal
outcomes follow in report order.
"""

from __future__ import annotations

import numpy as np

#: Integer codes of ``info["outcome"]``.
RUNNING, SUCCESS, COLLISION, TIMEOUT = 0, 1, 2, 3

#: Name of each code, indexed by the code (``OUTCOME_NAMES[COLLISION] == "collision"``).
OUTCOME_NAMES: tuple[str, ...] = ("running", "success", "collision", "timeout")

#: The three terminal outcomes of an episode, in report order.
OUTCOMES: tuple[str, ...] = OUTCOME_NAMES[1:]

#: Code of each terminal outcome (``"running"`` is not an outcome and has none here).
OUTCOME_CODES: dict[str, int] = {name: code for code, name in enumerate(OUTCOME_NAMES) if code}


def outcome_names(codes: np.ndarray) -> np.ndarray:
    """Outcome strings (object array, same shape) of integer outcome codes."""
    return np.asarray(OUTCOME_NAMES, dtype=object)[np.asarray(codes, dtype=np.int64)]


__all__ = [
    "COLLISION", "OUTCOMES", "OUTCOME_CODES", "OUTCOME_NAMES", "RUNNING", "SUCCESS", "TIMEOUT",
    "outcome_names",
]
