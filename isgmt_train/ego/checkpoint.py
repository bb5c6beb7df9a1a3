"""Training checkpoints: what a stopped ``gep|gis|nep|ceis`` run needs to continue to the same result.

A checkpoint is one file, ``<out_dir>/checkpoint.pt``, written atomically (a temporary
beside it, then a rename), so a run killed at any instant leaves the previous checkpoint
or the new one, whole. It holds

- ``policy``: the SB3 policy's state dict (tensors);
- ``optimizer``: Adam's state dict (moments and step counts, plain tensors and numbers);
- ``state``: a JSON text with the run's own state: the config it was started with, the
  PPO step count, the training callback's accumulators, and for CEIS the finished
  rounds, their proposals and learnability counts.

It is read with ``torch.load(weights_only=True)``: no pickled object, hence no code, in
it. The random state needs no bytes of its own: every training chunk starts by seeding
torch, numpy, Python's ``random`` and the simulator worlds from ``(seed, chunk)``
(:func:`isgmt_train.ego.train.train_model`; :func:`~isgmt_train.ego.train.restore_model`
rebuilds the model), so where a run stops decides its RNG state,
and a resumed run reseeds exactly as the uninterrupted run does at that point.

Densities in the state (CE proposals) are stored by their parameters, not their specs:
a spec rounds weights to six digits, and a resumed run must draw the same β.
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from isgmt_data.errors import InputError
from isgmt_train.checkpoint_file import CHECKPOINT_NAME, CheckpointFile, check_same_run

__all__ = ["CHECKPOINT_NAME", "Checkpoint", "check_same_run", "decode_density", "encode_density",
           "same_density"]

_FORMAT = "isgmt-checkpoint"
_SCHEMA = 1


def encode_density(d: Any) -> dict[str, Any]:
    """A CE proposal (Normal, TruncNormal, Uniform or a Mixture of them) as exact JSON.

    Raises
    ------
    ValueError
        Another density type (a programming error: CE proposals are these).
    """
    from isgmt_data.density.distributions import Mixture, Normal, TruncNormal, Uniform

    if isinstance(d, TruncNormal):
        return {"type": "truncnormal", "mu": d.mu, "sigma": d.sigma, "lo": d.lo, "hi": d.hi}
    if isinstance(d, Normal):
        return {"type": "normal", "mu": d.mu, "sigma": d.sigma}
    if isinstance(d, Uniform):
        return {"type": "uniform", "lo": d.lo, "hi": d.hi}
    if isinstance(d, Mixture):
        return {"type": "mixture", "weights": [float(w) for w in d.weights],
                "components": [encode_density(c) for c in d.components]}
    raise ValueError(f"cannot checkpoint a density of type {type(d).__name__}")


def decode_density(doc: dict[str, Any]) -> Any:
    """The density :func:`encode_density` wrote, with bit-identical parameters."""
    from isgmt_data.density.distributions import Mixture, Normal, TruncNormal, Uniform

    kind = doc["type"]
    if kind == "truncnormal":
        return TruncNormal(doc["mu"], doc["sigma"], doc["lo"], doc["hi"])
    if kind == "normal":
        return Normal(doc["mu"], doc["sigma"])
    if kind == "uniform":
        return Uniform(doc["lo"], doc["hi"])
    if kind == "mixture":
        m = Mixture([decode_density(c) for c in doc["components"]], doc["weights"])
        # the weights as they were: normalising already normalised weights again can move
        # their last bits
        m.weights = np.asarray(doc["weights"], np.float64)
        return m
    raise InputError(f"checkpoint: unknown density type {kind!r}")


def same_density(d: Any) -> Any:
    """``decode_density(encode_density(d))``: what a resumed run holds instead of ``d``.

    An uninterrupted run uses this too, so that both compute with the same objects.
    """
    return decode_density(json.loads(json.dumps(encode_density(d))))


class Checkpoint(CheckpointFile):
    """The checkpoint file of one ego run (``<folder>/checkpoint.pt``).

    Parameters
    ----------
    folder : path-like
        The run's output folder.
    """

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        super().__init__(folder, fmt=_FORMAT, schema=_SCHEMA, label="isgmt checkpoint")

    def save(self, model: Any, state: dict[str, Any]) -> None:
        """Write ``model``'s policy and optimizer and the JSON-able ``state``, atomically.

        Parameters
        ----------
        model : stable_baselines3.PPO or None
            None before any training (nothing but ``state`` to keep).
        state : dict
            The run's own state (JSON-able; floats are kept exactly).
        """
        entries: dict[str, Any] = {}
        if model is not None:
            entries["policy"] = {k: v.detach().cpu().clone() for k, v in model.policy.state_dict().items()}
            entries["optimizer"] = model.policy.optimizer.state_dict()
            entries["num_timesteps"] = int(model.num_timesteps)
        self.write(entries, state)

    def load(self) -> dict[str, Any]:
        """The checkpoint: ``state`` (dict), and ``policy``, ``optimizer``, ``num_timesteps`` if saved.

        Raises
        ------
        InputError
            Not a checkpoint of this isgmt, or not readable weights-only.
        """
        return self.read()
