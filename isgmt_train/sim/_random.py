"""Counter-based random numbers keyed by world: one independent stream per world.

Each world carries a 64-bit key (from the user's seed and the world's global index) and a
draw counter. A draw hashes (key, counter, j) with SplitMix64, so the numbers a world sees
depend only on its seed and index, never on how many worlds are batched together: the
same worlds split over several vector envs give the same rollouts. The hash is compiled
(numba, wrapping uint64 arithmetic) so that the step kernels draw from the same streams
as the vectorised functions here.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_ONE = np.uint64(1)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2**-53


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def mix(x):  # pragma: no cover
    """SplitMix64 finaliser of one uint64 (wrapping arithmetic)."""
    z = x + _GOLDEN
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def draw(key, counter, column):  # pragma: no cover
    """Entry ``column`` of draw ``counter`` of the stream ``key``: a uniform in [0, 1)."""
    base = mix(key ^ mix(counter))
    bits = mix(base + (np.uint64(column) + _ONE) * _GOLDEN)
    return np.float64(bits >> _S11) * _TO_UNIT


@njit(cache=True, nogil=True, error_model="numpy")
def _mix_array(x, out):  # pragma: no cover
    for n in range(x.shape[0]):
        out[n] = mix(x[n])


@njit(cache=True, nogil=True, error_model="numpy")
def _uniform(key, counter, n, out):  # pragma: no cover
    for w in range(key.shape[0]):
        for j in range(n):
            out[w, j] = draw(key[w], counter[w], j)


@njit(cache=True, nogil=True, error_model="numpy")
def _uniform_at(key, counter, column, out):  # pragma: no cover
    for w in range(key.shape[0]):
        out[w] = draw(key[w], counter[w], column[w])


def _u64(a) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.uint64)).reshape(-1)


def splitmix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser of uint64 arrays (wrapping arithmetic), same shape."""
    x = np.asarray(x, dtype=np.uint64)
    out = np.empty(x.size, np.uint64)
    _mix_array(_u64(x), out)
    return out.reshape(x.shape)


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
    key = _u64(key)
    out = np.empty((len(key), int(n)))
    _uniform(key, _u64(counter), int(n), out)
    return out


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
        other columns.
    """
    key = _u64(key)
    out = np.empty(len(key))
    _uniform_at(key, _u64(counter), np.ascontiguousarray(np.asarray(column, np.int64)).reshape(-1), out)
    return out


def normal_from_uniform(u1: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """Standard normals from two uniform arrays (Box–Muller), same shape."""
    return np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * np.pi * u2)


def step_uniforms(key: np.ndarray, episode: np.ndarray, t: np.ndarray, salt: np.uint64,
                  n: int) -> np.ndarray:
    """``n`` uniforms per world for one policy step, from a salted copy of the world stream.

    A policy that samples its actions (the ego, a learned social policy) draws here instead
    of from the simulator's own counter, so that sampling never shifts the traffic's draws:
    the numbers depend on (world key, ``salt``, episode, step) only, never on the batch.

    Parameters
    ----------
    key : ndarray of shape (n_worlds,), uint64
        The worlds' stream keys (``WorldState.key``).
    episode, t : ndarray of shape (n_worlds,), int
        Each world's episode counter and step within the episode.
    salt : uint64
        One constant per kind of draw (ego actions, social actions, ...).
    n : int
        Uniforms per world.

    Returns
    -------
    ndarray of shape (n_worlds, n), float64
        In [0, 1).
    """
    with np.errstate(over="ignore"):
        salted = splitmix64(_u64(key) ^ np.uint64(salt))
        counter = (_u64(episode) << np.uint64(32)) | _u64(t)
    return uniform(salted, counter, n)


def generator_for(key: int, counter: int) -> np.random.Generator:
    """A numpy Generator for one world and draw counter (for user sampler callables)."""
    return np.random.default_rng([int(key), int(counter)])
