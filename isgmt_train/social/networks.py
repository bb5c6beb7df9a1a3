"""The social networks in torch: the meta-policy's MLP, the guides' multi-head MLP, the critics.

Every network reads the agent observation of :func:`isgmt_train.sim.multiagent.agent_observations`
(own β at column 1) and is an MLP whose linear layers sit in a ``ModuleList`` named
``layers``: the state dict keys ``layers.{i}.weight`` / ``layers.{i}.bias`` are the layout
:mod:`isgmt_train.sim.learned_social` reads, so a trained actor is saved as it is and runs
in the simulator without torch.

- :class:`SocialMLP`: obs -> ``n_out`` outputs (the meta-policy's logits over the speed
  actions; a critic's values).
- The guides are one :class:`SocialMLP` with ``n_heads × n_actions`` outputs: head ``k``
  (β̄_k) is the slice ``[k·n_actions, (k+1)·n_actions)`` (:func:`head_logits`); see
  ``docs/social.md`` for why one trunk with nine heads instead of nine networks.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from isgmt_train.sim.learned_social import network_spec
from isgmt_train.sim.multiagent import AGENT_OBS_DIM

__all__ = ["SocialMLP", "head_logits"]

_ACT = {"tanh": nn.Tanh, "relu": nn.ReLU}


class SocialMLP(nn.Module):
    """An MLP over agent observations.

    Parameters
    ----------
    hidden : sequence of int
        Hidden widths.
    n_out : int
        Outputs (logits or values).
    activation : {"tanh", "relu"}
    out_gain : float
        Orthogonal-init gain of the last layer (0.01 for policy logits: a near-uniform
        start; 1 for values).

    Attributes
    ----------
    sample_block_steps : int
        How the actor's actions are sampled (recorded in :meth:`spec`; set by training).
    """

    def __init__(self, hidden: Sequence[int] = (64, 64), n_out: int = 3, activation: str = "tanh",
                 out_gain: float = 0.01) -> None:
        super().__init__()
        self.hidden = [int(h) for h in hidden]
        self.n_out = int(n_out)
        self.activation = activation
        self.sample_block_steps = 1
        sizes = [AGENT_OBS_DIM, *self.hidden, self.n_out]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:], strict=True))
        self._act = _ACT[activation]()
        for k, lin in enumerate(self.layers):
            nn.init.orthogonal_(lin.weight, gain=out_gain if k == len(self.layers) - 1 else 2 ** 0.5)
            nn.init.zeros_(lin.bias)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Outputs of shape (n, n_out) for observations (n, AGENT_OBS_DIM)."""
        h = obs
        for k, lin in enumerate(self.layers):
            h = lin(h)
            if k < len(self.layers) - 1:
                h = self._act(h)
        return h

    def spec(self) -> dict:
        """The sidecar ``network`` entry (:func:`isgmt_train.sim.learned_social.network_spec`)."""
        return network_spec(self.hidden, self.n_out, self.activation, self.sample_block_steps)


def head_logits(out: torch.Tensor, head: torch.Tensor, n_actions: int) -> torch.Tensor:
    """Rows' own head of a multi-head output.

    Parameters
    ----------
    out : Tensor of shape (n, n_heads · n_actions)
    head : Tensor of shape (n,), int64
        Head index of each row.
    n_actions : int

    Returns
    -------
    Tensor of shape (n, n_actions)
    """
    return out.view(out.shape[0], -1, n_actions)[torch.arange(out.shape[0]), head]
