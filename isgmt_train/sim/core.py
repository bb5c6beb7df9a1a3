"""The simulator core: pure functions over batched :class:`WorldState` arrays.

``reset(config, seed, n_worlds) -> state`` and ``step(state, ego_action, social_action)
-> (state, reward, terminated, truncated, info)``. Nothing is hidden in objects: the
state holds every array, the config and the compiled layout are static. One call of
:func:`step` advances every world by one policy step (``config.action_repeat`` physics
steps of ``DT``); worlds whose episode ended are *not* reset here (see
:func:`reset_worlds`; the vector envs do it).

Outcome codes (``info["outcome"]``) are those of :mod:`isgmt_train.sim.outcomes`:
success (the ego reached the end of its route), collision (contact of the ego, or the
deadlock rule), timeout (the time limit), running otherwise.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from isgmt_data.behaviour import DT, r1, step_reward
from isgmt_data.errors import InputError
from isgmt_train.sim import _kernels, _random
from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.dynamics import attach_trig, heading_trig, lane_table, poses, poses_trig
from isgmt_train.sim.outcomes import COLLISION, SUCCESS, TIMEOUT
from isgmt_train.sim.scenarios import Layout, layout_for
from isgmt_train.sim.social import ScriptedSocial, SocialCommand, command_from_actions
from isgmt_train.sim.state import EGO, WorldState

#: Speed below which a vehicle counts as standing [m/s].
STANDING_SPEED = 0.1
#: Every ego observation entry lies in [-OBS_BOUND, OBS_BOUND] (clipped).
OBS_BOUND = 4.0
_SCRIPTED = ScriptedSocial()

# ---------------------------------------------------------------------------------------
# β sources


class _BetaSource:
    """β sampling resolved once from a number, a spec string, a density or a callable."""

    def __init__(self, source: Any) -> None:
        self.const: float | None = None
        self.ppf = None
        self.sampler = None
        if isinstance(source, (int, float, np.number)) and not isinstance(source, bool):
            self.const = float(source)
            return
        if isinstance(source, str):
            try:
                self.const = float(source)
                return
            except ValueError:
                pass
            from isgmt_data.density.distributions import parse_spec

            source = parse_spec(source)
        if hasattr(source, "ppf"):
            self.ppf = source.ppf
        elif hasattr(source, "sample"):
            self.sampler = lambda rng, n, d=source: d.sample(n, random_state=rng)
        elif callable(source):
            self.sampler = source
        else:
            raise InputError(
                f"beta must be a number, a spec like 'normal:1.5,0.5', a density with "
                f".sample/.ppf or a callable (rng, n) -> betas; got {type(source).__name__}"
            )

    def draw(self, key: np.ndarray, counter: np.ndarray, n: int) -> np.ndarray:
        """``n`` βs per world, shape (len(key), n), from each world's own stream."""
        if self.const is not None:
            return np.full((len(key), n), self.const)
        if self.ppf is not None:
            u = _random.uniform(key, counter, n)
            return np.asarray(self.ppf(np.clip(u, 1e-12, 1 - 1e-12).ravel()), dtype=np.float64).reshape(u.shape)
        out = np.empty((len(key), n))
        for w in range(len(key)):  # a user callable: one generator per world keeps splits exact
            vals = np.asarray(self.sampler(_random.generator_for(key[w], counter[w]), n), float)
            if vals.shape != (n,):
                raise InputError(f"beta sampler returned shape {vals.shape}, expected ({n},)")
            out[w] = vals
        return out


#: Per-object caches hold at most this many entries (a sweep over configs must not
#: keep every config and layout alive).
_CACHE_SIZE = 16
_BETA_CACHE: dict[tuple[int, ...], tuple[tuple[Any, ...], Any]] = {}


def _identity_cached(cache: dict, objs: tuple[Any, ...], build: Any) -> Any:
    """``build()`` memoised on the identity of ``objs`` (configs hold unhashable densities).

    The objects are kept in the entry, so an id is never reused while its entry lives.
    """
    key = tuple(map(id, objs))
    hit = cache.get(key)
    if hit is None or any(a is not b for a, b in zip(hit[0], objs, strict=True)):
        if len(cache) >= _CACHE_SIZE:
            cache.clear()
        hit = (objs, build())
        cache[key] = hit
    return hit[1]


