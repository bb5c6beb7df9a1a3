"""What every isgmt command shares: error handling, exit codes, progress bars.

Commands parse arguments and call library functions; this module turns a user error
(:class:`~isgmt_data.errors.IsgmtError`, bad arguments) into one line on stderr and exit
code 2. ``--debug`` anywhere on the command line shows the traceback instead.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Sequence

import typer

from isgmt_data.errors import IsgmtError

#: Exit code for bad input or bad arguments.
EXIT_BAD_INPUT = 2


def new_app(help_text: str) -> typer.Typer:
    """A command group with the conventions of isgmt (no completion noise, help on no args)."""
    app = typer.Typer(
        help=help_text,
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
        rich_markup_mode="rich",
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
    - Ctrl-C: 130; outputs are written atomically, so nothing half-written remains
    """
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    args = [a for a in args if a != "--debug"]
    try:
        result = app(args=args, prog_name=prog_name, standalone_mode=False)
    except typer.TyperException as exc:  # bad arguments: typer's usage errors
        if debug:
            raise
        fmt = getattr(exc, "format_message", None)
        msg = " ".join((fmt() if fmt else str(exc)).split())
        ctx = getattr(exc, "ctx", None)
        where = getattr(ctx, "command_path", None) or prog_name
        print(f"{prog_name}: error: {msg} (see '{where} --help')", file=sys.stderr)
        return getattr(exc, "exit_code", EXIT_BAD_INPUT) or EXIT_BAD_INPUT
    except typer.Abort:
        print(f"{prog_name}: interrupted; outputs are only written when complete", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"{prog_name}: interrupted; outputs are only written when complete", file=sys.stderr)
        return 130
    except (IsgmtError, FileNotFoundError, PermissionError, IsADirectoryError) as exc:
        if debug:
            raise
        msg = " ".join(str(exc).split()) or type(exc).__name__
        print(f"{prog_name}: error: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return int(result) if isinstance(result, int) and not isinstance(result, bool) else 0


def progress(**kwargs):
    """A rich progress bar on stderr (hidden when stderr is not a terminal unless forced).

    Use as ``with progress() as bar: task = bar.add_task("reading", total=n)``.
    """
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=False,
        **kwargs,
    )
