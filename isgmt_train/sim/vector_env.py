"""Gymnasium 1.x vector environment over the batched core (all worlds stepped together).

Autoreset mode: ``SAME_STEP``. When a world's episode ends, the step that ended it
returns the *first observation of the next episode* and puts the last observation of the
finished one in ``infos["final_obs"]``. Why this and not gymnasium's default NEXT_STEP:
the batched core resets finished worlds in the same array operation, so no world wastes
a step (NEXT_STEP would spend one no-op step per episode in every world, a ~0.5–1 %
throughput loss and a masking burden for the learner), and it is exactly the convention
stable-baselines3 expects (``terminal_observation``), so the SB3 adapter shares it.

Infos (dict of arrays, each with a boolean ``_key`` mask of the worlds it holds for):
``outcome`` (``"success"``/``"collision"``/``"timeout"``), ``beta`` (the world's
scenario-level β; NaN in per-vehicle mode), ``vehicle_betas`` (per-vehicle mode: the βs
of the social vehicles that appeared, an object array of 1-d arrays),
``episode_return``, ``episode_length`` (policy steps) and ``final_obs``, all at the step
an episode ends.
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from isgmt_data.errors import InputError
from isgmt_train.sim import core
from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.outcomes import outcome_names
from isgmt_train.sim.scenarios import Layout, layout_for
from isgmt_train.sim.state import WorldState


def resolve_sim_social(social: Any) -> Any:
    """The ``social`` argument of :func:`core.step` for a vector env's ``social``.

    None / ``"scripted"``: the scripted model (None); a path (str or ``os.PathLike``) of
    a social policy file: its :class:`~isgmt_train.sim.learned_social.LearnedSocial`
    (deterministic); anything else (a ``LearnedSocial``, a callable ``state ->
    SocialCommand``) as given.
    """
    if social is None or (isinstance(social, str) and social.strip().lower() == "scripted"):
        return None
    if isinstance(social, (str, os.PathLike)):
        from isgmt_train.sim.learned_social import load_social_policy

        return load_social_policy(social)
    if not callable(social):
        raise InputError(f"social must be 'scripted', the path of a social policy file, a LearnedSocial "
                         f"or a callable state -> SocialCommand; got {type(social).__name__}")
    return social


def social_sim_options(social: Any) -> dict[str, Any]:
    """The :class:`SimConfig` options a learned social policy was trained in ({} if none).

    A policy file's sidecar records them (``social.json`` ``sim_options``, e.g.
    ``{"diverge_leaders": True}``); the worlds it drives in use them too, so its vehicles
    meet the dynamics they learned. The scripted model, a callable and a policy trained on
    the defaults give {}. Options the caller passes explicitly win over these.
    """
    meta = getattr(social, "meta", None)
    return dict((meta or {}).get("sim_options") or {})


def observation_space(config: SimConfig) -> gym.spaces.Box:
    """Box of one world's ego observation (float32, see ``core.ego_observation``)."""
    n = core.ego_observation_size(config)
    return gym.spaces.Box(low=-core.OBS_BOUND, high=core.OBS_BOUND, shape=(n,), dtype=np.float32)


class BatchedEpisodes:
    """Shared plumbing of the vector envs: the state, episode counters and end-of-episode infos."""

    def __init__(self, config: SimConfig, num_envs: int, seed: int | None, social: Any,
                 world_offset: int, layout: Layout | None) -> None:
        if num_envs < 1:
            raise InputError(f"num_envs must be >= 1, got {num_envs}")
        self.config = config
        self.num_envs = int(num_envs)
        self.seed_ = seed
        self.social = resolve_sim_social(social)
        self.world_offset = int(world_offset)
        self.layout = layout if layout is not None else layout_for(config)
        self.state: WorldState | None = None
        self._ret = np.zeros(self.num_envs)
        self._len = np.zeros(self.num_envs, np.int64)

    def reset(self, seed: int | None) -> np.ndarray:
        if seed is not None:
            self.seed_ = int(seed)
        if self.seed_ is None:
            self.seed_ = int(np.random.SeedSequence().entropy % (1 << 63))
        self.state = core.reset(self.config, self.seed_, self.num_envs,
                                world_offset=self.world_offset, layout=self.layout)
        self._ret[:] = 0.0
        self._len[:] = 0
        return core.ego_observation(self.state)

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict, np.ndarray]:
        if self.state is None:
            raise InputError("call reset() before step()")
        st, reward, term, trunc, info = core.step(self.state, actions, self.social)
        self._ret += reward
        self._len += 1
        done = term | trunc
        ended: dict[str, Any] = {}
        final_obs = None
        if done.any():
            idx = np.flatnonzero(done)
            final_obs = np.zeros((self.num_envs, core.ego_observation_size(self.config)), np.float32)
            final_obs[idx] = core.ego_observation(st.take(idx))  # only the finished worlds
            ended = {
                "outcome": outcome_names(info["outcome"]),
                "beta": st.world_beta.copy(),
                "episode_return": self._ret.copy(),
                "episode_length": self._len.copy(),
            }
            if self.config.beta_mode == "vehicle":
                P = st.beta_pool.shape[1]
                vb = np.empty(self.num_envs, dtype=object)
                for w in np.flatnonzero(done):
                    n = int(st.n_spawned[w])
                    vb[w] = st.beta_pool[w, np.arange(n) % P].copy()
                ended["vehicle_betas"] = vb
            st = core.reset_worlds(st, done, consume=True)  # st is dropped here
            self._ret[done] = 0.0
            self._len[done] = 0
        self.state = st
        return core.ego_observation(st), reward, term, trunc, ended, done, final_obs, info