def _beta_source(config: SimConfig) -> _BetaSource:
    return _identity_cached(_BETA_CACHE, (config,), lambda: _BetaSource(config.beta))


class _KernelParams(NamedTuple):
    """The scalar argument groups of the step kernels for one config and layout."""

    advance: tuple
    spawn: tuple
    observation: tuple


_PARAMS_CACHE: dict[tuple[int, ...], tuple[tuple[Any, ...], _KernelParams]] = {}


def _kernel_params(config: SimConfig, layout: Layout) -> _KernelParams:
    """The kernels' ``params``, ``spawn`` and ``observation`` tuples (built once per config)."""

    def build() -> _KernelParams:
        cfg, n_v = config, 1 + config.n_social
        do_spawn = bool(n_v >= 2 and len(layout.entry_count) > 0 and cfg.spawn_rate > 0)
        return _KernelParams(
            advance=tuple(float(q) for q in (cfg.idm_delta, DT, cfg.max_brake, cfg.vehicle_length,
                                             cfg.vehicle_width, STANDING_SPEED, cfg.deadlock_time)),
            spawn=(do_spawn, float(1.0 - np.exp(-cfg.spawn_rate * DT)), float(cfg.spawn_clearance),
                   float(cfg.vehicle_length), float(cfg.idm_s0), float(cfg.idm_decel), float(cfg.speed_jitter),
                   cfg.beta_mode == "vehicle"),
            observation=_observation_params(cfg, n_v),
        )

    return _identity_cached(_PARAMS_CACHE, (config, layout), build)


# ---------------------------------------------------------------------------------------
# reset


def _blank(config: SimConfig, layout: Layout, keys: np.ndarray, world_index: np.ndarray,
           episode: np.ndarray) -> WorldState:
    n_w, n_v = len(keys), 1 + config.n_social
    f = lambda val: np.full((n_w, n_v), val, dtype=np.float64)  # noqa: E731
    return WorldState(
        config=config, layout=layout,
        valid=np.zeros((n_w, n_v), bool), route=np.zeros((n_w, n_v), np.int64),
        s=f(0.0), v=f(0.0), x=f(0.0), y=f(0.0), yaw=f(0.0), v_des=f(0.0), beta=f(np.nan),
        idm_s0=f(config.idm_s0), idm_time_headway=f(config.idm_time_headway),
        idm_accel=f(config.idm_accel), idm_decel=f(config.idm_decel), vehicle_id=np.full((n_w, n_v), -1, np.int64),
        standing=np.zeros(n_w), t=np.zeros(n_w, np.int64), episode=episode.astype(np.int64),
        n_spawned=np.zeros(n_w, np.int64), world_beta=np.full(n_w, np.nan),
        beta_pool=np.full((n_w, config.max_vehicles_per_episode), np.nan),
        key=keys.astype(np.uint64), counter=np.zeros(n_w, np.uint64),
        world_index=world_index.astype(np.int64),
    )


