"""The meta-policy π(a | s, β) over β ~ U(β_min, β_max), regularised towards the guides (paper eq. 3).

Loss: ``PPO + c · Σ_β̄ 1(|β̄ − β| ≤ d) · KL(π*_β̄(·|s) ‖ π(·|s, β))`` over the visited
states, the KL in closed form for the discrete speed actions:
``Σ_a π*_β̄(a|s) (log π*_β̄(a|s) − log π(a|s, β))``. The guides are evaluated once per
rollout on the visited states with β replaced by β̄ (:func:`guide_targets`), so the
minibatch loss only needs the meta-policy's own logits.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from isgmt_train.social.guides import BETA_BARS, GuidePolicies
from isgmt_train.social.networks import SocialMLP

__all__ = ["MetaPolicy", "distil_guides", "guide_kl", "guide_mask", "guide_targets"]


class MetaPolicy(torch.nn.Module):
    """Actor (logits over the speed actions; the shipped network) and critic, β from the observation.

    Parameters
    ----------
    hidden : sequence of int
    n_actions : int
    """

    def __init__(self, hidden: Sequence[int] = (64, 64), n_actions: int = 3) -> None:
        super().__init__()
        self.actor = SocialMLP(hidden, n_actions)
        self.critic = SocialMLP(hidden, 1, out_gain=1.0)

    def policy(self, obs: torch.Tensor) -> torch.Tensor:
        """Logits (n, n_actions)."""
        return self.actor(obs)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """Values (n,)."""
        return self.critic(obs).squeeze(-1)


def guide_mask(beta: np.ndarray, d: float) -> np.ndarray:
    """``1(|β̄_k − β| ≤ d)`` of shape (n, 9) for βs (n,) (a 1e-9 tolerance keeps β = β̄ ± d in)."""
    return np.abs(BETA_BARS[None, :] - np.asarray(beta, float)[:, None]) <= d + 1e-9


def guide_targets(guides: GuidePolicies, obs: np.ndarray, d: float, chunk: int = 65536):
    """The guides' action probabilities at the visited states, where they enter the KL.

    Parameters
    ----------
    guides : GuidePolicies
    obs : ndarray of shape (n, AGENT_OBS_DIM)
        Visited states (β in column 1).
    d : float
        Window half-width of eq. 3.

    Returns
    -------
    probs : Tensor of shape (n, 9, n_actions), float32
        π*_β̄k(·|s) (zero outside the window).
    mask : Tensor of shape (n, 9), bool
    """
    mask = guide_mask(obs[:, 1], d)
    probs = torch.zeros((len(obs), len(BETA_BARS), guides.n_actions))
    x_all = torch.from_numpy(obs)
    with torch.no_grad():
        for k in range(len(BETA_BARS)):
            rows = np.flatnonzero(mask[:, k])
            for lo in range(0, len(rows), chunk):
                r = torch.from_numpy(rows[lo:lo + chunk])
                probs[r, k] = guides.log_probs_at(x_all[r], k).exp()
    return probs, torch.from_numpy(mask)


def guide_kl(logits: torch.Tensor, probs: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Per-row ``Σ_k mask_k · KL(π*_k ‖ π)`` in closed form, shape (n,).

    Parameters
    ----------
    logits : Tensor (n, n_actions)
        The meta-policy's logits.
    probs : Tensor (n, 9, n_actions)
        Guide probabilities.
    mask : Tensor (n, 9), bool
    """
    logq = torch.log_softmax(logits, dim=-1)[:, None, :]
    logp = torch.log(probs.clamp_min(1e-12))
    kl = (probs * (logp - logq)).sum(-1)
    return (kl * mask).sum(-1)


def distil_guides(meta: MetaPolicy, guides: GuidePolicies, obs: np.ndarray, d: float, epochs: int,
                  minibatch: int, lr: float, gen: torch.Generator, lr_decay: bool = False) -> list[dict[str, float]]:
    """Fit ``meta``'s actor to the guides by eq. 3's KL term alone.

    At the states ``obs`` (visited with β ~ U(β_min, β_max)), minimise the mean of
    ``Σ_β̄ 1(|β̄ − β| ≤ d)·KL(π*_β̄(·|s) ‖ π(·|s, β))`` (:func:`guide_kl`) by Adam. Used
    before the meta phase's PPO (``SocialTrainConfig.distil_guides``: the phase starts
    where its regulariser is smallest) and after it (``SocialTrainConfig.polish_epochs``:
    the PPO phase's ≈ 1,000 gradient steps leave the meta-policy several times farther
    from the guides than eq. 3's minimiser, docs/social.md).

    Parameters
    ----------
    meta : MetaPolicy
        Trained in place (actor only; the critic is left as it is).
    guides : GuidePolicies
    obs : ndarray of shape (n, AGENT_OBS_DIM)
        Visited states, β in column 1.
    d : float
        Window half-width of eq. 3.
    epochs, minibatch : int
    lr : float
        Adam learning rate (a fresh optimiser).
    gen : torch.Generator
        Source of the shuffles.
    lr_decay : bool
        Lower the learning rate along a cosine from ``lr`` to 0 over the epochs (False: constant).

    Returns
    -------
    list of dict
        Per epoch the mean ``guide_kl`` over its minibatches; entry 0 is the network before.
    """
    probs, mask = guide_targets(guides, obs, d)
    x = torch.from_numpy(obs)
    opt = torch.optim.Adam(meta.actor.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs) if lr_decay else None
    with torch.no_grad():
        history = [{"epoch": 0, "guide_kl": float(guide_kl(meta.policy(x), probs, mask).mean())}]
    n = len(x)
    for epoch in range(1, epochs + 1):
        perm = torch.randperm(n, generator=gen)
        vals = []
        for lo in range(0, n, minibatch):
            idx = perm[lo:lo + minibatch]
            loss = guide_kl(meta.policy(x[idx]), probs[idx], mask[idx]).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            vals.append(float(loss.detach()))
        if sched is not None:
            sched.step()
        history.append({"epoch": epoch, "guide_kl": float(np.mean(vals))})
    return history
