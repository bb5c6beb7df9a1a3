"""Batched evaluation rollouts: one world per β, all stepped together.

A trained ego acts as it was trained: its actions are **sampled** from the policy's
distribution by default, with uniforms from a salted copy of each world's random stream
(:func:`isgmt_train.sim._random.step_uniforms`), so an episode's actions depend on
(seed, world index, step) only and a seed gives the same rollouts in any batch size.
``deterministic=True`` takes the most likely action instead, as the authors' evaluation
does; for the discrete speed actions that argmax is the top speed almost everywhere, so it
evaluates a different, worse policy than the one PPO optimised (``docs/training.md``).

:func:`run_episode_records` runs the episodes and measures, besides the return and the
outcome, how close each came to failing: the smallest clearance and time-to-collision of
the ego to any vehicle, and the episode's length. :func:`criticality` turns that into the CE search's score, and
:func:`episode_runner` binds policy, scenario and seed into the
``run_episodes(betas) -> (criticality, outcome, episode_reward)`` callable that
:func:`~isgmt_train.evaluation.cross_entropy.cross_entropy_search` wants. Everything is
computed from the state arrays and infos the simulator already returns.

The criticality of an episode (larger = closer to failure, events at ≥ 1):

- collision closeness ``exp(−ttc_min / TTC_SCALE)``, ``ttc_min`` the smallest
  time-to-collision [s] of the ego with any social vehicle over the episode: the
  clearance (centre distance − vehicle width, ≥ 0) over the rate at which that same
  vehicle closes it, per policy step; ``TTC_SCALE`` = 1.5 s. (The clearance alone
  does not rank episodes: nearly every episode passes a vehicle in the next lane
  ~1.7 m away, see ``docs/evaluation.md``.)
- timeout closeness ``t_end / time_limit``: a success that needed nearly the whole time
  limit nearly timed out;
- ``event="failure"``: the larger of the two; ``"collision"`` / ``"timeout"``: that one;
- episodes with the target outcome score :data:`FAILURE_LEVEL` (1), the outcome on top.

``collision_measure="conflict-ttc"`` takes the time-to-collision over the vehicles whose
path conflicts with the ego's only (:mod:`isgmt_train.evaluation.conflicts`; the episodes
then run with ``conflicts=True``): an option, since it ranks successes less well by
their β than the plain one (``docs/evaluation.md``).

Episode ``i`` of a call
runs in world ``world_offset + i`` of the seeded simulator, so its traffic is fixed by
(seed, global episode index) — the authors' "episode index as seed" — and does not depend
on how many episodes are batched together.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from isgmt_data.behaviour import DT
from isgmt_data.errors import InputError
from isgmt_train.evaluation.conflicts import conflict_time
from isgmt_train.sim import _random, core
from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.learned_social import softmax_sample
from isgmt_train.sim.outcomes import COLLISION, SUCCESS, TIMEOUT
from isgmt_train.sim.scenarios import layout_for
from isgmt_train.sim.state import EGO, WorldState

__all__ = [
    "COLLISION_MEASURES", "EGO_ACTION_SALT", "FAILURE_LEVEL", "TTC_SCALE", "EpisodeRecords", "criticality",
    "ego_action_uniforms", "episode_runner", "policy_actor", "run_episode_records", "run_episodes",
]

#: Criticality of an episode with the target outcome (the CE search's failure level).
FAILURE_LEVEL = 1.0
#: Time-to-collision [s] over which the collision closeness falls by a factor e.
TTC_SCALE = 1.5
#: Which time-to-collision the criticality's collision part uses (see :func:`criticality`).
COLLISION_MEASURES: tuple[str, ...] = ("ttc", "conflict-ttc")

#: Salt of the ego's action draws (apart from the simulator's and the social policy's).
EGO_ACTION_SALT = np.uint64(0xE6015A3B1ED5EED5)

Actor = Callable[[np.ndarray, WorldState], np.ndarray]


def policy_actor(policy: Any, *, deterministic: bool = False) -> Actor:
    """``(obs (n, obs_dim), state) -> actions (n,)`` from an SB3 model/policy or a callable.

    Parameters
    ----------
    policy : SB3 model, SB3 policy or callable ``obs (n, obs_dim) -> actions (n,)``
        A plain callable (a scripted ego) is used as it is.
    deterministic : bool, default False
        SB3 objects: False samples each action from the policy's categorical distribution
        with the uniforms of :func:`ego_action_uniforms` (seeded by the worlds); True takes
        its most likely action (``predict(obs, deterministic=True)``, the authors' choice).

    Returns
    -------
    callable ``(obs (n, obs_dim), state) -> actions (n,)``
        ``state`` is the batch's :class:`~isgmt_train.sim.state.WorldState` (its rows are
        the observations' worlds).

    Raises
    ------
    InputError
        ``policy`` is neither, or samples from a distribution that is not categorical.
    """
    if hasattr(policy, "predict"):
        if deterministic:
            return lambda obs, state: np.asarray(policy.predict(obs, deterministic=True)[0]).reshape(-1)
        return _sampling_actor(getattr(policy, "policy", policy))
    if callable(policy):
        return lambda obs, state: np.asarray(policy(obs)).reshape(-1)
    raise InputError(f"policy must be an SB3 model or a callable obs -> actions, got {type(policy).__name__}")


def ego_action_uniforms(state: WorldState) -> np.ndarray:
    """One uniform per world for the ego's action at the current step, shape (n_worlds,).

    Drawn at (world key, :data:`EGO_ACTION_SALT`, episode, step), so they never depend on
    how many worlds are batched together and never shift the traffic's own draws.
    """
    return _random.step_uniforms(state.key, state.episode, state.t, EGO_ACTION_SALT, 1)[:, 0]


def _sampling_actor(sb3_policy: Any) -> Actor:
    import torch

    sb3_policy.set_training_mode(False)  # an actor is made per batch of episodes, after any training

    def act(obs: np.ndarray, state: WorldState) -> np.ndarray:
        with torch.no_grad():
            dist = sb3_policy.get_distribution(sb3_policy.obs_to_tensor(obs)[0]).distribution
        logits = getattr(dist, "logits", None)
        if logits is None:
            raise InputError(f"sampled evaluation needs a discrete-action policy, got {type(dist).__name__}; "
                             "evaluate it with deterministic actions")
        return softmax_sample(logits.cpu().numpy().astype(np.float64), ego_action_uniforms(state))

    return act


def _sim_config(scenario: str, sim_options: dict[str, Any] | None, social: Any = None) -> SimConfig:
    from isgmt_train.sim.vector_env import social_sim_options

    # a learned social policy's own dynamics, unless the caller sets them
    opts = {**social_sim_options(social), **(sim_options or {})}
    opts.pop("beta", None)  # β is set per world below
    # SimConfig folds the scenario's spelling itself
    return SimConfig.from_kwargs(scenario=scenario, beta=0.0, beta_mode="scenario", **opts)


@dataclass(frozen=True)
class EpisodeRecords:
    """What a batch of evaluation episodes measured, one entry per episode.

    Attributes
    ----------
    reward : ndarray of shape (n,), float64
        Unweighted ego return.
    outcome : ndarray of shape (n,), int8
        ``SUCCESS``, ``COLLISION`` or ``TIMEOUT`` (codes of :mod:`isgmt_train.sim.outcomes`).
    min_gap : ndarray of shape (n,), float64
        Smallest clearance of the ego to any social vehicle over the episode [m] (centre
        distance − vehicle width, clipped at 0; inf if no vehicle ever appeared).
    min_ttc : ndarray of shape (n,), float64
        Smallest time-to-collision over the episode [s]: a vehicle's clearance over the
        rate it closed since the previous policy step (inf if none ever closed in).
    duration : ndarray of shape (n,), float64
        Episode length [s].
    time_limit : float
        The episode time limit [s].
    min_conflict_ttc : ndarray of shape (n,), float64, or None
        Smallest time-to-collision over the episode [s] counting only the vehicles whose
        path conflicts with the ego's ahead of both (a finite
        :func:`~isgmt_train.evaluation.conflicts.conflict_time`: a crossing or merge point
        neither has passed and the ego is moving to, or a shared lane); inf if none ever
        did. None unless the episodes were run with ``conflicts=True``.
    """

    reward: np.ndarray
    outcome: np.ndarray
    min_gap: np.ndarray
    min_ttc: np.ndarray
    duration: np.ndarray
    time_limit: float
    min_conflict_ttc: np.ndarray | None = None


def criticality(records: EpisodeRecords, event: str = "failure", collision_measure: str = "ttc") -> np.ndarray:
    """The CE search's score of each episode: larger is closer to ``event``; events score 1.

    Parameters
    ----------
    records : EpisodeRecords
    event : {"failure", "collision", "timeout"}, default "failure"
    collision_measure : {"ttc", "conflict-ttc"}, default "ttc"
        The time-to-collision of the collision closeness: ``min_ttc`` (every vehicle), or
        ``min_conflict_ttc`` (only vehicles whose path conflicts with the ego's; the
        records must have been run with ``conflicts=True``). The default stays "ttc":
        on the trained and the scripted egos it ranks successes better by the failure
        rate at their β (``benchmarks/criticality_score.py``, ``docs/evaluation.md``).

    Returns
    -------
    ndarray of shape (n,), float64
        In [0, 1) for episodes without the event, :data:`FAILURE_LEVEL` for the others.
    """
    if collision_measure not in COLLISION_MEASURES:
        raise InputError(f"collision_measure must be one of {', '.join(COLLISION_MEASURES)}, "
                         f"got {collision_measure!r}")
    ttc = records.min_ttc
    if collision_measure == "conflict-ttc":
        if records.min_conflict_ttc is None:
            raise InputError('collision_measure="conflict-ttc" needs records run with conflicts=True')
        ttc = records.min_conflict_ttc
    near_collision = np.exp(-ttc / TTC_SCALE)
    near_timeout = np.clip(records.duration / records.time_limit, 0.0, 1.0)
    if event == "failure":
        score, hit = np.maximum(near_collision, near_timeout), records.outcome != SUCCESS
    elif event == "collision":
        score, hit = near_collision, records.outcome == COLLISION
    elif event == "timeout":
        score, hit = near_timeout, records.outcome == TIMEOUT
    else:
        raise InputError(f"event must be 'failure', 'collision' or 'timeout', got {event!r}")
    # a non-event that touched 1 (e.g. a success in the last step) stays just below the level
    return np.where(hit, FAILURE_LEVEL, np.minimum(score, np.nextafter(FAILURE_LEVEL, 0.0)))


def run_episode_records(
    policy: Any,
    scenario: str,
    betas: Any,
    seed: int,
    *,
    world_offset: int = 0,
    social: Any = None,
    sim_options: dict[str, Any] | None = None,
    max_batch: int = 2048,
    deterministic: bool = False,
    conflicts: bool = False,
) -> EpisodeRecords:
    """Run one episode per β with an ego policy, all worlds stepped together.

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
    deterministic : bool, default False
        SB3 policies: most likely action instead of a seeded sample (see :func:`policy_actor`).
    conflicts : bool, default False
        Also record ``min_conflict_ttc`` (about as costly per step as the simulator step
        itself, so only on request).

    Returns
    -------
    EpisodeRecords
    """
    b = np.asarray(betas, dtype=np.float64)
    if b.ndim != 1 or b.size == 0 or not np.isfinite(b).all():
        raise InputError("betas must be a non-empty 1-D array of finite numbers")
    act = policy_actor(policy, deterministic=deterministic)
    social = None if social in (None, "scripted") else social
    cfg = _sim_config(scenario, sim_options, social)
    layout = layout_for(cfg)
    parts = [_run_chunk(act, cfg, layout, b[lo:min(lo + max_batch, b.size)], seed, world_offset + lo,
                        social, bool(conflicts)) for lo in range(0, b.size, max_batch)]
    reward, outcome, gap, ttc, steps, cttc = (np.concatenate(a) for a in zip(*parts, strict=True))
    return EpisodeRecords(reward=reward, outcome=outcome, min_gap=gap, min_ttc=ttc,
                          duration=steps * DT, time_limit=float(cfg.max_steps) * DT,
                          min_conflict_ttc=cttc if conflicts else None)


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
    deterministic: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Episode returns and outcomes of :func:`run_episode_records` (same parameters).

    Returns
    -------
    episode_reward : ndarray of shape (n,), float64
        Unweighted ego return of each episode.
    outcome : ndarray of shape (n,), int8
        ``SUCCESS``, ``COLLISION`` or ``TIMEOUT`` (codes of :mod:`isgmt_train.sim.outcomes`).
    """
    rec = run_episode_records(policy, scenario, betas, seed, world_offset=world_offset,
                              social=social, sim_options=sim_options, max_batch=max_batch,
                              deterministic=deterministic)
    return rec.reward, rec.outcome


