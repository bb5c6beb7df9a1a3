"""The checkpoint file of a resumable training run: one weights-only torch blob, written atomically.

Ego training (:mod:`isgmt_train.ego.checkpoint`) and social training
(:mod:`isgmt_train.social.checkpoint`) each keep ``<folder>/checkpoint.pt``: a dict of
tensors and plain values with a format tag and a schema number, and a JSON text ``state``
(floats kept exactly). It is written to a temporary beside it and renamed, so a run killed
at any instant leaves the previous checkpoint or the new one, whole; it is read with
``torch.load(weights_only=True)``, so no pickled object (no code) can be in it. What the
blob holds besides ``state`` is each trainer's own business.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import Any

from isgmt_data._atomic import write_bytes_atomic
from isgmt_data.errors import InputError
from isgmt_data.provenance import json_default

__all__ = ["CHECKPOINT_NAME", "CheckpointFile", "check_same_run"]

#: File name of a run's checkpoint in its work folder (what the CLI's ``OUT.partial``
#: handling looks for, ``isgmt_train/cli/_run_folders.py``).
CHECKPOINT_NAME = "checkpoint.pt"


class CheckpointFile:
    """``<folder>/checkpoint.pt`` of one kind of run.

    Parameters
    ----------
    folder : path-like
        The run's work folder.
    fmt : str
        The format tag written into the blob and required when it is read.
    schema : int
        The blob layout's version; another one is refused.
    label : str
        How messages name the kind (``"isgmt checkpoint"``).
    """

    def __init__(self, folder: str | os.PathLike[str], *, fmt: str, schema: int, label: str) -> None:
        self.path = Path(folder) / CHECKPOINT_NAME
        self._fmt, self._schema, self._label = fmt, int(schema), label

    def exists(self) -> bool:
        """Whether a checkpoint was written."""
        return self.path.is_file()

    def write(self, entries: dict[str, Any], state: dict[str, Any]) -> None:
        """Write ``entries`` (tensors, state dicts, numbers) and the JSON-able ``state``, atomically."""
        import torch

        blob = {"format": self._fmt, "schema": self._schema, **entries,
                "state": json.dumps(state, default=json_default, allow_nan=True)}
        buf = io.BytesIO()
        torch.save(blob, buf)
        write_bytes_atomic(self.path, buf.getvalue())

    def read(self) -> dict[str, Any]:
        """The blob's entries with ``state`` parsed.

        Raises
        ------
        InputError
            Unreadable weights-only, or not this kind and version of checkpoint.
        """
        import torch

        try:
            blob = torch.load(self.path, map_location="cpu", weights_only=True)
        except Exception as exc:  # anything torch refuses: foreign or damaged bytes
            raise InputError(f"checkpoint {self.path}: unreadable ({type(exc).__name__}); "
                             "rerun with --overwrite to start again") from None
        if not isinstance(blob, dict) or blob.get("format") != self._fmt or blob.get("schema") != self._schema:
            raise InputError(f"checkpoint {self.path}: not an {self._label} of this version; "
                             "rerun with --overwrite to start again")
        out = dict(blob)
        out["state"] = json.loads(blob["state"])
        return out

    def remove(self) -> None:
        """Delete the checkpoint (a finished run's folder keeps only its outputs)."""
        self.path.unlink(missing_ok=True)


def check_same_run(saved: dict[str, Any], current: dict[str, Any], where: Path, what: str = "run") -> None:
    """Refuse to resume a checkpoint that other settings started.

    Parameters
    ----------
    saved, current : dict
        The settings the checkpoint was started with, and this run's.
    where : Path
        The run's folder (named in the message).
    what : str
        How the message names the run (``"run"``, ``"social run"``).

    Raises
    ------
    InputError
        Naming the first settings that differ.
    """
    diff = sorted(k for k in set(saved) | set(current) if saved.get(k) != current.get(k))
    if diff:
        shown = "; ".join(f"{k}: {saved.get(k)!r} then, {current.get(k)!r} now" for k in diff[:3])
        raise InputError(f"--resume: the {what} in {where} was started with other settings ({shown}); "
                         "resume with the same options, or pass --overwrite to start again")