def _new_episodes(config: SimConfig, layout: Layout, keys, world_index, episode) -> WorldState:
    """Fresh episodes: ego at its start, social vehicles along their routes."""
    st = _blank(config, layout, keys, world_index, episode)
    n_w, n_v = st.valid.shape
    # every episode's draws start at a counter derived from its index: episodes of one
    # world never share random numbers, whatever happened in the previous ones
    counter = (st.episode.astype(np.uint64) << np.uint64(32))
    src = _beta_source(config)
    pool = src.draw(st.key, counter, config.max_vehicles_per_episode if config.beta_mode == "vehicle" else 1)
    counter = counter + np.uint64(1)
    if config.beta_mode == "scenario":
        world_beta, beta_pool = pool[:, 0], st.beta_pool
    else:
        world_beta, beta_pool = st.world_beta, pool

    valid = st.valid.copy()
    route = st.route.copy()
    s = st.s.copy()
    v = st.v.copy()
    v_des = st.v_des.copy()
    vid = st.vehicle_id.copy()
    valid[:, EGO] = True
    route[:, EGO] = layout.ego_route
    vid[:, EGO] = 0

    n_soc = n_v - 1
    sr = layout.social_routes
    n_sr = len(sr)
    if n_soc > 0 and n_sr > 0:
        gap0 = config.spawn_clearance + config.initial_gap_mean
        m = int(np.ceil(layout.lengths[sr].max() / max(config.spawn_clearance, 1.0))) + 1
        m = min(m, n_soc)
        u = _random.uniform(st.key, counter, n_sr * m * 3 + 1).reshape(n_w, -1)
        counter = counter + np.uint64(1)
        ug = u[:, : n_sr * m].reshape(n_w, n_sr, m)
        gaps = config.spawn_clearance - config.initial_gap_mean * np.log1p(-ug)
        gaps[:, :, 0] = ug[:, :, 0] * gap0  # the first vehicle anywhere within one mean gap
        pos = np.cumsum(gaps, axis=2)
        routes_c = np.broadcast_to(sr[None, :, None], pos.shape)
        ok = pos < (layout.lengths[sr][None, :, None] - config.vehicle_length)
        order_key = np.where(ok, u[:, n_sr * m : 2 * n_sr * m].reshape(pos.shape), np.inf)
        order = np.argsort(order_key.reshape(n_w, -1), axis=1)[:, :n_soc]
        flat_ok = np.take_along_axis(ok.reshape(n_w, -1), order, axis=1)
        k = order.shape[1]
        valid[:, 1 : 1 + k] = flat_ok
        route[:, 1 : 1 + k] = np.take_along_axis(routes_c.reshape(n_w, -1), order, axis=1)
        s[:, 1 : 1 + k] = np.take_along_axis(pos.reshape(n_w, -1), order, axis=1)
        jit = u[:, 2 * n_sr * m : 2 * n_sr * m + k]
        v_des[:, 1 : 1 + k] = layout.v_desired[route[:, 1 : 1 + k]] * (
            1.0 + config.speed_jitter * (2.0 * jit - 1.0)
        )
        v[:, 1:] = np.where(valid[:, 1:], v_des[:, 1:], 0.0)
        # drop vehicles placed on top of an earlier slot (shared lanes, the ego's start)
        x, y, _ = poses(layout, route, s)
        d2 = (x[:, :, None] - x[:, None, :]) ** 2 + (y[:, :, None] - y[:, None, :]) ** 2
        earlier = np.tril(np.ones((n_v, n_v), bool), k=-1)[None]  # [w, j, i]: i < j
        clash = (d2 < config.spawn_clearance**2) & earlier & valid[:, None, :]
        valid &= ~clash.any(axis=2)
        valid[:, EGO] = True
        v = np.where(valid, v, 0.0)
    n_new = valid[:, 1:].sum(axis=1)
    ids = np.cumsum(valid[:, 1:], axis=1)
    vid[:, 1:] = np.where(valid[:, 1:], ids, -1)
    beta = _vehicle_beta(config, valid, vid, world_beta, beta_pool)
    x, y, yaw, cy, sy = poses_trig(layout, route, s)
    out = st.replace(
        valid=valid, route=route, s=np.where(valid, s, 0.0), v=v, v_des=np.where(valid, v_des, 0.0),
        x=x, y=y, yaw=yaw, vehicle_id=vid, beta=beta, n_spawned=n_new.astype(np.int64),
        world_beta=world_beta, beta_pool=beta_pool, counter=counter,
    )
    return attach_trig(out, cy, sy)


def _vehicle_beta(config, valid, vid, world_beta, beta_pool):
    if config.beta_mode == "scenario":
        b = np.broadcast_to(world_beta[:, None], valid.shape)
    else:
        P = beta_pool.shape[1]
        b = np.take_along_axis(beta_pool, np.maximum(vid - 1, 0) % P, axis=1)
    out = np.where(valid, b, np.nan)
    out[:, EGO] = np.nan
    return out