def _run_chunk(act: Actor, cfg: SimConfig, layout, betas: np.ndarray, seed: int,
               offset: int, social: Any, conflicts: bool = False) -> tuple[np.ndarray, ...]:
    n = betas.size
    st = core.reset(cfg, int(seed), n, world_offset=int(offset), layout=layout)
    beta = np.where(st.valid, betas[:, None], np.nan)
    beta[:, EGO] = np.nan
    st = st.replace(world_beta=betas.copy(), beta=beta)
    ret = np.zeros(n)
    out = np.zeros(n, np.int8)
    gap = np.full(n, np.inf)
    ttc = np.full(n, np.inf)
    cttc = np.full(n, np.inf)  # only vehicles in a path conflict (conflicts=True)
    half_length = 0.5 * float(cfg.vehicle_length)
    steps = np.zeros(n)
    alive = np.arange(n)  # original index of each world still in `st`
    width = float(cfg.vehicle_width)
    dt = DT * cfg.action_repeat  # [s] per policy step
    d_prev, id_prev = _clearances(st, width)
    gap = np.minimum(gap, d_prev.min(axis=1, initial=np.inf))
    while alive.size:
        s, r, term, trunc, info = core.step(st, act(core.ego_observation(st), st), social)
        ret[alive] += r
        d, ids = _clearances(s, width)
        gap[alive] = np.minimum(gap[alive], d.min(axis=1, initial=np.inf))
        # closing rate of the same vehicle (a refilled slot holds a new vehicle id)
        same = (ids == id_prev) & (ids >= 0)
        with np.errstate(invalid="ignore"):
            closing = np.where(same, (d_prev - d) / dt, 0.0)
        t = np.where(closing > 1e-9, d / np.where(closing > 1e-9, closing, 1.0), np.inf)
        ttc[alive] = np.minimum(ttc[alive], t.min(axis=1, initial=np.inf))
        if conflicts:
            in_conflict = np.isfinite(conflict_time(s, half_length))
            cttc[alive] = np.minimum(cttc[alive], np.where(in_conflict, t, np.inf).min(axis=1, initial=np.inf))
        ended = term | trunc
        if ended.any():
            out[alive[ended]] = info["outcome"][ended]
            steps[alive[ended]] = s.t[ended]
            keep = ~ended
            alive = alive[keep]
            # drop finished worlds: no compute spent on them, and the policy sees only live ones
            if alive.size:
                s, d, ids = s.take(np.flatnonzero(keep)), d[keep], ids[keep]
        st, d_prev, id_prev = s, d, ids
    return ret, out, gap, ttc, steps, cttc