class IsgmtVectorEnv(VectorEnv):
    """``num_envs`` worlds of one scenario as a gymnasium ``VectorEnv`` (SAME_STEP autoreset).

    Parameters
    ----------
    config : SimConfig
    num_envs : int
    seed : int, optional
        Default seed of the first ``reset`` (``reset(seed=...)`` overrides it).
    social : None, "scripted", path, LearnedSocial or callable
        Social policy: the scripted model, a social policy file (loaded with
        :func:`~isgmt_train.sim.learned_social.load_social_policy`), a learned policy, or
        ``state -> SocialCommand`` (see :func:`resolve_sim_social`).
    world_offset : int
        Global index of the first world (to split one seeded set of worlds over envs).
    layout : Layout, optional
        Compiled geometry (default: from ``config``).
    render_mode : {"rgb_array"} or None
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"]}

    def __init__(self, config: SimConfig, num_envs: int, seed: int | None = None, social=None,
                 world_offset: int = 0, layout: Layout | None = None,
                 render_mode: str | None = None) -> None:
        self._b = BatchedEpisodes(config, num_envs, seed, social, world_offset, layout)
        self.config = config
        self.num_envs = self._b.num_envs
        self.render_mode = render_mode
        self.single_observation_space = observation_space(config)
        self.single_action_space = gym.spaces.Discrete(len(config.ego_speeds))
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    @property
    def state(self) -> WorldState | None:
        """The current batched :class:`WorldState`."""
        return self._b.state

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start every world; returns ``(obs (num_envs, obs_dim) float32, infos {})``."""
        if isinstance(seed, (list, tuple)):
            seed = seed[0]
        if seed is not None:
            self._np_random, _ = gym.utils.seeding.np_random(seed)
        return self._b.reset(seed), {}

    def step(self, actions):
        """Step every world; see the module docstring for the infos."""
        obs, reward, term, trunc, ended, done, final_obs, _ = self._b.step(actions)
        infos: dict[str, Any] = {}
        if done.any():
            for k, v in ended.items():
                infos[k] = v
                infos["_" + k] = done.copy()
            fo = np.empty(self.num_envs, dtype=object)
            for w in np.flatnonzero(done):
                fo[w] = final_obs[w]
            infos["final_obs"] = fo
            infos["_final_obs"] = done.copy()
        return obs, reward, term, trunc, infos

    def render(self):
        """RGB frame (H, W, 3) uint8 of world 0."""
        from isgmt_train.sim.render import render_frame

        return render_frame(self._b.state, world=0)

    def close_extras(self, **kwargs: Any) -> None:  # nothing to release
        return None


def make_vector_env(
    scenario: str = "t-intersection",
    num_envs: int = 1,
    seed: int | None = None,
    beta: Any = 1.0,
    social: Any = "scripted",
    beta_mode: str = "scenario",
    *,
    world_offset: int = 0,
    render_mode: str | None = None,
    **config: Any,
) -> IsgmtVectorEnv:
    """A gymnasium vector env of ``num_envs`` batched worlds.

    Parameters
    ----------
    scenario : {"t-intersection", "roundabout"}
        Or any spelling :func:`~isgmt_train.sim.config.normalise_scenario` accepts.
    num_envs : int
        Worlds stepped together.
    seed : int, optional
        Seed of the first reset; world ``w`` draws from the stream (seed, world_offset + w).
    beta : float, str, density or callable
        Social β: a number, ``"normal:1.5,0.5"`` / ``"uniform:-1,3"`` (see
        ``isgmt_data.density.distributions.parse_spec``), an object with ``.ppf`` or
        ``.sample(n, random_state)``, or a sampler ``(rng, n) -> betas``.
    social : "scripted", path, LearnedSocial or callable
        Social policy: the scripted model, the path of a social policy file
        (``social.pt`` from ``isgmt-train social``, deterministic actions), a
        :class:`~isgmt_train.sim.learned_social.LearnedSocial` (e.g. loaded with
        ``deterministic=False``), or ``state -> SocialCommand``.
    beta_mode : {"scenario", "vehicle"}
    world_offset : int
        Global index of the first world.
    render_mode : {"rgb_array"} or None
    **config
        Any other :class:`SimConfig` field (misspelled keys are refused). A learned social
        policy's own ``sim_options`` (:func:`social_sim_options`) apply unless given here.
    """
    social = resolve_sim_social(social)
    cfg = SimConfig.from_kwargs(scenario=scenario, beta=beta,
                                beta_mode=beta_mode, **{**social_sim_options(social), **config})
    return IsgmtVectorEnv(cfg, num_envs, seed=seed, social=social, world_offset=world_offset,
                          render_mode=render_mode)
