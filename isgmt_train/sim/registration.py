"""Registers one gymnasium id per scenario, one world each.

``isgmt/TIntersection-v0`` and ``isgmt/Roundabout-v0``: the scenario name of
:data:`~isgmt_train.sim.config.SCENARIOS` in CamelCase.
"""

from __future__ import annotations

import gymnasium as gym

from isgmt_train.sim.config import SCENARIOS


def env_id(scenario: str) -> str:
    """The gymnasium id of a scenario (``"t-intersection"`` -> ``"isgmt/TIntersection-v0"``)."""
    return "isgmt/" + "".join(part[:1].upper() + part[1:] for part in scenario.split("-")) + "-v0"


for _scenario in SCENARIOS:
    _id = env_id(_scenario)
    if _id not in gym.registry:
        gym.register(
            id=_id,
            entry_point="isgmt_train.sim.single:IsgmtEnv",
            kwargs={"scenario": _scenario},
            disable_env_checker=True,  # our own tests run the checker; it is slow per make
        )