def _clearances(st: Any, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Clearance [m] of the ego to each social slot (inf: empty) and the slot's vehicle id."""
    d = np.hypot(st.x[:, 1:] - st.x[:, EGO:EGO + 1], st.y[:, 1:] - st.y[:, EGO:EGO + 1])
    present = st.valid[:, 1:]
    return (np.where(present, np.maximum(d - width, 0.0), np.inf),
            np.where(present, st.vehicle_id[:, 1:], -1))


def episode_runner(
    policy: Any,
    scenario: str,
    seed: int,
    *,
    event: str = "failure",
    social: Any = None,
    sim_options: dict[str, Any] | None = None,
    on_batch: Callable[[int], None] | None = None,
    deterministic: bool = False,
    collision_measure: str = "ttc",
) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """A ``run_episodes(betas)`` closure for the CE search, with a running world offset.

    Successive calls use fresh worlds (offsets 0, n₁, n₁ + n₂, …), so the whole search is
    a deterministic function of ``seed`` and the β draws.

    Parameters
    ----------
    policy, scenario, seed, social, sim_options
        As in :func:`run_episode_records`.
    event : {"failure", "collision", "timeout"}, default "failure"
        The CE target the criticality measures closeness to (see :func:`criticality`).
    on_batch : callable ``(n_episodes) -> None``, optional
        Called after each batch (progress bars).
    deterministic : bool, default False
        As in :func:`run_episode_records`.
    collision_measure : {"ttc", "conflict-ttc"}, default "ttc"
        The criticality's time-to-collision (see :func:`criticality`).

    Returns
    -------
    callable ``betas (n,) -> (criticality (n,), outcome (n,), episode_reward (n,))``
        Each call runs the next ``n`` worlds of ``seed``; the reward serves the paper's rule.
    """
    one = np.zeros(1)
    # refuses an unknown event or measure now, not at the first batch
    criticality(EpisodeRecords(one, np.ones(1, np.int8), one, one, one, 1.0, one), event, collision_measure)
    conflicts = collision_measure == "conflict-ttc"
    offset = 0

    def run(betas: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        nonlocal offset
        b = np.asarray(betas, dtype=np.float64)
        rec = run_episode_records(policy, scenario, b, seed, world_offset=offset, social=social,
                                  sim_options=sim_options, deterministic=deterministic, conflicts=conflicts)
        offset += b.size
        if on_batch is not None:
            on_batch(b.size)
        return criticality(rec, event, collision_measure), rec.outcome, rec.reward

    return run
