"""The output folder of a training command (ego and social): staged, resumable, refused when in the way.

A run writes into ``OUT.partial`` beside ``--out`` (its checkpoint included) and the
finished folder is swapped into place (``commit_folder``), so ``--out`` is either the
previous finished run or the new one.
"""

from __future__ import annotations

from pathlib import Path

from isgmt_train.checkpoint_file import CHECKPOINT_NAME


def partial_folder(out_dir: Path) -> Path:
    """Where a run into ``out_dir`` writes until it is complete: ``OUT.partial`` beside it."""
    return out_dir.with_name(out_dir.name + ".partial")


def check_resume_flags(resume: bool, overwrite: bool) -> None:
    """Refuse ``--resume`` with ``--overwrite`` (before anything is locked or written).

    Raises
    ------
    InputError
        Both are given.
    """
    from isgmt_data.errors import InputError

    if resume and overwrite:
        raise InputError("--resume and --overwrite exclude each other: continue the run, or start again")


def prepare_out(out_dir: Path, resume: bool, overwrite: bool) -> Path | None:
    """Refuse or clear what is in the way of a run into ``out_dir``.

    Parameters
    ----------
    out_dir : Path
        ``--out``, checked already (``check_output``) and locked (``claim_output``).
    resume, overwrite : bool
        The command's ``--resume`` / ``--overwrite`` (they exclude each other).

    Returns
    -------
    Path or None
        The staging folder to write into (an interrupted run's, to continue from its
        checkpoint), or None when ``--resume`` finds a finished run: nothing is left to do.

    Raises
    ------
    InputError
        Both flags; a file where the staging folder goes; an interrupted run without
        ``--resume`` / ``--overwrite``; a finished run without either.
    """
    from isgmt_data.cli.common import discard_folder
    from isgmt_data.errors import InputError

    check_resume_flags(resume, overwrite)
    partial = partial_folder(out_dir)
    finished = out_dir.is_dir() and any(out_dir.iterdir())
    if partial.exists() and not partial.is_dir():
        raise InputError(f"{partial} is a file; it is where --out {out_dir} is written: remove it")
    if overwrite:
        discard_folder(partial)
    elif partial.is_dir():
        if not resume:
            raise InputError(f"--out {out_dir}: an interrupted run is kept in {partial}; pass --resume "
                             "to continue it or --overwrite to start again")
        if not (partial / CHECKPOINT_NAME).is_file():
            discard_folder(partial)  # stopped before its first checkpoint: nothing to continue
    elif finished:
        if not resume:
            raise InputError(f"--out {out_dir} holds a finished run; pass --overwrite to replace it, "
                             "or choose another --out")
        return None
    return partial
