"""Derived seeds: one run seed, an independent stream per purpose (β draws, worlds, rounds)."""

from __future__ import annotations

import numpy as np

__all__ = ["subseed"]


def subseed(seed: int, *keys: int) -> int:
    """A 31-bit seed derived from the run seed and integer keys (iteration, purpose).

    Parameters
    ----------
    seed : int
        The run seed.
    *keys : int
        What the stream is for (e.g. CEIS round ``k`` and a purpose code).

    Returns
    -------
    int
        In ``[0, 2**31)``: 31 bits because SB3 seeds numpy's legacy global generator,
        which takes < 2**32.
    """
    state = np.random.SeedSequence([int(seed), *map(int, keys)]).generate_state(1, np.uint32)
    return int(state[0] >> np.uint32(1))
