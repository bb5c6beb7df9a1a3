"""What every isgmt command shares: error handling, exit codes, interruption, progress bars.

Commands parse arguments and call library functions; this module turns a user error
(:class:`~isgmt_data.errors.IsgmtError`, bad arguments) into one line on stderr and exit
code 2. ``--debug`` anywhere on the command line shows the traceback instead. SIGINT
(Ctrl-C) and SIGTERM stop a command with one line saying what was kept, and exit 130.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import os
import re
import signal
import sys
import tempfile
import threading
import traceback
from collections.abc import Iterator, Sequence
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
_hints: list[tuple[str, Path | None]] = []
# The output locks the running command holds, released when it ends (run_app).
_claims = contextlib.ExitStack()
# Signals held back while a commit completes (_signals_deferred); None outside one.
_deferred: list[int] | None = None
# The signal whose Interrupted was raised, until run_app ends: an Interrupted raised where
# Python only prints "Exception ignored" (an import lock's or a weakref's callback, a
# __del__) is lost there, and raise_if_interrupted raises it again (progress updates call it).
_interrupted: int | None = None


def interrupt_hint(text: str, *, until_committed: str | os.PathLike[str] | None = None) -> None:
    """Add what to do next to the interruption message (e.g. how to resume).

    Parameters
    ----------
    text : str
        The hint.
    until_committed : path-like, optional
        A folder the hint is about ("--out is unchanged"): once :func:`commit_folder` has
        put the new output there, the hint is dropped.
    """
    _hints.append((text, None if until_committed is None else Path(until_committed)))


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
    hints = "".join(f"; {h}" for h, _until in _hints)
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
        global _interrupted
        if _deferred is not None:  # inside a commit: raised once it is complete
            _deferred.append(signum)
            return
        _interrupted = signum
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
    global _interrupted
    _kept.clear()
    _watched.clear()
    _hints.clear()
    _claims.close()
    _interrupted = None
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
        _claims.close()  # the output locks: the next command (or process) may write there
        # what this command kept and hinted is no business of the next one in this process
        _kept.clear()
        _watched.clear()
        _hints.clear()
        _interrupted = None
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
            # no arguments: the help (its message; rich markup mode prints it itself and
            # leaves the message empty), exit 2 as click >= 8.2 does, no "error:" line
            fmt = getattr(exc, "format_message", None)
            text = fmt() if fmt else ""
            if text.strip():
                print(text, file=sys.stderr)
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
    beside ``target`` (same file system). In the same step, with SIGINT and SIGTERM held
    back until it is done, ``target`` is recorded as kept (:func:`keep`) and the
    interruption hints given for it (:func:`interrupt_hint` ``until_committed``) are dropped.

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
    aside = None
    # SIGINT/SIGTERM wait until the new folder is in place and recorded as kept: the
    # message then says what is true (the new output, complete), and no signal can fall
    # between the swap and moving the old folder off the staging name
    with _signals_deferred():
        if os.path.lexists(target):
            aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent))
            os.rmdir(aside)  # only a fresh name for the old outputs
            if _exchange(staging, target):
                # the old outputs are where staging was: move them off that name first, so
                # that a kill while removing them cannot leave a half-deleted folder there
                os.rename(staging, aside)
            else:
                os.rename(target, aside)
                os.rename(staging, target)
        else:
            os.rename(staging, target)
        keep(target)
        _hints[:] = [(text, until) for text, until in _hints
                     if until is None or os.path.abspath(until) != os.path.abspath(target)]
    if aside is not None:
        # interrupted here, the old outputs stay as .<name>.<random>.old; the next run on
        # target removes them (claim_output)
        shutil.rmtree(aside)
    return target


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold back the :class:`Interrupted` of SIGINT/SIGTERM for the block; raise it after.

    Done in :func:`run_app`'s handler rather than with a signal mask: Python runs signal
    handlers in the main thread whichever thread the kernel picked, so a mask of the main
    thread alone would not hold them back (progress bars and torch have threads).
    """
    global _deferred
    if _deferred is not None:  # nested: the outer block raises
        yield
        return
    _deferred = []
    try:
        yield
    finally:
        pending, _deferred = _deferred, None
    if pending:
        raise Interrupted(pending[0])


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


def claim_output(target: str | os.PathLike[str], *, option: str = "--out") -> Path:
    """Lock output ``target`` until the running command ends, and clear what killed runs left.

    Two processes writing the same output would mix their files: the second is refused
    with one line naming the first (:func:`isgmt_data._atomic.output_lock`; the lock dies
    with its process, SIGKILL included). Holding the lock, no other run can be writing
    beside ``target``, so the staging folders and temporary files that a killed run left
    there are removed, each named in a ``note:`` line on stderr.

    Parameters
    ----------
    target : path-like
        The output file or folder, checked already (:func:`check_output`).
    option : str
        The option that named it, for the messages.

    Returns
    -------
    Path
        ``target``.

    Raises
    ------
    InputError
        Another run is writing ``target``.
    """
    from isgmt_data._atomic import output_lock

    target = Path(target)
    _claims.enter_context(output_lock(target, option=option))
    for stale in leftovers(target):
        if stale.is_dir() and not stale.is_symlink():
            discard_folder(stale)
        else:
            stale.unlink(missing_ok=True)
        print(f"note: removed {stale}, left by an interrupted run of {option} {target}",
              file=sys.stderr)
    return target


def leftovers(target: str | os.PathLike[str]) -> list[Path]:
    """What interrupted writes of ``target`` left beside it.

    The staging folders of :func:`staging_folder` (``.<name>.<random>.partial``), the old
    outputs :func:`commit_folder` was removing (``.<name>.<random>.old``) and the
    temporary files of atomic writes (``.<name>.<random>.tmp``); only the exact random-name
    pattern of ``tempfile`` matches, so another output's names never do.
    """
    target = Path(target)
    if not target.parent.is_dir():
        return []
    pattern = re.compile(rf"\.{re.escape(target.name)}\.[a-z0-9_]{{8}}\.(partial|old|tmp)")
    return sorted(p for p in target.parent.iterdir() if pattern.fullmatch(p.name))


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


def raise_if_interrupted() -> None:
    """Raise again an :class:`Interrupted` that was swallowed where it was first raised.

    The SIGINT/SIGTERM handler raises wherever the main thread is. Inside an import lock's
    callback, a weakref callback or a ``__del__``, Python prints "Exception ignored" and
    carries on, and the command would run to its end. Progress updates call this, so a
    long command stops at its next update.

    Raises
    ------
    Interrupted
        A signal was caught in this command.
    """
    if _interrupted is not None and _deferred is None:
        raise Interrupted(_interrupted)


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
            raise_if_interrupted()
            super().update(task_id, **kwargs)
            self._clamp(task_id)

        def advance(self, task_id, advance: float = 1) -> None:
            raise_if_interrupted()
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
