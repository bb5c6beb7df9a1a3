"""What every isgmt command shares: error handling, exit codes, interruption, progress bars.

Commands parse arguments and call library functions; this module turns a user error
(:class:`~isgmt_data.errors.IsgmtError`, bad arguments) into one line on stderr and exit
code 2. ``--debug`` anywhere on the command line shows the traceback instead. SIGINT
(Ctrl-C) and SIGTERM stop a command with one line saying what was kept, and exit 130.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import signal
import sys
import tempfile
import threading
import traceback
from collections.abc import Sequence
from pathlib import Path

import typer

from isgmt_data.errors import IsgmtError

#: Exit code for bad input or bad arguments.
EXIT_BAD_INPUT = 2
#: Exit code after SIGINT or SIGTERM (the shell's 128 + SIGINT).
EXIT_INTERRUPTED = 130


class Interrupted(BaseException):
    """Raised in the main thread by :func:`run_app`'s SIGINT/SIGTERM handler.

    A ``BaseException`` that is not ``KeyboardInterrupt``: Typer turns a
    ``KeyboardInterrupt`` into a silent ``Exit(130)`` before :func:`run_app` sees it, and
    ``except Exception`` blocks in libraries must not swallow it either.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


# What the running command has committed so far, named in the interruption message.
_kept: list[str] = []
_watched: list[tuple[Path, dict[Path, int]]] = []
_hints: list[str] = []


def interrupt_hint(text: str) -> None:
    """Add what to do next to the interruption message (e.g. how to resume)."""
    _hints.append(text)


def keep(what: str | os.PathLike[str]) -> None:
    """Record a complete output of the running command (named if it is interrupted).

    Parameters
    ----------
    what : str or path-like
        A file that was written atomically and is complete, or a short description.
    """
    _kept.append(str(what))


def watch_folder(folder: str | os.PathLike[str]) -> None:
    """Name the files written in ``folder`` from now on if the command is interrupted.

    For commands whose library writes several files one by one (synth's recordings,
    training's rounds): each file is complete (atomic), the set may not be.
    """
    folder = Path(folder)
    # a snapshot, not a start time: file-system timestamps are coarser than the clock,
    # so a file written just after this call could carry an earlier mtime
    _watched.append((folder, _file_times(folder)))


def _file_times(folder: Path) -> dict[Path, int]:
    """mtime [ns] of every complete file below ``folder`` (atomic writes' temporaries left out)."""
    if not folder.is_dir():
        return {}
    times = {}
    for dirpath, _dirs, files in os.walk(folder):
        for name in files:
            if name.startswith(".") and name.endswith(".tmp"):
                continue  # an atomic write's temporary file, removed as the stack unwinds
            path = Path(dirpath) / name
            try:
                times[path] = path.stat().st_mtime_ns
            except FileNotFoundError:
                pass
    return times


def _files_since(folder: Path, before: dict[Path, int]) -> list[Path]:
    """Files below ``folder`` that are new or rewritten since the snapshot ``before``."""
    return sorted(p for p, t in _file_times(folder).items() if before.get(p) != t)


def interruption_message(prog_name: str, signum: int) -> str:
    """The one line printed after SIGINT/SIGTERM: what was kept, or that nothing was written."""
    parts = list(_kept)
    for folder, before in _watched:
        files = _files_since(folder, before)
        if files:
            names = [str(p.relative_to(folder)) for p in files]
            shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
            parts.append(f"{len(names)} complete file(s) in {folder} ({shown}); the set is incomplete")
    name = signal.Signals(signum).name
    hints = "".join(f"; {h}" for h in _hints)
    if parts:
        return f"{prog_name}: interrupted ({name}); kept {'; '.join(parts)}{hints}"
    return f"{prog_name}: interrupted ({name}); nothing written{hints}"


class _PipeSafeStdout:
    """``sys.stdout`` that survives a closed pipe (``isgmt-data fit-kde | head -1``).

    After the reader has gone, further output is dropped instead of raising, so the
    command still writes its files (a plot after the summary lines) and exits 0.
    """

    def __init__(self, stream) -> None:
        self._stream = stream
        self.broken = False

    def _drop(self) -> None:
        self.broken = True
        # the interpreter's final flush of the old stream must not fail either
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, self._stream.fileno())
        except (OSError, ValueError):
            pass
        finally:
            os.close(devnull)

    def write(self, text: str) -> int:
        if not self.broken:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._drop()
        return len(text)

    def flush(self) -> None:
        if not self.broken:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._drop()

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def _install_interrupt_handlers() -> dict[int, object] | None:
    """SIGINT and SIGTERM raise :class:`Interrupted`; returns the previous handlers."""
    if threading.current_thread() is not threading.main_thread():
        return None  # signal handlers can only be set from the main thread

    def handler(signum: int, _frame) -> None:
        # a second signal while unwinding falls back to the default (kill at once)
        signal.signal(signum, signal.SIG_DFL)
        raise Interrupted(signum)

    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.getsignal(sig)
        signal.signal(sig, handler)
    return previous


