"""Command line ``isgmt-data``: synth, inspect, extract, fit-kde.

Each command is a module here that decorates the shared :data:`app`; the work lives in
the library. Heavy imports happen inside the commands, so ``--help`` is instant.
"""

from __future__ import annotations

from collections.abc import Sequence

from isgmt_data.cli._app import app
from isgmt_data.cli.common import register_commands, run_app

register_commands(__name__, ("synth", "inspect", "extract", "fit_kde"))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``isgmt-data``; returns the exit code (used by the console script)."""
    raise SystemExit(run_app(app, argv, "isgmt-data"))


def run(argv: Sequence[str]) -> int:
    """Run ``isgmt-data`` with ``argv`` in-process and return its exit code (for tests)."""
    return run_app(app, argv, "isgmt-data")
