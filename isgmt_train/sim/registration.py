"""Registers ``isgmt/TIntersection-v0`` and ``isgmt/Roundabout-v0`` (one world each)."""

from __future__ import annotations

import gymnasium as gym

_IDS = {"isgmt/TIntersection-v0": "t-intersection", "isgmt/Roundabout-v0": "roundabout"}

for _id, _scenario in _IDS.items():
    if _id not in gym.registry:
        gym.register(
            id=_id,
            entry_point="isgmt_train.sim.single:IsgmtEnv",
            kwargs={"scenario": _scenario},
            disable_env_checker=True,  # our own tests run the checker; it is slow per make
        )