def reset(
    config: SimConfig,
    seed: int | None = None,
    n_worlds: int = 1,
    *,
    world_offset: int = 0,
    layout: Layout | None = None,
) -> WorldState:
    """Start ``n_worlds`` episodes.

    Parameters
    ----------
    config : SimConfig
    seed : int or None
        Seed of the run; world ``w`` draws from a stream keyed by ``(seed,
        world_offset + w)``. None: fresh entropy.
    n_worlds : int
    world_offset : int
        Global index of the first world, so that worlds split over several envs draw
        exactly what they would draw in one big env.
    layout : Layout, optional
        Compiled geometry; default :func:`~isgmt_train.sim.scenarios.layout_for`.

    Returns
    -------
    WorldState
    """
    if n_worlds < 1:
        raise InputError(f"n_worlds must be >= 1, got {n_worlds}")
    if seed is None:
        seed = int(np.random.SeedSequence().entropy % (1 << 63))
    layout = layout if layout is not None else layout_for(config)
    world_index = np.arange(world_offset, world_offset + n_worlds)
    keys = _random.world_keys(int(seed), world_index)
    return _new_episodes(config, layout, keys, world_index, np.zeros(n_worlds, np.int64))


def reset_worlds(state: WorldState, mask: np.ndarray, *, consume: bool = False) -> WorldState:
    """Start the next episode in the worlds where ``mask`` (shape (n_worlds,)) is True.

    Parameters
    ----------
    state : WorldState
    mask : ndarray of shape (n_worlds,), bool
    consume : bool
        The caller gives ``state`` up (the vector envs do): the arrays the step that made
        it allocated are then updated in place instead of copied. ``state`` must not be
        used afterwards. Default False: ``state`` is left as it was.

    Returns
    -------
    WorldState
    """
    mask = np.asarray(mask, bool)
    if not mask.any():
        return state
    idx = np.flatnonzero(mask)
    sub = _new_episodes(
        state.config, state.layout, state.key[idx], state.world_index[idx], state.episode[idx] + 1
    )
    owned = state.__dict__.pop("_owned", frozenset()) if consume else frozenset()
    out = {}
    for name in state.array_fields():
        a, b = getattr(state, name), getattr(sub, name)
        if name in owned:
            a[idx] = b
        elif not np.array_equal(a[idx], b, equal_nan=True):  # (keys, IDM parameters: shared)
            a = a.copy()
            a[idx] = b
        out[name] = a
    trig = state.__dict__.get("_trig")
    new = state.replace(**out)
    if trig is not None:  # keep the gathered cos / sin (see dynamics.heading_trig)
        cy, sy = (trig[0], trig[1]) if "_trig" in owned else (trig[0].copy(), trig[1].copy())
        cy[idx], sy[idx] = heading_trig(sub)
        attach_trig(new, cy, sy)
    obs = state.__dict__.pop("_ego_obs", None)
    if obs is not None:  # the step's observation moves over, with the new episodes' rows
        obs[idx] = ego_observation(sub)
        object.__setattr__(new, "_ego_obs", obs)
    return new


# ---------------------------------------------------------------------------------------
# step


