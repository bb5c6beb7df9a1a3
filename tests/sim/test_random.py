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
