"""Batched PPO over the multi-agent view: one rollout buffer for every social slot of every world.

Why not stable-baselines3: SB3's PPO is one agent per env. Here every world holds up to
``n_social`` agents that appear and vanish mid-episode, share one set of parameters,
and must be masked out while absent; wrapping each slot as an SB3 env would step dead
slots, mix their zeros into the losses and pay SB3's per-env Python bookkeeping per
slot. The buffer below keeps the (step, world, slot) layout of the simulator, so the
advantage recursion is vectorised over all slots, and only present slots enter the
network, the losses, the advantages and the value targets (docs/social.md has the
measurement).

Per slot the trajectory of one vehicle is cut where it ends: a vehicle that left or
collided (``env.last_terminal``) is terminal (no bootstrap); a vehicle cut off by its
world's reset (the ego's episode ended) is bootstrapped with its own last value
(the final observation of the world is gone with the reset; the value of the state it
was last seen in is the nearest estimate). A slot refilled by a new vehicle starts a new
trajectory.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

from isgmt_train.sim.learned_social import action_uniforms
from isgmt_train.sim.multiagent import MultiAgentSocialEnv

__all__ = ["PPOConfig", "Rollout", "collect_rollout", "gae", "ppo_update"]


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters of the social stage.

    Attributes
    ----------
    n_envs : int
        Worlds stepped together (agents: ``n_envs × n_social`` slots).
    n_steps : int
        Policy steps per rollout.
    gamma, gae_lambda : float
        Discount per 0.1 s step and GAE λ.
    lr : float
        Adam learning rate.
    epochs, minibatch : int
        Passes over a rollout and agent samples per gradient step.
    clip, vf_coef, ent_coef, max_grad_norm : float
        PPO clip range, value and entropy weights, gradient clipping.
    sample_block : int
        Policy steps per vehicle that share one sampling uniform
        (:func:`isgmt_train.sim.learned_social.action_uniforms`; docs/social.md,
        "Coherent sampling").
    """

    n_envs: int = 128
    n_steps: int = 64
    gamma: float = 0.99
    gae_lambda: float = 0.95
    lr: float = 5e-4
    epochs: int = 3
    minibatch: int = 8192
    clip: float = 0.2
    vf_coef: float = 0.5
    ent_coef: float = 0.005
    max_grad_norm: float = 0.5
    sample_block: int = 1


class Rollout(NamedTuple):
    """The present agent samples of one rollout (N = present slot-steps).

    Attributes
    ----------
    obs : ndarray (N, AGENT_OBS_DIM) float32
    actions : ndarray (N,) int64
    logp : ndarray (N,) float32
        Log-probability of the action under the collecting policy.
    advantages, returns : ndarray (N,) float32
    mean_reward : float
        Mean reward per present agent step (``r1 + β·r2`` summed over the policy step).
    slot_steps : int
        Slot-steps stepped (present or not): ``n_steps × n_envs × n_social``.
    world_steps : int
        Env (world) steps: ``n_steps × n_envs``.
    """

    obs: np.ndarray
    actions: np.ndarray
    logp: np.ndarray
    advantages: np.ndarray
    returns: np.ndarray
    mean_reward: float
    slot_steps: int
    world_steps: int


def gae(rewards, values, present, done, terminal, gamma: float, lam: float):
    """Advantages and value targets per slot with presence masks.

    Parameters
    ----------
    rewards, present, done, terminal : ndarray of shape (T, W, S)
        Slot rewards; the slot held a vehicle during step t; that vehicle's trajectory
        ended at step t (left, collided or cut off by a world reset); it ended by itself
        (left or collided: no bootstrap).
    values : ndarray of shape (T + 1, W, S)
        Value estimates of the slots at each step's start (row T: after the last step).
    gamma, lam : float

    Returns
    -------
    advantages, returns : ndarray of shape (T, W, S)
        Zero where the slot was absent.
    """
    T = rewards.shape[0]
    adv = np.zeros_like(rewards, dtype=np.float64)
    nxt = np.zeros(rewards.shape[1:])
    for t in range(T - 1, -1, -1):  # over steps only: each step is vectorised over every slot
        cont = present[t] & ~done[t]
        truncated = done[t] & ~terminal[t] & present[t]
        next_v = np.where(cont, values[t + 1], np.where(truncated, values[t], 0.0))
        delta = rewards[t] + gamma * next_v - values[t]
        nxt = np.where(present[t], delta + gamma * lam * np.where(cont, nxt, 0.0), 0.0)
        adv[t] = nxt
    ret = np.where(present, adv + values[:-1], 0.0)
    return adv, ret