def physics_step(state: WorldState, ego_v_des: np.ndarray, command: SocialCommand, *,
                 observe: bool = False):
    """Advance every world by one physics step of ``DT`` (no autoreset, no time limit).

    Parameters
    ----------
    state : WorldState
    ego_v_des : ndarray of shape (n_worlds,)
        Desired speed of the ego [m/s].
    command : SocialCommand
        Desired speeds / stop lines of the social slots.
    observe : bool
        Compute the new state's ego observation in the same pass and memoise it on the
        state (:func:`ego_observation` then hands it out once instead of recomputing).

    Returns
    -------
    state : WorldState
    events : dict of str to ndarray
        ``goal``, ``ego_collision``, ``deadlock`` (n_worlds,); ``social_exited``,
        ``social_collided``, ``social_reward`` (n_worlds, n_social) for the vehicles of
        this step (before despawn), ``social_present`` (n_worlds, n_social), ``ego_speed``.
    """
    cfg, lay = state.config, state.layout
    shape = state.s.shape
    n_w, n_v = shape
    f64 = lambda a, shp: np.ascontiguousarray(np.broadcast_to(np.asarray(a, np.float64), shp))  # noqa: E731
    has_stop = command.stop_gap is not None
    tables = lay.kernel_tables
    params = _kernel_params(cfg, lay)
    moved = s, v, x, y, yaw, cy, sy, v_des = tuple(np.empty(shape) for _ in range(8))
    exited, hit = np.empty(shape, bool), np.empty(shape, bool)
    standing = np.empty(n_w)
    ego_col, goal, deadlock = (np.empty(n_w, bool) for _ in range(3))
    b_soc = np.empty((n_w, n_v - 1))  # β of the social slots, NaN (empty) read as 0
    _kernels.advance(
        (state.valid, state.route, state.s, state.v, state.beta, state.standing),
        (state.idm_accel, state.idm_decel, state.idm_s0, state.idm_time_headway),
        (f64(command.v_des, shape), f64(ego_v_des, (n_w,)),
         f64(command.stop_gap, shape) if has_stop else state.s, has_stop),
        lane_table(cfg, lay), tables.path, tables.routes, params.advance, moved, (exited, hit, standing, ego_col, goal, deadlock, b_soc),
    )

    soc_valid = state.valid[:, 1:]
    soc_exit = exited[:, 1:]
    soc_col = hit[:, 1:]  # contacts are only reported for present vehicles (and the ego)
    # before the arrivals below overwrite the speeds of the slots they fill
    r_soc = step_reward(v[:, 1:], v[:, EGO : EGO + 1], soc_exit, soc_col, b_soc, lay.reward_params)
    r_soc = np.where(soc_valid, r_soc, 0.0)
    ego_speed = v[:, EGO].copy()

    # removal of the vehicles that left or collided, then Poisson arrivals at the entries
    valid = np.empty(shape, bool)
    route = np.empty_like(state.route)
    beta = np.empty(shape)
    vid = np.empty_like(state.vehicle_id)
    n_spawned = np.empty_like(state.n_spawned)
    counter = np.empty_like(state.counter)
    t_new = state.t + 1
    obs = np.empty((n_w, ego_observation_size(cfg)), np.float32) if observe else np.empty((1, 1), np.float32)
    _kernels.settle(
        (state.valid, state.route, state.beta, state.vehicle_id, state.n_spawned, state.key,
         state.counter, state.world_beta, state.beta_pool),
        (exited, hit), params.spawn, tables.entries, tables.path,
        (valid, route, beta, vid, n_spawned, counter), moved,
        observe, (t_new, standing), tables.routes, params.observation, obs,
    )
    new = state.replace(
        valid=valid, route=route, s=s, v=v, x=x, y=y, yaw=yaw, v_des=v_des, beta=beta,
        vehicle_id=vid, standing=standing, t=t_new, n_spawned=n_spawned, counter=counter,
    )
    if observe:
        object.__setattr__(new, "_ego_obs", obs)
    # the arrays allocated here belong to ``new`` alone: reset_worlds(consume=True) may
    # update them in place (``replace`` does not carry this memo over)
    object.__setattr__(new, "_owned", _STEP_OWNED)
    events = {
        "goal": goal, "ego_collision": ego_col, "deadlock": deadlock, "social_exited": soc_exit,
        "social_collided": soc_col, "social_reward": r_soc, "social_present": soc_valid,
        "ego_speed": ego_speed,
    }
    return attach_trig(new, cy, sy), events


#: Arrays (and the heading cos / sin memo) that :func:`physics_step` allocates afresh.
_STEP_OWNED = frozenset(("valid", "route", "s", "v", "x", "y", "yaw", "v_des", "beta", "vehicle_id",
                         "standing", "t", "n_spawned", "counter", "_trig"))


def _policy_step_social(state: WorldState, social_action):
    """What the social slots follow during one policy step.

    A learned policy (anything with ``decide(state) -> actions``, e.g.
    :class:`~isgmt_train.sim.learned_social.LearnedSocial`) chooses its speed actions
    once, at the start of the policy step, like the multi-agent training view; every
    other kind is passed through and re-evaluated per physics step.
    """
    decide = getattr(social_action, "decide", None)
    return social_action if decide is None else decide(state)


def _social_command(state: WorldState, social_action) -> SocialCommand:
    if social_action is None or (isinstance(social_action, str) and social_action == "scripted"):
        return _SCRIPTED(state)
    if isinstance(social_action, str):
        raise InputError(f"unknown social policy {social_action!r}; use 'scripted' or a callable")
    if isinstance(social_action, SocialCommand):
        return social_action
    if callable(social_action):
        return social_action(state)
    return command_from_actions(state, social_action)