def new_app(help_text: str) -> typer.Typer:
    """A command group with the conventions of isgmt (no completion noise, help on no args)."""
    app = typer.Typer(
        help=help_text,
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
        # plain text: rich markup would swallow the units in brackets ("[s]" is its
        # strike-through tag, "[ray]" an unknown one) from every option's help
        rich_markup_mode=None,
        context_settings={"help_option_names": ["-h", "--help"]},
    )

    @app.callback()
    def _root(
        debug: bool = typer.Option(
            False, "--debug", help="Show the full traceback on errors (also accepted after the command)."
        ),
    ) -> None:
        """Root options."""

    return app


def register_commands(package: str, modules: Sequence[str]) -> None:
    """Import the command modules of ``package`` (each decorates the shared app).

    Raises
    ------
    ModuleNotFoundError
        When a listed module does not exist: a command that silently vanished from the
        CLI would be found by users, not by the test suite.
    """
    for name in modules:
        full = f"{package}.{name}"
        if importlib.util.find_spec(full) is None:
            raise ModuleNotFoundError(f"{package}: command module {full!r} is listed but missing")
        importlib.import_module(full)


def run_app(app: typer.Typer, argv: Sequence[str] | None, prog_name: str) -> int:
    """Run ``app`` on ``argv`` and map errors to exit codes; returns the exit code.

    - success: 0
    - :class:`IsgmtError`, ``FileNotFoundError``, ``PermissionError``, bad arguments: 2,
      with one line ``prog: error: …`` on stderr (the traceback only with ``--debug``)
    - SIGINT (Ctrl-C), SIGTERM: 130, with one line ``prog: interrupted (SIGINT); kept …``
      or ``…; nothing written`` (also with ``--debug``, after the traceback); outputs are
      written atomically, so nothing half-written remains
    """
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    args = [a for a in args if a != "--debug"]
    _kept.clear()
    _watched.clear()
    _hints.clear()
    previous = _install_interrupt_handlers()
    stdout = sys.stdout
    if stdout is sys.__stdout__ and stdout is not None:  # the real one, not a test's capture
        sys.stdout = _PipeSafeStdout(stdout)
    try:
        return _run(app, args, prog_name, debug)
    except Interrupted as exc:
        if debug:
            traceback.print_exc()
        print(interruption_message(prog_name, exc.signum), file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    finally:
        if isinstance(sys.stdout, _PipeSafeStdout):
            sys.stdout = stdout
        if previous is not None:
            for sig, old in previous.items():
                signal.signal(sig, old)


def _run(app: typer.Typer, args: list[str], prog_name: str, debug: bool) -> int:
    try:
        result = app(args=args, prog_name=prog_name, standalone_mode=False)
    except typer.TyperException as exc:  # bad arguments: typer's usage errors
        if debug:
            raise
        if type(exc).__name__ == "NoArgsIsHelpError":
            # no arguments: the help is already shown; exit 2 as click >= 8.2 does, with no
            # empty "error:" line after it
            return EXIT_BAD_INPUT
        fmt = getattr(exc, "format_message", None)
        msg = " ".join((fmt() if fmt else str(exc)).split())
        ctx = getattr(exc, "ctx", None)
        where = getattr(ctx, "command_path", None) or prog_name
        print(f"{prog_name}: error: {msg} (see '{where} --help')", file=sys.stderr)
        return getattr(exc, "exit_code", EXIT_BAD_INPUT) or EXIT_BAD_INPUT
    except typer.Abort:  # EOF on a prompt
        print(interruption_message(prog_name, signal.SIGINT), file=sys.stderr)
        return EXIT_INTERRUPTED
    except (IsgmtError, FileNotFoundError, PermissionError, IsADirectoryError) as exc:
        if debug:
            raise
        msg = " ".join(str(exc).split()) or type(exc).__name__
        print(f"{prog_name}: error: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return int(result) if isinstance(result, int) and not isinstance(result, bool) else 0


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False if unsupported."""
    import ctypes
    import errno

    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):  # no glibc >= 2.28
        return False
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False  # a file system without it (some network mounts)
    raise OSError(err, os.strerror(err), str(b))


def commit_folder(staging: str | os.PathLike[str], target: str | os.PathLike[str]) -> Path:
    """Put the complete folder ``staging`` at ``target`` in one step; the previous ``target`` goes.

    A reader of ``target`` sees the old folder or the new one, never a mix: on Linux the
    two are swapped atomically (``renameat2(RENAME_EXCHANGE)``) and the old one is then
    removed from where ``staging`` was. Elsewhere the old folder is first renamed aside,
    so for an instant ``target`` is missing (still never mixed). ``staging`` must lie
    beside ``target`` (same file system).

    Parameters
    ----------
    staging : path-like
        A folder holding every output, complete.
    target : path-like
        Where the outputs belong.

    Returns
    -------
    Path
        ``target``.
    """
    import shutil

    staging, target = Path(staging), Path(target)
    if not os.path.lexists(target):
        os.rename(staging, target)
        return target
    aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent))
    os.rmdir(aside)  # only a fresh name for the old outputs
    if _exchange(staging, target):
        # the old outputs are where staging was: move them off that name first, so that a
        # kill while removing them cannot leave a half-deleted folder under staging's name
        os.rename(staging, aside)
    else:
        os.rename(target, aside)
        os.rename(staging, target)
    shutil.rmtree(aside)
    return target


def staging_folder(target: str | os.PathLike[str], *, carry_over: bool = False) -> Path:
    """A new empty folder beside ``target`` to write a multi-file output into before :func:`commit_folder`.

    Parameters
    ----------
    target : path-like
        The output folder the staging folder will replace.
    carry_over : bool
        Start with ``target``'s current files (hard links where possible, else copies),
        for outputs written into a folder that holds other files too (a report in its
        policy's folder): they survive the commit.

    Returns
    -------
    Path
        ``.<name>.<random>.partial`` in ``target``'s parent (created). The caller removes
        it when the work fails (:func:`discard_folder`).
    """
    import shutil

    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial", dir=target.parent))
    # mkdtemp makes 0700; the committed folder gets what a plain mkdir would give
    umask = os.umask(0)
    os.umask(umask)
    staging.chmod(0o777 & ~umask)
    if carry_over and target.is_dir():

        def link(src: str, dst: str) -> None:
            try:
                os.link(src, dst)
            except OSError:  # another file system or no hard links: a copy
                shutil.copy2(src, dst)

        shutil.copytree(target, staging, copy_function=link, dirs_exist_ok=True, symlinks=True)
    return staging


def discard_folder(folder: str | os.PathLike[str]) -> None:
    """Remove a staging folder that will not be committed (missing is fine)."""
    import shutil

    shutil.rmtree(folder, ignore_errors=True)


def _nearest_existing(path: Path) -> Path:
    """``path`` or its closest ancestor that exists (where a new output would be created)."""
    for candidate in (path, *path.parents):
        if os.path.lexists(candidate):
            return candidate
    return Path(".")


def check_output(
    path: str | os.PathLike[str],
    kind: str,
    *,
    option: str = "--out",
    inputs: Sequence[str | os.PathLike[str]] = (),
) -> Path:
    """Check an output path before any work starts; return it.

    Parameters
    ----------
    path : path-like
        Where the command will write.
    kind : {"file", "folder"}
        What it will write there.
    option : str
        The option that named it, for the message (``--out``, ``--plot``).
    inputs : sequence of path-like
        The command's input files and folders; the output may not be one of them.

    Returns
    -------
    Path
        ``path`` unchanged.

    Raises
    ------
    InputError
        When ``path`` exists as the other kind, when a component of it is a file, when
        its folder (or the nearest existing ancestor, in which it would be created) is not
        writable, or when it is one of ``inputs``. The message says how to fix it.
    """
    from isgmt_data.errors import InputError

    if kind not in ("file", "folder"):
        raise ValueError(f"kind must be 'file' or 'folder', got {kind!r}")
    path = Path(path)
    target = path.resolve()
    for src in inputs:
        # a report written into its policy's folder is fine; overwriting an input is not
        if Path(src).resolve() == target and not (kind == "folder" and Path(src).is_dir()):
            raise InputError(f"{option} {path} is also an input; write the output elsewhere")
    if path.exists():
        if kind == "file" and path.is_dir():
            raise InputError(f"{option} {path} is a folder; name a file (in it or elsewhere)")
        if kind == "folder" and not path.is_dir():
            raise InputError(f"{option} {path} is a file; name a folder (or remove the file)")
    base = path if kind == "folder" and path.is_dir() else _nearest_existing(path.parent)
    if not base.is_dir():
        raise InputError(f"{option} {path}: {base} is a file, so nothing can be created under it")
    # try it rather than ask os.access: root passes every permission check but still
    # cannot write to a read-only mount or /proc
    try:
        with tempfile.TemporaryFile(dir=base, prefix=".isgmt-probe-"):
            pass
    except OSError as exc:
        raise InputError(
            f"{option} {path}: folder {base} is not writable ({exc.strerror}); choose another place"
        ) from None
    return path


def _clamped_progress_class():
    from rich.progress import Progress

    class ClampedProgress(Progress):
        """A Progress whose bars never pass their total.

        Work comes in chunks (PPO rollouts of n_envs × n_steps, CE batches) that end past
        the nominal total (906208/900000); the bar shows the total, the work is unchanged.
        """

        def _clamp(self, task_id) -> None:
            # public API only (`tasks`, `update`): rich's internals may change
            task = next(t for t in self.tasks if t.id == task_id)
            if task.total is not None and task.completed > task.total:
                super().update(task_id, completed=task.total)

        def update(self, task_id, **kwargs) -> None:
            super().update(task_id, **kwargs)
            self._clamp(task_id)

        def advance(self, task_id, advance: float = 1) -> None:
            super().advance(task_id, advance)
            self._clamp(task_id)

    return ClampedProgress


def progress(**kwargs):
    """A rich progress bar on stderr (hidden when stderr is not a terminal unless forced).

    Use as ``with progress() as bar: task = bar.add_task("reading", total=n)``.
    """
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return _clamped_progress_class()(
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=False,
        **kwargs,
    )
