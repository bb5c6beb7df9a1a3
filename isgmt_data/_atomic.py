"""Atomic file output: write to a temporary file beside the target, then rename.

A failure or interruption never leaves a half-written output; the previous file, if any,
stays intact until the new one is complete.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path in ``target``'s folder; rename it onto ``target`` on success.

    Parameters
    ----------
    target : path-like
        Final location of the file. Its parent folder is created when missing.

    Yields
    ------
    Path
        Where the caller writes the content. Removed if the block raises.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600; give the result the permissions a plain open() would
        os.chmod(tmp_path, 0o666 & ~_UMASK)
        os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def write_bytes_atomic(target: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(target: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``target`` atomically."""
    write_bytes_atomic(target, text.encode("utf-8"))


# Locks this process holds: lock-file path -> [fd, depth, owner pid]. A lock is taken once
# per process (re-entrant), and children forked while it is held close their copy of the
# descriptor, so that the lock dies with the process that took it.
_held_locks: dict[str, list[int]] = {}


def _close_locks_in_child() -> None:
    """After fork: drop the child's copies of the held locks (closing, not unlocking)."""
    for entry in _held_locks.values():
        with contextlib.suppress(OSError):
            os.close(entry[0])
    _held_locks.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_locks_in_child)


def lock_file(target: str | os.PathLike[str]) -> Path:
    """Where the lock of ``target`` lives: ``.<name>.lock`` beside it."""
    target = Path(target)
    return target.parent / f".{target.name}.lock"


def _holder_text(fd: int) -> str:
    """The lock holder's description as written by :func:`output_lock` (best effort)."""
    import json

    try:
        doc = json.loads(os.pread(fd, 4096, 0).decode("utf-8"))
        return (f"pid {doc['pid']} on host {doc['host']}, since {doc['started']}: "
                f"{doc['command']}")
    except (OSError, ValueError, KeyError, TypeError):
        return "details not written yet"


@contextlib.contextmanager
def output_lock(target: str | os.PathLike[str], *, option: str = "--out") -> Iterator[Path]:
    """Hold the lock of output ``target`` for the block: one run at a time writes it.

    An OS lock (``fcntl.flock``) on ``.<name>.lock`` beside ``target``, holding the pid,
    host, start time and command line of its holder. The kernel releases it when the
    process ends in any way (SIGKILL included), so a dead run never leaves a stale lock;
    the file is removed on release. Re-entrant within one process.

    Parameters
    ----------
    target : path-like
        The output file or folder. Its parent folder is created when missing.
    option : str
        The option that named it, for the message.

    Yields
    ------
    Path
        The lock file.

    Raises
    ------
    InputError
        Another process holds the lock; the message names it (pid, host, since when,
        command) and says what to do.
    """
    import datetime
    import fcntl
    import json
    import socket
    import sys

    from isgmt_data.errors import InputError

    target = Path(target)
    path = lock_file(target)
    path.parent.mkdir(parents=True, exist_ok=True)
    key = str(path.resolve())
    entry = _held_locks.get(key)
    if entry is not None and entry[2] == os.getpid():
        entry[1] += 1
        try:
            yield path
        finally:
            entry[1] -= 1
        return
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666 & ~_UMASK)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder_text(fd)
            os.close(fd)
            raise InputError(
                f"{option} {target} is being written by another run ({holder}); wait for it to "
                f"end, or choose another {option}"
            ) from None
        except BaseException:
            os.close(fd)
            raise
        # the previous holder removes the file as it lets go: if this descriptor's file is
        # no longer the one at `path`, the lock guards nothing; take it again
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(path))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        started = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
        command = " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])[:300] if sys.argv else "?"
        doc = {"pid": os.getpid(), "host": socket.gethostname(), "started": started,
               "command": command}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(doc).encode("utf-8"), 0)
    except BaseException:
        os.close(fd)
        raise
    entry = [fd, 1, os.getpid()]
    _held_locks[key] = entry
    try:
        yield path
    finally:
        if entry[2] == os.getpid():  # not in a forked child unwinding its copy of the stack
            _held_locks.pop(key, None)
            with contextlib.suppress(FileNotFoundError):
                path.unlink()  # while still locked: see the samestat check above
            os.close(fd)