def _restore(state: WorldState, snaps) -> WorldState:
    """``state`` with the rows of each snapshot ``(worlds, sub_state, trig)`` written back."""
    out = {}
    for name in state.array_fields():
        a = getattr(state, name).copy()
        for idx, sub, _ in snaps:
            a[idx] = getattr(sub, name)
        out[name] = a
    trig = state.__dict__.get("_trig")
    new = state.replace(**out)
    if trig is not None and all(tr is not None for _, _, tr in snaps):
        cy, sy = trig[0].copy(), trig[1].copy()
        for idx, _, tr in snaps:
            cy[idx], sy[idx] = tr
        attach_trig(new, cy, sy)
    return new


def step(state: WorldState, ego_action, social_action=None):
    """Advance every world by one policy step.

    Parameters
    ----------
    state : WorldState
    ego_action : array-like of int, shape (n_worlds,)
        Index into ``config.ego_speeds`` (slowest to fastest).
    social_action : None, LearnedSocial, callable, SocialCommand or array of int (n_worlds, n_social)
        None: the scripted model; a learned policy with ``decide(state) -> actions``
        (:class:`~isgmt_train.sim.learned_social.LearnedSocial`: batched over the
        present social slots, once per policy step); a callable ``state ->
        SocialCommand`` (a social policy, re-evaluated every physics step); a fixed
        command; or discrete speed indices (n_worlds, n_social).

    Returns
    -------
    state : WorldState
        Not reset where an episode ended (the caller decides; see :func:`reset_worlds`).
    reward : ndarray of shape (n_worlds,), float32
        Ego reward summed over the physics steps: the behaviour model's
        :func:`~isgmt_data.behaviour.r1` with ``config.ego_reward_params`` per step.
    terminated, truncated : ndarray of shape (n_worlds,), bool
        Ego collision / goal (terminated) and time limit (truncated, never both).
    info : dict of str to ndarray
        ``outcome`` (n_worlds,) int8 (see the module docstring); ``social_reward``
        (n_worlds, n_social) summed over the physics steps; ``social_exited``,
        ``social_collided``, ``social_present`` (n_worlds, n_social) accumulated with OR;
        ``deadlock`` (n_worlds,).
    """
    cfg = state.config
    a = np.asarray(ego_action).reshape(-1)
    if a.shape != (state.n_worlds,):
        raise InputError(f"ego_action must have shape ({state.n_worlds},), got {np.shape(ego_action)}")
    speeds = np.asarray(cfg.ego_speeds)
    ego_v_des = speeds.take(a.astype(np.int64), mode="clip")  # clipped to [0, len - 1]
    n_w = state.n_worlds
    ego_reward = cfg.ego_reward_params
    reward = np.zeros(n_w)
    done = np.zeros(n_w, bool)
    outcome = np.zeros(n_w, np.int8)
    acc: dict[str, np.ndarray] = {}
    # worlds that finish inside a policy step keep the state of the physics step that
    # ended them: a snapshot of those few rows, written back once at the end, instead of
    # merging every array of every world after each later physics step (the worlds go on
    # being stepped meanwhile, independently of the others, and the result is discarded)
    snaps: list[tuple[np.ndarray, WorldState, tuple | None]] = []
    social_action = _policy_step_social(state, social_action)
    for k in range(cfg.action_repeat):
        cmd = _social_command(state, social_action)
        # the last physics step also observes (a world frozen by a snapshot below is
        # observed again after the restore: the restored state has no memo)
        state, ev = physics_step(state, ego_v_des, cmd, observe=k == cfg.action_repeat - 1)
        live = ~done
        col = (ev["ego_collision"] | ev["deadlock"]) & live
        goal = ev["goal"] & live
        r = r1(ev["ego_speed"], goal, col, ego_reward)  # the behaviour model's, v_ref = v_max
        reward += np.where(live, r, 0.0)
        outcome = np.where(col, COLLISION, np.where(goal, SUCCESS, outcome)).astype(np.int8)
        if not acc:  # first physics step of the policy step: nothing finished yet
            acc = {k: ev[k] for k in ("social_reward", "social_exited", "social_collided",
                                      "social_present", "deadlock")}
        else:
            lv = live[:, None]
            acc["social_reward"] = acc["social_reward"] + np.where(lv, ev["social_reward"], 0.0)
            for k in ("social_exited", "social_collided", "social_present"):
                acc[k] = acc[k] | (ev[k] & lv)
            acc["deadlock"] = acc["deadlock"] | (ev["deadlock"] & live)
        ended = col | goal
        done |= ended
        if done.all():
            break
        if cfg.action_repeat > 1 and ended.any():
            idx = np.flatnonzero(ended)
            trig = state.__dict__.get("_trig")
            snaps.append((idx, state.take(idx), None if trig is None else (trig[0][idx], trig[1][idx])))
    if snaps:
        state = _restore(state, snaps)
    terminated = done
    truncated = ~terminated & (state.t >= cfg.max_steps)
    outcome = np.where(truncated, TIMEOUT, outcome).astype(np.int8)
    info = dict(acc, outcome=outcome)
    return state, reward.astype(np.float32), terminated, truncated, info


