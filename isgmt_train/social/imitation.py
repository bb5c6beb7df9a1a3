"""Warm start by imitation: behaviour cloning of a rule-based social driver before PPO.

On the roundabout PPO from random weights finds "always the top speed" and stays there:
its action probabilities are the same where a conflict calls for braking as elsewhere
(docs/social.md). With ``SocialTrainConfig(init="imitation")`` each phase's network
starts from weights cloned from an *expert* on the states the expert visits (as
AlphaStar's and AlphaGo's supervised start); PPO then optimises the unchanged objective
``r1 + β̄·r2`` (guides) or eq. 3 (meta-policy) from there.

Experts (both act on the learned policies' own discrete speed actions, so they can be
imitated exactly):

- ``"scripted"``: the simulator's β-dependent model (:class:`isgmt_train.sim.social.ScriptedSocial`)
  discretised: "stop" (action 0) where its gap acceptance makes the vehicle wait before a
  zone entry less than ``horizon`` m ahead, else the speed action nearest the vehicle's
  desired speed. Its gap acceptance depends on the vehicle's β, so the clone is
  β-dependent from the start;
- ``"gap-rule"``: :class:`GapRule` (β-independent);
- ``"gap-rule-ego"``: :class:`EgoGapRule` with :data:`EGO_RULE_DEFAULTS`: GapRule plus the
  ego as a conflict block with a margin rising with β. It reads the ego's arc length from
  the state, which the observation holds only indirectly.

The demonstrations are the expert's own rollouts in the training view
(:class:`~isgmt_train.sim.multiagent.MultiAgentSocialEnv`, the training's ego and β
distribution), so the states are those a faithful clone visits. Besides the actor's
cross-entropy the critic is fitted to the expert's discounted returns (``r1 + β·r2``,
γ of the PPO settings, bootstrapped with 0 at the demonstrations' end), so PPO's first
advantages do not come from a random critic that would push the cloned actor away.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from isgmt_data.errors import InputError
from isgmt_train.sim.multiagent import (
    BASE_OBS_DIM,
    CONFLICT_FEATURES,
    N_CONFLICTING,
    MultiAgentSocialEnv,
    agent_observations,
)
from isgmt_train.sim.social import ScriptedSocial
from isgmt_train.sim.state import WorldState
from isgmt_train.social.ppo import gae

__all__ = ["EGO_RULE_DEFAULTS", "EXPERTS", "INITS", "Demonstrations", "EgoGapRule", "GapRule", "ScriptedExpert", "behaviour_cloning",
           "collect_demonstrations", "concat", "make_expert", "sampling_driver"]

#: The ``init`` values of :class:`~isgmt_train.social.train.SocialTrainConfig`.
INITS = ("random", "imitation")
#: The experts ``imitation_expert`` names.
EXPERTS = ("scripted", "gap-rule", "gap-rule-ego")
#: The margin law of the ``"gap-rule-ego"`` expert (:class:`EgoGapRule` keywords; docs/social.md: how it was chosen).
EGO_RULE_DEFAULTS = {"margin0": -1.0, "margin_slope": 1.0, "ego_speed_floor": 0.1, "priority_relief": 1.5}


class GapRule:
    """A hand-written social policy on the agent observation: brake to a stop before a conflict, else go.

    Per conflict block of :func:`isgmt_train.sim.multiagent.agent_observations`: a vehicle
    whose front bumper is less than ``horizon`` m before the shared zone brakes (action 0)
    when the other vehicle has the right of way there or reaches the entry first, and
    would reach it within 3 s of itself; otherwise it drives at the top speed (action 2).
    Same inputs and actions as a learned policy; β is not used.

    Parameters
    ----------
    horizon : float
        Distance to the zone entry [m] within which the rule brakes.
    yield_to_earlier : bool
        Also brake for a vehicle that reaches the entry first where this one has the right
        of way; False: brake only where its own route gives way.
    """

    def __init__(self, horizon: float = 15.0, yield_to_earlier: bool = True) -> None:
        self.horizon = horizon
        self.yield_to_earlier = yield_to_earlier

    def decide(self, state: WorldState) -> np.ndarray:
        """Speed actions (n_worlds, n_social), int64."""
        R, vref = state.config.obs_range, state.layout.v_ref
        o = agent_observations(state)
        a = np.full(o.shape[:2], len(state.config.social_speeds) - 1, np.int64)
        t_own_v = np.maximum(o[..., 2] * vref, 1.0)
        for b in range(N_CONFLICTING):
            c = BASE_OBS_DIM + CONFLICT_FEATURES * b
            has, d_own, d_other, v_other, gives_way = (o[..., c + k] for k in range(CONFLICT_FEATURES))
            t_own = np.maximum(d_own * R, 0) / t_own_v
            t_other = np.maximum(d_other * R, 0) / np.maximum(v_other * vref, 1.0)
            yields = (gives_way > 0) | (t_other < t_own) if self.yield_to_earlier else gives_way > 0
            wait = (has > 0) & (d_own > 0) & (d_own * R < self.horizon) & yields & (t_other < t_own + 3.0)
            a = np.where(wait, 0, a)
        return a


class EgoGapRule(GapRule):
    """:class:`GapRule` that also treats the ego as a conflict block, with a β-dependent margin.

    The social blocks are GapRule's. For the ego, the shared zone of the vehicle's and the
    ego's routes is found as :func:`isgmt_train.sim.multiagent.world_conflicts` finds it for
    two social vehicles (the layout's ``conf`` table; neither has cleared it, both front
    bumpers less than ``obs_range`` before its entry; of several zones the one the ego
    reaches first). The vehicle brakes to a stop (action 0) when its front bumper is
    before that zone's entry and less than ``horizon`` m from it and the ego would reach
    the entry less than ``margin(β) = margin0 + margin_slope·(β + 1)`` s after the vehicle
    itself (times: distance / max(speed, 1 m/s), as GapRule's). Small (or negative)
    margins at low β: the vehicle goes first unless the ego is clearly ahead; large ones
    at high β: it yields to an ego that is still far away. The ego's right of way is not
    read: whom β makes yield is the point.

    Reads the state (the ego's arc length on its route), not only the agent observation:
    the observation holds the ego's position, velocity and distance to *its* next zone,
    from which the shared zone's distances follow only through the layout, so a clone
    must learn that map.

    Parameters
    ----------
    horizon : float
        Distance to a zone entry [m] within which the rule brakes (social blocks and ego).
    margin0 : float
        Margin at β = −1 [s].
    margin_slope : float
        Margin increase per unit β [s].
    ego_speed_floor : float
        Speed floor of the ego's arrival time [m/s]; the scripted model's 0.1 m/s by
        default, so a standing ego (the careful ego waiting at its stop line) is not
        waited for.
    priority_relief : float
        Margin reduction [s] where the vehicle's route has the right of way over the ego's
        in the shared zone (the scripted model's ``priority_relief`` idea).
    """

    def __init__(self, horizon: float = 15.0, margin0: float = 0.5, margin_slope: float = 0.75,
                 ego_speed_floor: float = 0.1, priority_relief: float = 0.0) -> None:
        super().__init__(horizon)
        self.margin0 = margin0
        self.margin_slope = margin_slope
        self.ego_speed_floor = ego_speed_floor
        self.priority_relief = priority_relief

    def margin(self, beta: np.ndarray) -> np.ndarray:
        """Accepted time margin [s] before the ego, per vehicle (β NaN reads as 0)."""
        return self.margin0 + self.margin_slope * (np.nan_to_num(beta) + 1.0)

    def ego_block(self, state: WorldState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ego as a conflict block of every social slot.

        Returns
        -------
        has : ndarray (n_worlds, n_social) bool
            A live shared zone exists (False for empty slots).
        d_own, d_ego : ndarray (n_worlds, n_social)
            Front-bumper distances of the vehicle and the ego to that zone's entry [m]
            (negative inside).
        gives_way : ndarray (n_worlds, n_social) bool
            The vehicle's route gives way to the ego's there.
        """
        lay, cfg = state.layout, state.config
        half, R = 0.5 * cfg.vehicle_length, float(cfg.obs_range)
        r = state.route[:, 1:]
        e = lay.ego_route
        ok = lay.conf_ok[r, e] & state.valid[:, 1:, None]  # (W, S, K), the social route as "a"
        s_i = state.s[:, 1:, None]
        s_e = state.s[:, :1, None]
        d_i = lay.conf_alo[r, e] - half - s_i
        d_e = lay.conf_blo[r, e] - half - s_e
        live = (ok & (lay.conf_ahi[r, e] + half - s_i > 0) & (lay.conf_bhi[r, e] + half - s_e > 0)
                & (d_i < R) & (d_e < R))
        # urgency max(d_e, 0) / max(v_ego, 1): one ego speed per world, so the nearest entry
        k = np.where(live, np.maximum(d_e, 0), np.inf).argmin(-1)[..., None]
        take = lambda x: np.take_along_axis(x, k, -1)[..., 0]  # noqa: E731
        return take(live), take(d_i), take(d_e), take(lay.conf_a_yields[r, e])

    def decide(self, state: WorldState) -> np.ndarray:
        """Speed actions (n_worlds, n_social), int64."""
        a = super().decide(state)
        has, d_own, d_ego, gives_way = self.ego_block(state)
        t_own = np.maximum(d_own, 0) / np.maximum(state.v[:, 1:], 1.0)
        # a standing ego is not waited for (the scripted model's 0.1 m/s floor): the careful
        # ego waits at its stop line for the vehicle, and waiting for it would jam both
        t_ego = np.maximum(d_ego, 0) / np.maximum(state.v[:, :1], self.ego_speed_floor)
        margin = self.margin(state.beta[:, 1:]) - np.where(gives_way, 0.0, self.priority_relief)
        wait = has & (d_own > 0) & (d_own < self.horizon) & (t_ego < t_own + margin)
        return np.where(wait, 0, a)


class ScriptedExpert:
    """The scripted β-model's decisions as discrete speed actions (see the module docstring).

    Parameters
    ----------
    horizon : float
        A stop gap (distance to the entry the model waits before) below this [m] is
        "stop" (action 0); a farther one, or none, is "drive at the desired speed".
    """

    def __init__(self, horizon: float = 15.0) -> None:
        self.horizon = horizon

    def decide(self, state: WorldState) -> np.ndarray:
        """Speed actions (n_worlds, n_social), int64 (0 for empty slots)."""
        speeds = np.asarray(state.config.social_speeds, float)
        gap = ScriptedSocial.stop_gaps(state)[:, 1:]
        go = np.abs(state.v_des[:, 1:, None] - speeds).argmin(-1)
        a = np.where(gap < self.horizon, 0, go)
        return np.where(state.valid[:, 1:], a, 0).astype(np.int64)


def make_expert(name: str, horizon: float = 15.0):
    """The expert ``name`` (one of :data:`EXPERTS`)."""
    if name == "scripted":
        return ScriptedExpert(horizon)
    if name == "gap-rule":
        return GapRule(horizon)
    if name == "gap-rule-ego":
        return EgoGapRule(horizon, **EGO_RULE_DEFAULTS)
    raise InputError(f"unknown imitation expert {name!r}; use one of {', '.join(EXPERTS)}")


class Demonstrations(NamedTuple):
    """The expert's present agent samples.

    Attributes
    ----------
    obs : ndarray (N, AGENT_OBS_DIM) float32
    actions : ndarray (N,) int64
        The expert's action.
    returns : ndarray (N,) float32
        Discounted return of ``r1 + β·r2`` from the sample on (0 bootstrap at the end).
    """

    obs: np.ndarray
    actions: np.ndarray
    returns: np.ndarray


def collect_demonstrations(env: MultiAgentSocialEnv, expert, n_steps: int, gamma: float,
                           driver=None) -> Demonstrations:
    """Roll ``env`` for ``n_steps`` policy steps; the expert's action at every present sample.

    Parameters
    ----------
    env : MultiAgentSocialEnv
        Reset here.
    expert : object with ``decide(state) -> actions (n_worlds, n_social)``
        Gives the labels.
    n_steps : int
    gamma : float
        Discount per policy step of the returns.
    driver : callable, optional
        ``(obs (n, D) of the present slots) -> actions (n,)``: who drives. None: the expert
        (plain behaviour cloning); the clone being trained: DAgger (Ross et al. 2011) —
        the expert labels the states the clone's own mistakes lead to, which a clone
        trained only on the expert's states never saw. The returns are the driver's.
    """
    obs, present = env.reset()
    T, (W, S), D = n_steps, present.shape, obs.shape[-1]
    obs_b = np.zeros((T, W, S, D), np.float32)
    act_b = np.zeros((T, W, S), np.int64)
    rew_b = np.zeros((T, W, S))
    pres_b = np.zeros((T, W, S), bool)
    done_b = np.zeros((T, W, S), bool)
    for t in range(T):
        obs_b[t], pres_b[t] = obs, present
        a = expert.decide(env.state)
        act_b[t] = a
        if driver is not None:
            a = np.zeros_like(a)
            if present.any():
                a[present] = driver(obs[present])
        obs, r, done, _, _ = env.step(a)
        rew_b[t], done_b[t] = r, done
        present = env.state.valid[:, 1:].copy()
    # λ = 1 with zero values: the discounted reward sums, a reset cuts with a 0 bootstrap
    _, ret = gae(rew_b, np.zeros((T + 1, W, S)), pres_b, done_b, done_b, gamma, 1.0)
    m = pres_b
    return Demonstrations(obs=obs_b[m], actions=act_b[m], returns=ret[m].astype(np.float32))


def concat(parts: list[Demonstrations]) -> Demonstrations:
    """The samples of several demonstration sets in one."""
    return Demonstrations(*(np.concatenate(x) for x in zip(*parts, strict=True)))


def sampling_driver(model, gen: torch.Generator):
    """``obs -> actions`` sampled from ``model.policy`` with ``gen`` (the clone driving in a DAgger round)."""

    def drive(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            p = torch.softmax(model.policy(torch.from_numpy(obs)), -1)
        return torch.multinomial(p, 1, generator=gen).squeeze(1).numpy()

    return drive


def behaviour_cloning(model, demos: Demonstrations, epochs: int, minibatch: int, lr: float,
                      gen: torch.Generator, vf_coef: float = 0.5) -> list[dict[str, float]]:
    """Fit ``model.policy`` to the expert's actions (cross-entropy) and ``model.value`` to its returns.

    Parameters
    ----------
    model : GuidePolicies or MetaPolicy
        Trained in place (each sample through the head of its own β, as in PPO).
    demos : Demonstrations
    epochs, minibatch : int
    lr : float
        Adam learning rate (a fresh optimiser: PPO's starts after this).
    gen : torch.Generator
        Source of the shuffles.
    vf_coef : float
        Weight of the value loss.

    Returns
    -------
    list of dict
        Per epoch: mean ``imitation_loss`` (cross-entropy, nats), ``value_loss`` and
        ``accuracy`` (argmax = expert action) over the epoch's minibatches; entry 0 is the
        untrained network on the whole set.
    """
    if len(demos.actions) == 0:
        raise InputError("behaviour cloning: the demonstrations hold no social vehicle")
    obs = torch.from_numpy(demos.obs)
    act = torch.from_numpy(demos.actions)
    ret = torch.from_numpy(demos.returns)
    opt = torch.optim.Adam(model.parameters(), lr=lr)

    def losses(idx):
        logits = model.policy(obs[idx])
        ce = torch.nn.functional.cross_entropy(logits, act[idx])
        vl = ((model.value(obs[idx]) - ret[idx]) ** 2).mean()
        acc = (logits.argmax(-1) == act[idx]).float().mean()
        return ce, vl, acc

    with torch.no_grad():
        ce, vl, acc = losses(torch.arange(len(act)))
    history = [{"epoch": 0, "imitation_loss": float(ce), "value_loss": float(vl), "accuracy": float(acc)}]
    n = len(act)
    for epoch in range(1, epochs + 1):
        perm = torch.randperm(n, generator=gen)
        rows = []
        for lo in range(0, n, minibatch):
            ce, vl, acc = losses(perm[lo:lo + minibatch])
            opt.zero_grad()
            (ce + vf_coef * vl).backward()
            opt.step()
            rows.append((float(ce.detach()), float(vl.detach()), float(acc)))
        m = np.mean(rows, axis=0)
        history.append({"epoch": epoch, "imitation_loss": float(m[0]), "value_loss": float(m[1]),
                        "accuracy": float(m[2])})
    return history
