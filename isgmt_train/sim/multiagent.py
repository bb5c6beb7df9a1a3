"""Multi-agent view for training social policies: every social slot is an agent.

Each world has ``n_social`` agent slots. Per step the view returns, for every slot, an
observation (including its own β — social agents know their type; the ego never sees
it), the behaviour-model reward ``r1 + β·r2`` with the ego as partner (SPEC §3), and a
presence mask (a slot is an agent only while a vehicle occupies it). The ego is driven
by a fixed ego policy (a callable on the ego observation, or a constant action).

Agent observation (float32, ``AGENT_OBS_DIM`` = 24, layout version
``learned_social.OBSERVATION_VERSION`` = 2; distances / ``obs_range`` [m], speeds /
``v_ref`` [m/s]): 0 presence, 1 β, 2 own speed, 3 progress s / route length, 4 distance
to the next conflict zone, 5, 6 cos, sin heading, 7, 8 ego position in the own frame,
9, 10 ego velocity relative, own frame, 11 ego distance to its next conflict zone, 12
gap to the leader (1 if none), 13 leader speed minus own speed; then
``N_CONFLICTING`` = 2 blocks of ``CONFLICT_FEATURES`` = 5 for the *conflicting social
vehicles* (:func:`world_conflicts`), most urgent first: 0 presence, 1 own distance to
the shared zone's entry, 2 the other's distance to it (both from the front bumper,
negative inside, clipped to [-1, 1]), 3 the other's speed, 4 whether the own route gives
way there (1) or has the right of way (0). Absent blocks are all zero.

Why the conflicting vehicles: with only the ego and the own-lane leader in view, a
learned vehicle cannot see the circulating traffic it merges into (or the entering
vehicle that merges in front of it) and collides there; the scripted model's gap
acceptance reads exactly these pairs (``_kernels.stop_gaps``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numba import njit

from isgmt_train.sim import core
from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.dynamics import FREE_GAP, leaders
from isgmt_train.sim.scenarios import Layout, layout_for
from isgmt_train.sim.social import command_from_actions
from isgmt_train.sim.state import EGO, WorldState

#: Conflicting social vehicles in each agent observation, and the features of each.
N_CONFLICTING = 2
CONFLICT_FEATURES = 5
#: Observation features before the conflict blocks.
BASE_OBS_DIM = 14
AGENT_OBS_DIM = BASE_OBS_DIM + N_CONFLICTING * CONFLICT_FEATURES


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def world_conflicts(w, i, valid, route, s, v, n_routes, conf, yields, half, R, vref, out, row,
                    col0):  # pragma: no cover
    """The conflict blocks of vehicle ``i`` of world ``w`` into ``out[row, col0:]`` (in place).

    Parameters
    ----------
    w, i : int
        World row and vehicle slot (``i >= 1``: a social vehicle).
    valid, route, s, v : ndarray of shape (n_worlds, n_vehicles)
    n_routes : int
    conf : ndarray of shape (MAX_CONFLICTS, R·R, 4), float32
        ``Layout.stacked["conf"]``: zone ``k`` of the ordered pair as ``(alo, ahi, blo,
        bhi)`` [m], NaN where the pair has none.
    yields : ndarray of shape (MAX_CONFLICTS, R·R), bool
        Whether route a gives way to route b in zone ``k``.
    half, R, vref : float
        Half the vehicle length [m], the observation range [m], the speed scale [m/s].
    out : ndarray of shape (n_rows, AGENT_OBS_DIM), float32
    row, col0 : int

    Notes
    -----
    Another social vehicle ``j`` conflicts with ``i`` in zone ``k`` of their route pair
    while neither has cleared it (rear bumper before the zone's end) and both front
    bumpers are less than ``R`` before its entry. Per ``j`` its most urgent zone counts,
    urgency being ``j``'s time to reach the entry, ``max(d_j, 0) / max(v_j, 1 m/s)``
    [s]; the ``N_CONFLICTING`` most urgent ``j`` are written, ties in slot order.
    """
    n_v = valid.shape[1]
    n_k = conf.shape[0]
    best_t0, best_t1 = np.inf, np.inf
    d_i0 = d_j0 = v_j0 = y0 = 0.0
    d_i1 = d_j1 = v_j1 = y1 = 0.0
    ri = route[w, i]
    si = s[w, i]
    for j in range(1, n_v):
        if j == i or not valid[w, j]:
            continue
        pair = ri * n_routes + route[w, j]
        sj = s[w, j]
        vj = v[w, j]
        tj_best = np.inf
        di = dj = yj = 0.0
        for k in range(n_k):
            alo = conf[k, pair, 0]
            if alo != alo:
                continue
            d_in_i = alo - half - si
            d_in_j = conf[k, pair, 2] - half - sj
            live = ((conf[k, pair, 1] + half - si > 0.0) & (conf[k, pair, 3] + half - sj > 0.0)
                    & (d_in_i < R) & (d_in_j < R))
            if not live:
                continue
            tj = max(d_in_j, 0.0) / max(vj, 1.0)
            if tj < tj_best:
                tj_best, di, dj, yj = tj, d_in_i, d_in_j, 1.0 if yields[k, pair] else 0.0
        if tj_best < best_t0:
            best_t1, d_i1, d_j1, v_j1, y1 = best_t0, d_i0, d_j0, v_j0, y0
            best_t0, d_i0, d_j0, v_j0, y0 = tj_best, di, dj, vj, yj
        elif tj_best < best_t1:
            best_t1, d_i1, d_j1, v_j1, y1 = tj_best, di, dj, vj, yj
    c = col0
    for b in range(2):  # N_CONFLICTING: the two best are tracked above
        has = best_t0 < np.inf if b == 0 else best_t1 < np.inf
        if has:
            out[row, c] = 1.0
            out[row, c + 1] = min(max((d_i0 if b == 0 else d_i1) / R, -1.0), 1.0)
            out[row, c + 2] = min(max((d_j0 if b == 0 else d_j1) / R, -1.0), 1.0)
            out[row, c + 3] = (v_j0 if b == 0 else v_j1) / vref
            out[row, c + 4] = y0 if b == 0 else y1
        else:
            for f in range(5):
                out[row, c + f] = 0.0
        c += 5


@njit(cache=True, nogil=True, error_model="numpy")
def conflict_blocks(valid, route, s, v, n_routes, conf, yields, half, R, vref, out):  # pragma: no cover
    """:func:`world_conflicts` of every present social slot into ``out`` (n_worlds, n_social, 10)."""
    n_w, n_v = valid.shape
    for w in range(n_w):
        for i in range(1, n_v):
            if valid[w, i]:
                world_conflicts(w, i, valid, route, s, v, n_routes, conf, yields, half, R, vref, out[w],
                                i - 1, 0)


def conflict_features(state: WorldState) -> np.ndarray:
    """The conflict blocks of every social slot, shape (n_worlds, n_social, 10), float32 (0 when empty)."""
    cfg, lay = state.config, state.layout
    out = np.zeros((state.n_worlds, state.n_vehicles - 1, N_CONFLICTING * CONFLICT_FEATURES), np.float32)
    st = lay.stacked
    conflict_blocks(state.valid, state.route, state.s, state.v, lay.n_routes, st["conf"], st["conf_yields"],
                    0.5 * cfg.vehicle_length, float(cfg.obs_range), float(lay.v_ref), out)
    return out


def agent_observations(state: WorldState) -> np.ndarray:
    """Observations of every social slot, shape (n_worlds, n_social, AGENT_OBS_DIM), float32."""
    cfg, lay = state.config, state.layout
    R, vref = cfg.obs_range, lay.v_ref
    half = 0.5 * cfg.vehicle_length
    sl = slice(1, None)
    valid = state.valid[:, sl]
    out = np.zeros(valid.shape + (AGENT_OBS_DIM,), np.float32)
    s, v, yaw, route = state.s[:, sl], state.v[:, sl], state.yaw[:, sl], state.route[:, sl]
    c, sn = np.cos(yaw), np.sin(yaw)
    dx = state.x[:, :1] - state.x[:, sl]
    dy = state.y[:, :1] - state.y[:, sl]
    ev = state.v[:, :1]
    evx, evy = ev * np.cos(state.yaw[:, :1]) - v * c, ev * np.sin(state.yaw[:, :1]) - v * sn
    nz = core._next_zone(lay, route, s, half)
    enz = core._next_zone(lay, state.route[:, EGO], state.s[:, EGO], half)
    gap, v_lead = leaders(state, cfg.vehicle_length)
    gap, v_lead = gap[:, sl], v_lead[:, sl]
    feats = [
        np.ones_like(s), np.nan_to_num(state.beta[:, sl]), v / vref, s / lay.lengths[route],
        np.clip(np.maximum(nz, 0) / R, 0, 1), c, sn,
        (dx * c + dy * sn) / R, (-dx * sn + dy * c) / R,
        (evx * c + evy * sn) / vref, (-evx * sn + evy * c) / vref,
        np.broadcast_to(np.clip(np.maximum(enz, 0) / R, 0, 1)[:, None], s.shape),
        np.where(gap < FREE_GAP, np.minimum(gap / R, 1.0), 1.0),
        np.where(gap < FREE_GAP, (v_lead - v) / vref, 0.0),
    ]
    out[..., :BASE_OBS_DIM] = np.stack(feats, axis=-1)
    out[..., BASE_OBS_DIM:] = conflict_features(state)
    out[~valid] = 0.0
    return out


class MultiAgentSocialEnv:
    """Batched worlds seen from the social vehicles.

    Parameters
    ----------
    config : SimConfig
    num_envs : int
        Worlds; agents are ``num_envs × n_social`` slots.
    seed : int, optional
    ego_policy : int or callable
        Constant ego action index, or ``ego_obs (n_worlds, obs_dim) -> actions``.
    world_offset : int
    layout : Layout, optional

    Notes
    -----
    ``step(actions)`` takes social action indices (n_worlds, n_social) into
    ``config.social_speeds`` and returns ``obs (n_worlds, n_social, AGENT_OBS_DIM)``,
    ``rewards (n_worlds, n_social)`` (0 for empty slots), ``agent_done`` (the slot's
    vehicle left or collided this step), ``present`` (the slot held a vehicle during the
    step), and ``infos`` (``world_done``, ``outcome`` codes, ``world_beta``). After a
    step, ``last_terminal`` (n_worlds, n_social) marks the slots whose vehicle itself
    ended (left the scene or collided): ``agent_done`` minus the slots cut off by their
    world's reset, whose return a learner bootstraps. Worlds whose
    ego episode ended are reset in the same step (SAME_STEP).
    """

    def __init__(self, config: SimConfig, num_envs: int, seed: int | None = None,
                 ego_policy: int | Callable[[np.ndarray], Any] = 1, world_offset: int = 0,
                 layout: Layout | None = None) -> None:
        self.config = config
        self.num_envs = int(num_envs)
        self.seed = seed
        self.ego_policy = ego_policy
        self.world_offset = world_offset
        self.layout = layout if layout is not None else layout_for(config)
        self.state: WorldState | None = None
        self.last_terminal: np.ndarray | None = None

    @property
    def n_agents(self) -> int:
        """Agent slots per world."""
        return self.config.n_social

    def reset(self, seed: int | None = None):
        """Start every world; returns ``(obs, present)``."""
        self.state = core.reset(self.config, seed if seed is not None else self.seed, self.num_envs,
                                world_offset=self.world_offset, layout=self.layout)
        return agent_observations(self.state), self.state.valid[:, 1:].copy()

    def _ego_actions(self) -> np.ndarray:
        if callable(self.ego_policy):
            return np.asarray(self.ego_policy(core.ego_observation(self.state)))
        return np.full(self.num_envs, int(self.ego_policy))

    def step(self, actions):
        """One step of every world with the social slots' discrete speed actions."""
        actions = np.asarray(actions)
        policy = lambda st: command_from_actions(st, actions)  # noqa: E731
        st, _, term, trunc, info = core.step(self.state, self._ego_actions(), policy)
        done = term | trunc
        present = info["social_present"]
        terminal = info["social_exited"] | info["social_collided"]
        agent_done = terminal | (done[:, None] & present)
        out_info = {"world_done": done, "outcome": info["outcome"], "world_beta": st.world_beta.copy()}
        self.last_terminal = terminal
        self.state = core.reset_worlds(st, done, consume=True)  # st is dropped here
        return agent_observations(self.state), info["social_reward"], agent_done, present, out_info


def make_multiagent_env(scenario: str = "t-intersection", num_envs: int = 64, seed: int | None = None,
                        beta: Any = "uniform:-1,3", beta_mode: str = "vehicle",
                        ego_policy: int | Callable = 1, **config: Any) -> MultiAgentSocialEnv:
    """A :class:`MultiAgentSocialEnv` (β per vehicle from ``U(−1, 3)`` by default)."""
    cfg = SimConfig.from_kwargs(scenario=scenario, beta=beta, beta_mode=beta_mode, **config)
    return MultiAgentSocialEnv(cfg, num_envs, seed=seed, ego_policy=ego_policy)