# ---------------------------------------------------------------------------------------
# observations


def ego_observation_size(config: SimConfig) -> int:
    """Length of the ego observation vector: 8 + 7·K."""
    return 8 + 7 * config.n_neighbours


def _next_zone(layout: Layout, route, s, half: float) -> np.ndarray:
    """Distance [m] from the front bumper to the next conflict zone of each vehicle's route.

    Parameters
    ----------
    layout : Layout
    route, s : array-like of the same shape
        Route index and arc length [m].
    half : float
        Half the vehicle length [m].

    Returns
    -------
    ndarray of the shape of ``s``
        Negative inside a zone, inf when none is ahead (:func:`_kernels.next_zone`).
    """
    route, s = np.broadcast_arrays(np.asarray(route, np.int64), np.asarray(s, np.float64))
    out = np.empty(s.size)
    _kernels.next_zone_array(layout.zone_lo, layout.zone_hi, np.ascontiguousarray(route).reshape(-1),
                             np.ascontiguousarray(s).reshape(-1), float(half), out)
    return out.reshape(s.shape)


def ego_observation(state: WorldState) -> np.ndarray:
    """The ego's observation, shape (n_worlds, 8 + 7·K), float32. No β in it.

    A state made by :func:`step` (or :func:`reset_worlds` of one) carries the observation
    computed in the step's last kernel; it is handed out once (a fresh array the caller
    owns) and computed anew on later calls.

    Layout (positions / distances divided by ``obs_range`` [m], speeds by ``v_max``
    [m/s]):

    - 0 ego speed / v_max; 1 progress s / route length; 2 distance from the front bumper
      to the next conflict zone (0 inside, clipped to [-1, 1]); 3, 4 cos, sin of the ego
      heading; 5 elapsed time / time limit; 6 time standing in a zone / deadlock time;
      7 ego desired speed / v_max (its last action).
    - then K blocks of 7 for the K nearest social vehicles (nearest first): presence
      flag (1/0), dx, dy in the ego frame, relative velocity dvx, dvy in the ego frame,
      cos and sin of the relative heading. Absent blocks are all zero.
    """
    memo = state.__dict__.pop("_ego_obs", None)  # from the step that made the state
    if memo is not None:
        return memo
    cfg = state.config
    cos_all, sin_all = heading_trig(state)
    out = np.empty((state.n_worlds, ego_observation_size(cfg)), np.float32)
    _kernels.ego_observation(
        (state.valid, state.route, state.s, state.v, state.x, state.y, cos_all, sin_all),
        (state.v_des[:, EGO], state.standing, state.t), state.layout.kernel_tables.routes,
        _kernel_params(cfg, state.layout).observation, out,
    )
    return out


def _observation_params(cfg: SimConfig, n_vehicles: int) -> tuple:
    """The ``observation`` argument of the kernels (:mod:`isgmt_train.sim._kernels`)."""
    return (min(cfg.n_neighbours, n_vehicles - 1), float(cfg.obs_range), float(cfg.v_max),
            0.5 * cfg.vehicle_length, float(cfg.max_steps), float(cfg.deadlock_time), OBS_BOUND)


__all__ = [
    "ego_observation", "ego_observation_size", "physics_step", "reset", "reset_worlds", "step",
]
