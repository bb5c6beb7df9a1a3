"""One world as a plain ``gymnasium.Env`` (for ``gymnasium.make`` and checkers).

Training should use the batched envs; this class is the one-world face of the same core.
``reset(seed=s)`` starts world 0 of run ``s``, so it matches world 0 of a vector env
seeded with ``s``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from isgmt_train.sim import core
from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.outcomes import outcome_names
from isgmt_train.sim.vector_env import observation_space


class IsgmtEnv(gym.Env):
    """A single simulated world.

    Parameters
    ----------
    scenario : {"t-intersection", "roundabout"}
    render_mode : {"rgb_array"} or None
    social : "scripted" or callable
    **config
        :class:`SimConfig` fields (``beta``, ``beta_mode``, ``n_social``, …).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, scenario: str = "t-intersection", render_mode: str | None = None,
                 social: Any = "scripted", **config: Any) -> None:
        self.config = SimConfig.from_kwargs(scenario=scenario, **config)
        self.render_mode = render_mode
        self.social = None if social in (None, "scripted") else social
        self.observation_space = observation_space(self.config)
        self.action_space = gym.spaces.Discrete(len(self.config.ego_speeds))
        self.state = None
        self._seed: int | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; returns ``(obs (obs_dim,) float32, info)``."""
        super().reset(seed=seed)
        if seed is not None or self.state is None:
            # no seed: derive one from the env's generator, so reset() stays reproducible
            s = seed if seed is not None else int(self.np_random.integers(1 << 62))
            self.state = core.reset(self.config, s, 1)
        else:
            self.state = core.reset_worlds(self.state, np.ones(1, bool))
        return core.ego_observation(self.state)[0], {"beta": float(self.state.world_beta[0])}

    def step(self, action):
        """One policy step: ``(obs, reward, terminated, truncated, info)``."""
        st, r, te, tr, info = core.step(self.state, np.asarray([int(action)]), self.social)
        self.state = st
        out = {"outcome": str(outcome_names(info["outcome"])[0]),
               "beta": float(st.world_beta[0])}
        return core.ego_observation(st)[0], float(r[0]), bool(te[0]), bool(tr[0]), out

    def render(self):
        """RGB frame (H, W, 3) uint8."""
        from isgmt_train.sim.render import render_frame

        return render_frame(self.state, world=0)
