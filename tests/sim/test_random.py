"""The per-world counter-based streams."""

from __future__ import annotations

import numpy as np

from isgmt_train.sim import _random


def test_uniform_at_matches_the_full_draw():
    keys = _random.world_keys(11, np.arange(50))
    counter = np.arange(50, dtype=np.uint64) * np.uint64(7)
    full = _random.uniform(keys, counter, 9)
    cols = np.random.default_rng(0).integers(0, 9, 50)
    np.testing.assert_array_equal(_random.uniform_at(keys, counter, cols), full[np.arange(50), cols])


def _splitmix_reference(x):
    """SplitMix64 in plain numpy uint64 arithmetic (the published finaliser)."""
    with np.errstate(over="ignore"):
        z = x + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))


def test_compiled_streams_match_a_plain_numpy_splitmix():
    x = np.random.default_rng(3).integers(0, 2**63, 200, dtype=np.uint64) * np.uint64(2)
    np.testing.assert_array_equal(_random.splitmix64(x), _splitmix_reference(x))
    keys = _random.world_keys(5, np.arange(20))
    counter = np.arange(20, dtype=np.uint64) << np.uint64(32)
    base = _splitmix_reference(keys ^ _splitmix_reference(counter))
    with np.errstate(over="ignore"):
        j = np.arange(1, 8, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15)
        bits = _splitmix_reference(base[:, None] + j[None, :])
    expect = (bits >> np.uint64(11)).astype(np.float64) / 2.0**53
    np.testing.assert_array_equal(_random.uniform(keys, counter, 7), expect)
    assert (expect >= 0).all() and (expect < 1).all()
