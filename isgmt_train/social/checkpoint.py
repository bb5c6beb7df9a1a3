"""Checkpoints of ``isgmt-train social``: what a stopped run needs to continue to the same files.

A checkpoint is one file, ``<work folder>/checkpoint.pt`` (the name the ego commands
use, so the CLI's ``OUT.partial`` handling is shared), written atomically after every
``checkpoint_every`` PPO rollouts and at the end of each phase. It holds

- ``phase``: ``"guides"`` (training the guides), ``"meta"`` (the guides are done,
  training the meta-policy) or ``"trained"`` (both done: only the measurements are left);
- ``model`` / ``optimizer``: the phase's network and Adam state; ``guides`` (from the
  meta phase on) and ``meta`` (``"trained"``): the finished networks;
- ``generator``: the torch generator of the phase (sampled actions, minibatch shuffles)
  and torch's global RNG state;
- ``world``: the simulator's worlds mid-episode (every array of the
  :class:`~isgmt_train.sim.state.WorldState` and its memoised heading trigonometry and
  ego observation, as ``.npz`` bytes), so the next rollout continues the same episodes;
- ``state``: JSON text: the run's settings, the phase's counters (world, slot and agent
  steps, wall time so far), its history, and the finished phases' histories and costs.

An uninterrupted run computes exactly what a resumed one does: checkpointing only reads.
The file is read with ``torch.load(weights_only=True)`` (no pickled objects).
"""

from __future__ import annotations

import io
import os
from typing import Any

import numpy as np

from isgmt_train.checkpoint_file import CHECKPOINT_NAME, CheckpointFile, check_same_run

__all__ = ["CHECKPOINT_NAME", "SocialCheckpoint", "check_same_run", "decode_world", "encode_world"]
_FORMAT = "isgmt-social-checkpoint"
_SCHEMA = 1
#: Memoised arrays of a state that a step made, kept so a restored state equals it.
_MEMOS = ("_trig", "_ego_obs")


def encode_world(state: Any) -> bytes:
    """Every array of a :class:`~isgmt_train.sim.state.WorldState` (and its memos) as ``.npz`` bytes."""
    arrays = {name: getattr(state, name) for name in state.array_fields()}
    memo = state.__dict__
    if "_trig" in memo:
        arrays["_trig_cos"], arrays["_trig_sin"] = memo["_trig"]
    if "_ego_obs" in memo:
        arrays["_ego_obs"] = memo["_ego_obs"]
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def decode_world(blob: bytes, config: Any, layout: Any) -> Any:
    """The state :func:`encode_world` wrote, on the given config and layout (bit-identical arrays)."""
    from isgmt_train.sim.state import WorldState

    with np.load(io.BytesIO(blob), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    memo_trig = (arrays.pop("_trig_cos"), arrays.pop("_trig_sin")) if "_trig_cos" in arrays else None
    memo_obs = arrays.pop("_ego_obs", None)
    state = WorldState(config=config, layout=layout, **arrays)
    if memo_trig is not None:
        object.__setattr__(state, "_trig", memo_trig)
    if memo_obs is not None:
        object.__setattr__(state, "_ego_obs", memo_obs)
    return state


class SocialCheckpoint(CheckpointFile):
    """The checkpoint file of one social run (``<folder>/checkpoint.pt``).

    Parameters
    ----------
    folder : path-like
        The run's work folder.
    """

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        super().__init__(folder, fmt=_FORMAT, schema=_SCHEMA, label="isgmt social-training checkpoint")

    def save(self, tensors: dict[str, Any], world: bytes | None, state: dict[str, Any]) -> None:
        """Write the tensors (state dicts, RNG states), the worlds and the JSON-able ``state``, atomically.

        Parameters
        ----------
        tensors : dict
            Values torch saves weights-only (state dicts, ``ByteTensor`` RNG states).
        world : bytes or None
            :func:`encode_world` of the phase's worlds (None between phases).
        state : dict
            Settings, counters and histories (floats kept exactly).
        """
        import torch

        entries = dict(tensors)
        if world is not None:
            entries["world"] = torch.frombuffer(bytearray(world), dtype=torch.uint8)
        self.write(entries, state)

    def load(self) -> dict[str, Any]:
        """The checkpoint's entries; ``state`` parsed, ``world`` as bytes (None if absent).

        Raises
        ------
        InputError
            Not a social checkpoint of this isgmt, or not readable weights-only.
        """
        out = self.read()
        out["world"] = out["world"].numpy().tobytes() if "world" in out else None
        return out