def collect_rollout(env: MultiAgentSocialEnv, obs: np.ndarray, present: np.ndarray,
                    policy: Callable[[torch.Tensor], torch.Tensor], value: Callable[[torch.Tensor], torch.Tensor],
                    cfg: PPOConfig, gen: torch.Generator):
    """Step ``env`` for ``cfg.n_steps`` with actions sampled from ``policy`` on the present slots.

    Parameters
    ----------
    env : MultiAgentSocialEnv
    obs, present : ndarray
        The env's current agent observations (W, S, D) and presence (W, S).
    policy, value : callable
        ``obs (n, D) -> logits (n, n_actions)`` and ``obs (n, D) -> values (n,)``.
    cfg : PPOConfig
    gen : torch.Generator
        Source of the sampled actions with ``cfg.sample_block == 1`` (seeded by the
        caller). With a block > 1 the actions are drawn by inverse CDF with the world
        streams' uniforms (:func:`action_uniforms`), the numbers the simulator draws for
        a learned policy, so one uniform holds per vehicle for the block's steps.

    Returns
    -------
    rollout : Rollout
    obs, present : ndarray
        The env's observations and presence after the rollout (to continue from).
    """
    T = cfg.n_steps
    W, S = present.shape
    D = obs.shape[-1]
    obs_b = np.zeros((T, W, S, D), np.float32)
    act_b = np.zeros((T, W, S), np.int64)
    logp_b = np.zeros((T, W, S), np.float32)
    val_b = np.zeros((T + 1, W, S))
    rew_b = np.zeros((T, W, S))
    pres_b = np.zeros((T, W, S), bool)
    done_b = np.zeros((T, W, S), bool)
    term_b = np.zeros((T, W, S), bool)
    for t in range(T):
        obs_b[t], pres_b[t] = obs, present
        a = np.zeros((W, S), np.int64)
        if present.any():
            x = torch.from_numpy(obs[present])
            with torch.no_grad():
                logits = policy(x)
                lp = torch.log_softmax(logits, dim=-1)
                if cfg.sample_block == 1:  # independent draws (what the shipped policies were trained with)
                    pick = torch.multinomial(lp.exp(), 1, generator=gen).squeeze(1)
                else:  # one uniform per vehicle and block of steps: the simulator's numbers
                    u = torch.from_numpy(action_uniforms(env.state, cfg.sample_block)[present])
                    cdf = lp.exp().double().cumsum(-1)
                    pick = (cdf < u[:, None] * cdf[:, -1:]).sum(-1).clamp(max=logits.shape[1] - 1)
                val_b[t][present] = value(x).numpy()
            a[present] = pick.numpy()
            logp_b[t][present] = lp.gather(1, pick[:, None]).squeeze(1).numpy()
        act_b[t] = a
        obs, r, done, _, _ = env.step(a)
        rew_b[t], done_b[t], term_b[t] = r, done, env.last_terminal
        present = env.state.valid[:, 1:].copy()
    if present.any():
        with torch.no_grad():
            val_b[T][present] = value(torch.from_numpy(obs[present])).numpy()
    adv, ret = gae(rew_b, val_b, pres_b, done_b, term_b, cfg.gamma, cfg.gae_lambda)
    m = pres_b
    roll = Rollout(obs=obs_b[m], actions=act_b[m], logp=logp_b[m], advantages=adv[m].astype(np.float32),
                   returns=ret[m].astype(np.float32), mean_reward=float(rew_b[m].mean()) if m.any() else 0.0,
                   slot_steps=T * W * S, world_steps=T * W)
    return roll, obs, present


def ppo_update(params, opt: torch.optim.Optimizer, roll: Rollout,
               policy: Callable[[torch.Tensor], torch.Tensor], value: Callable[[torch.Tensor], torch.Tensor],
               cfg: PPOConfig, gen: torch.Generator,
               extra_loss: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None) -> dict:
    """PPO epochs over a rollout's present samples.

    Parameters
    ----------
    params : iterable of torch.nn.Parameter
        What the gradient norm is clipped over.
    opt : torch.optim.Optimizer
    roll : Rollout
    policy, value : callable
        As in :func:`collect_rollout` (with gradients now).
    cfg : PPOConfig
    gen : torch.Generator
        Source of the minibatch shuffles.
    extra_loss : callable, optional
        ``(sample indices, logits) -> scalar`` added to the loss (the meta-policy's guide KL).

    Returns
    -------
    dict
        Mean policy loss, value loss, entropy, extra loss, approximate KL to the
        collecting policy and clip fraction over the last epoch.
    """
    params = list(params)
    n = len(roll.actions)
    obs = torch.from_numpy(roll.obs)
    act = torch.from_numpy(roll.actions)
    old = torch.from_numpy(roll.logp)
    adv = torch.from_numpy(roll.advantages)
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    ret = torch.from_numpy(roll.returns)
    stats: dict[str, list[float]] = {k: [] for k in ("policy_loss", "value_loss", "entropy", "extra_loss",
                                                     "approx_kl", "clip_fraction")}
    for epoch in range(cfg.epochs):
        perm = torch.randperm(n, generator=gen)
        for lo in range(0, n, cfg.minibatch):
            idx = perm[lo:lo + cfg.minibatch]
            logits = policy(obs[idx])
            lp_all = torch.log_softmax(logits, dim=-1)
            lp = lp_all.gather(1, act[idx][:, None]).squeeze(1)
            ratio = torch.exp(lp - old[idx])
            a = adv[idx]
            pl = -torch.min(ratio * a, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * a).mean()
            vl = ((value(obs[idx]) - ret[idx]) ** 2).mean()
            ent = -(lp_all.exp() * lp_all).sum(1).mean()
            xl = extra_loss(idx, logits) if extra_loss is not None else torch.zeros(())
            loss = pl + cfg.vf_coef * vl - cfg.ent_coef * ent + xl
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
            opt.step()
            if epoch == cfg.epochs - 1:
                with torch.no_grad():
                    stats["policy_loss"].append(float(pl))
                    stats["value_loss"].append(float(vl))
                    stats["entropy"].append(float(ent))
                    stats["extra_loss"].append(float(xl))
                    stats["approx_kl"].append(float((old[idx] - lp).mean()))
                    stats["clip_fraction"].append(float(((ratio - 1).abs() > cfg.clip).float().mean()))
    return {k: float(np.mean(v)) if v else 0.0 for k, v in stats.items()}
