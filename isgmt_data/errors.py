"""Error types shared by every stage.

Every error a user can cause by bad input derives from :class:`IsgmtError`; the command
line prints its message on one line and exits with code 2 (a traceback only with
``--debug``). Each subclass also derives from the matching builtin so library callers can
catch ``ValueError`` / ``FileNotFoundError`` as usual.
"""

from __future__ import annotations


class IsgmtError(Exception):
    """Base class of all user-facing isgmt errors (exit code 2 on the command line)."""


class InputError(IsgmtError, ValueError):
    """Bad value, argument or file content. The message says what, where and how to fix."""


class MissingInputError(IsgmtError, FileNotFoundError):
    """A file or folder the command needs does not exist."""
