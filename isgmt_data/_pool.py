"""Process pools started with ``spawn`` (no forked threads or locks), and when they can start.

A spawned worker re-imports the parent's ``__main__`` from its file. A script read from
standard input (``python - <<EOF``) has none (its ``__file__`` is ``"<stdin>"``), and every
task of its pool would fail with ``BrokenProcessPool``; its callers then run the tasks in
the parent process instead.
"""

from __future__ import annotations

import sys

__all__ = ["can_spawn"]


def can_spawn() -> bool:
    """Whether a ``spawn`` worker can re-import this process's ``__main__``.

    True for scripts, ``python -m``, ``python -c``, notebooks and the test runner (no
    ``__main__`` file or a real one); False for a script read from standard input.
    """
    main_file = getattr(sys.modules.get("__main__"), "__file__", None)
    return not (isinstance(main_file, str) and main_file.startswith("<"))
