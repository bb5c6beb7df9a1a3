"""stable-baselines3 ``VecEnv`` adapter: SB3 trains on all batched worlds at once.

SB3 does not take a gymnasium ``VectorEnv``; this class implements SB3's own ``VecEnv``
(its eight abstract methods) over the same batched core. Episodes reset in the step
that ends them (SB3's convention): ``infos[i]["terminal_observation"]`` holds the last
observation, ``infos[i]["TimeLimit.truncated"]`` is True when the time limit (not a
collision or the goal) ended it, so SB3 bootstraps the value after a timeout.
``infos[i]["outcome"]`` / ``["beta"]`` / ``["episode"]`` (``r``, ``l``) are set at the
same step.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.scenarios import Layout
from isgmt_train.sim.vector_env import (
    BatchedEpisodes,
    observation_space,
    resolve_sim_social,
    social_sim_options,
)


class Sb3VecEnv(VecEnv):
    """SB3 ``VecEnv`` over ``num_envs`` batched worlds.

    Parameters
    ----------
    config : SimConfig
    num_envs : int
    seed : int, optional
        Run seed (``seed()`` / ``reset`` use it; world ``w`` draws from (seed, offset + w)).
    social : None, "scripted" or callable
    world_offset : int
    layout : Layout, optional
    """

    def __init__(self, config: SimConfig, num_envs: int, seed: int | None = None, social=None,
                 world_offset: int = 0, layout: Layout | None = None) -> None:
        self._b = BatchedEpisodes(config, num_envs, seed, social, world_offset, layout)
        self.config = config
        self.render_mode = "rgb_array"
        super().__init__(num_envs, observation_space(config), gym.spaces.Discrete(len(config.ego_speeds)))
        self._actions: np.ndarray | None = None
        self._base_seed = seed

    @property
    def state(self):
        """The current batched ``WorldState``."""
        return self._b.state

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next reset (one run seed; worlds derive their own streams)."""
        self._base_seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def reset(self):
        """Start every world; returns obs of shape (num_envs, obs_dim), float32."""
        obs = self._b.reset(self._base_seed)
        self._base_seed = None  # later resets continue the streams
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions (the step runs in :meth:`step_wait`)."""
        self._actions = np.asarray(actions)

    def step_wait(self):
        """Step every world: ``(obs, rewards, dones, infos)`` in SB3's conventions."""
        obs, reward, term, trunc, ended, done, final_obs, _ = self._b.step(self._actions)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for w in np.flatnonzero(done):
            d = infos[w]
            d["terminal_observation"] = final_obs[w]
            d["TimeLimit.truncated"] = bool(trunc[w])
            d["outcome"] = ended["outcome"][w]
            d["beta"] = float(ended["beta"][w])
            d["episode"] = {"r": float(ended["episode_return"][w]), "l": int(ended["episode_length"][w])}
            if "vehicle_betas" in ended:
                d["vehicle_betas"] = ended["vehicle_betas"][w]
        return obs, reward, done, infos

    def close(self) -> None:
        """Nothing to release."""

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The attribute of the (shared) env, once per requested index."""
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute (the worlds share one env object)."""
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call a method of the shared env, once per requested index."""
        return [getattr(self, method_name)(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """No gymnasium wrappers inside: always False."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """RGB frame of each world (rendering is slow: for a few worlds only)."""
        from isgmt_train.sim.render import render_frame

        return [render_frame(self._b.state, world=w) for w in range(self.num_envs)]


def make_sb3_env(scenario: str = "t-intersection", num_envs: int = 256, seed: int | None = None,
                 beta: Any = 1.0, social: Any = "scripted", beta_mode: str = "scenario",
                 *, world_offset: int = 0, **config: Any) -> Sb3VecEnv:
    """An :class:`Sb3VecEnv` (same arguments as ``make_vector_env``, a learned policy's own ``sim_options`` too)."""
    social = resolve_sim_social(social)
    cfg = SimConfig.from_kwargs(scenario=scenario, beta=beta,
                                beta_mode=beta_mode, **{**social_sim_options(social), **config})
    return Sb3VecEnv(cfg, num_envs, seed=seed, social=social, world_offset=world_offset)
