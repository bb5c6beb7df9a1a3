"""Batched evaluation rollouts: one world per β, all stepped together, deterministic policy.

:func:`run_episodes` is the ``run_episodes(betas) -> (episode_reward, outcome)`` callable
that :func:`~isgmt_train.evaluation.cross_entropy.cross_entropy_search` wants, once the
policy, scenario and seed are bound (:func:`episode_runner`). Episode ``i`` of a call
runs in world ``world_offset + i`` of the seeded simulator, so its traffic is fixed by
(seed, global episode index) — the authors' "episode index as seed" — and does not depend
on how many episodes are batched together.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from isgmt_data.errors import InputError
from isgmt_train.sim import core
from isgmt_train.sim.config import SimConfig, normalise_scenario
from isgmt_train.sim.scenarios import layout_for
from isgmt_train.sim.state import EGO

__all__ = ["episode_runner", "policy_actor", "run_episodes"]

Actor = Callable[[np.ndarray], np.ndarray]


def policy_actor(policy: Any) -> Actor:
    """``obs (n, obs_dim) -> actions (n,)`` from an SB3 model/policy or a plain callable.

    SB3 objects act deterministically (``predict(obs, deterministic=True)``), as in the
    authors' evaluation.
    """
    if hasattr(policy, "predict"):
        return lambda obs: np.asarray(policy.predict(obs, deterministic=True)[0]).reshape(-1)
    if callable(policy):
        return lambda obs: np.asarray(policy(obs)).reshape(-1)
    raise InputError(f"policy must be an SB3 model or a callable obs -> actions, got {type(policy).__name__}")


def _sim_config(scenario: str, sim_options: dict[str, Any] | None) -> SimConfig:
    opts = dict(sim_options or {})
    opts.pop("beta", None)  # β is set per world below
    return SimConfig.from_kwargs(scenario=normalise_scenario(scenario), beta=0.0,
                                 beta_mode="scenario", **opts)


def run_episodes(
    policy: Any,
    scenario: str,
    betas: Any,
    seed: int,
    *,
    world_offset: int = 0,
    social: Any = None,
    sim_options: dict[str, Any] | None = None,
    max_batch: int = 2048,
) -> tuple[np.ndarray, np.ndarray]:
    """Run one episode per β with a deterministic ego policy, all worlds stepped together.

    Parameters
    ----------
    policy : SB3 model, SB3 policy or callable ``obs (n, obs_dim) -> actions (n,)``
    scenario : {"t-intersection", "roundabout"}
    betas : array-like of shape (n,)
        Scenario-level β of each episode (all social vehicles of episode i share betas[i]).
    seed : int
        Run seed; episode i uses the simulator world ``world_offset + i`` of this seed.
    world_offset : int, default 0
        Global index of the first episode (successive calls pass a running count so that
        they never reuse traffic).
    social : None, "scripted" or callable ``state -> SocialCommand``
    sim_options : dict, optional
        Extra :class:`SimConfig` fields (those the policy was trained with).
    max_batch : int, default 2048
        Worlds stepped at once (memory bound); larger inputs run in chunks.

    Returns
    -------
    episode_reward : ndarray of shape (n,), float64
        Unweighted ego return of each episode.
    outcome : ndarray of shape (n,), int8
        1 success, 2 collision, 3 timeout (``isgmt_train.sim.core``).
    """
    b = np.asarray(betas, dtype=np.float64)
    if b.ndim != 1 or b.size == 0 or not np.isfinite(b).all():
        raise InputError("betas must be a non-empty 1-D array of finite numbers")
    act = policy_actor(policy)
    social = None if social in (None, "scripted") else social
    cfg = _sim_config(scenario, sim_options)
    layout = layout_for(cfg)
    reward = np.zeros(b.size)
    outcome = np.zeros(b.size, np.int8)
    for lo in range(0, b.size, max_batch):
        hi = min(lo + max_batch, b.size)
        r, o = _run_chunk(act, cfg, layout, b[lo:hi], seed, world_offset + lo, social)
        reward[lo:hi], outcome[lo:hi] = r, o
    return reward, outcome


def _run_chunk(act: Actor, cfg: SimConfig, layout, betas: np.ndarray, seed: int,
               offset: int, social: Any) -> tuple[np.ndarray, np.ndarray]:
    n = betas.size
    st = core.reset(cfg, int(seed), n, world_offset=int(offset), layout=layout)
    beta = np.where(st.valid, betas[:, None], np.nan)
    beta[:, EGO] = np.nan
    st = st.replace(world_beta=betas.copy(), beta=beta)
    ret = np.zeros(n)
    out = np.zeros(n, np.int8)
    alive = np.arange(n)  # original index of each world still in `st`
    while alive.size:
        s, r, term, trunc, info = core.step(st, act(core.ego_observation(st)), social)
        ret[alive] += r
        ended = term | trunc
        if ended.any():
            out[alive[ended]] = info["outcome"][ended]
            keep = ~ended
            alive = alive[keep]
            # drop finished worlds: no compute spent on them, and the policy sees only live ones
            s = s.take(np.flatnonzero(keep)) if alive.size else s
        st = s
    return ret, out


def episode_runner(
    policy: Any,
    scenario: str,
    seed: int,
    *,
    social: Any = None,
    sim_options: dict[str, Any] | None = None,
    on_batch: Callable[[int], None] | None = None,
) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """A ``run_episodes(betas)`` closure for the CE search, with a running world offset.

    Successive calls use fresh worlds (offsets 0, n₁, n₁ + n₂, …), so the whole search is
    a deterministic function of ``seed`` and the β draws.

    Parameters
    ----------
    policy, scenario, seed, social, sim_options
        As in :func:`run_episodes`.
    on_batch : callable ``(n_episodes) -> None``, optional
        Called after each batch (progress bars).
    """
    offset = 0

    def run(betas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nonlocal offset
        b = np.asarray(betas, dtype=np.float64)
        out = run_episodes(policy, scenario, b, seed, world_offset=offset, social=social,
                           sim_options=sim_options)
        offset += b.size
        if on_batch is not None:
            on_batch(b.size)
        return out

    return run
