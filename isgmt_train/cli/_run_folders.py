"""The output folder of a training command (ego and social): staged, resumable, refused when in the way.

A run writes into ``OUT.partial`` beside ``--out`` (its checkpoint included) and the
finished folder is swapped into place (``commit_folder``), so ``--out`` is either the
previous finished run or the new one.
"""

from __future__ import annotations

from collections.abc import Sequence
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


def check_run_folder(out_dir: Path, resume: bool, overwrite: bool, inputs: Sequence[Path | str] = ()) -> None:
    """The up-front checks of a training command's ``--out``, before any work or lock.

    ``--out`` and its ``OUT.partial`` must be creatable folders that are none of ``inputs``
    (``check_output``), and ``--resume`` / ``--overwrite`` must not both be given.

    Raises
    ------
    InputError
        Any of these fails.
    """
    from isgmt_data.cli.common import check_output

    check_output(out_dir, "folder", inputs=list(inputs))
    check_output(partial_folder(out_dir), "folder", inputs=list(inputs))
    check_resume_flags(resume, overwrite)


def start_run_folder(out_dir: Path, resume: bool, overwrite: bool) -> Path | None:
    """Lock ``--out`` for this run and return the folder to write into.

    Call it once every input is checked: from here on the run writes. A second run on the
    same ``--out`` is refused, naming this one (``claim_output``).

    Returns
    -------
    Path or None
        As :func:`prepare_out`; None (with a line on stdout saying so) when ``--resume``
        finds a finished run.
    """
    import typer

    from isgmt_data.cli.common import claim_output

    claim_output(out_dir)
    work = prepare_out(out_dir, resume, overwrite)
    if work is None:
        typer.echo(f"nothing to resume: {out_dir} holds a finished run (no {partial_folder(out_dir).name})")
    return work
