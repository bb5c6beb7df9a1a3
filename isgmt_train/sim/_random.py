"""Counter-based random numbers keyed by world: one independent stream per world.

Each world carries a 64-bit key (from the user's seed and the world's global index) and a
draw counter. A draw hashes (key, counter, j) with SplitMix64, so the numbers a world sees
depend only on its seed and index, never on how many worlds are batched together: the
same worlds split over several vector envs give the same rollouts. All of it is plain
uint64 array arithmetic, vectorised over worlds.
"""

from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)


def splitmix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser of uint64 arrays (wrapping arithmetic), same shape."""
    with np.errstate(over="ignore"):
        z = x + _GOLDEN
        z = (z ^ (z >> _S30)) * _M1
        z = (z ^ (z >> _S27)) * _M2
        return z ^ (z >> _S31)


def world_keys(seed: int, world_index: np.ndarray) -> np.ndarray:
    """Keys of shape ``world_index.shape`` (uint64) for worlds of a seeded run."""
    s = splitmix64(np.asarray([seed & 0xFFFFFFFFFFFFFFFF], dtype=np.uint64))
    with np.errstate(over="ignore"):
        return splitmix64(s ^ splitmix64(np.asarray(world_index, dtype=np.uint64) + _GOLDEN))


def uniform(key: np.ndarray, counter: np.ndarray, n: int) -> np.ndarray:
    """``n`` uniforms in [0, 1) per world from draw ``counter``.

    Parameters
    ----------
    key, counter : ndarray of shape (n_worlds,), uint64
    n : int

    Returns
    -------
    ndarray of shape (n_worlds, n), float64
    """
    with np.errstate(over="ignore"):
        base = splitmix64(key ^ splitmix64(counter))
        j = np.arange(1, n + 1, dtype=np.uint64) * _GOLDEN
        bits = splitmix64(base[:, None] + j[None, :])
    return (bits >> _S11).astype(np.float64) * (1.0 / 9007199254740992.0)


def uniform_at(key: np.ndarray, counter: np.ndarray, column: np.ndarray) -> np.ndarray:
    """Single entries of :func:`uniform`: ``uniform(key, counter, n)[:, column]`` per row.

    Parameters
    ----------
    key, counter, column : ndarray of shape (m,), uint64 / uint64 / int
        Rows' streams and draw counters, and the column wanted from each (``< n``).

    Returns
    -------
    ndarray of shape (m,), float64
        Bit-identical to the matching entries of :func:`uniform`, without drawing the
        other columns (the step's spawn draws need them only for the rare arrivals).
    """
    with np.errstate(over="ignore"):
        base = splitmix64(key ^ splitmix64(counter))
        j = (np.asarray(column).astype(np.uint64) + np.uint64(1)) * _GOLDEN
        bits = splitmix64(base + j)
    return (bits >> _S11).astype(np.float64) * (1.0 / 9007199254740992.0)


def normal_from_uniform(u1: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """Standard normals from two uniform arrays (Box–Muller), same shape."""
    return np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * np.pi * u2)


def generator_for(key: int, counter: int) -> np.random.Generator:
    """A numpy Generator for one world and draw counter (for user sampler callables)."""
    return np.random.default_rng([int(key), int(counter)])
