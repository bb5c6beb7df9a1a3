"""Validation errors of levelX recordings.

Each failure has its own class so callers and tests can tell them apart; all derive from
:class:`RecordingFormatError`, itself an :class:`~isgmt_data.errors.InputError` (so also a
``ValueError``). Messages fit on one line: file, column, the first few offending lines or
trackIds, the number of violations, and how to fix it.
"""

from __future__ import annotations

from collections.abc import Sequence

from isgmt_data.errors import InputError

#: How many offending places one message lists before "... and N more".
MAX_LISTED = 3


class RecordingFormatError(InputError):
    """A recording's files do not follow the levelX format.

    Attributes
    ----------
    file : str or None
        File (or table name) the problem is in.
    column : str or None
        Column concerned, if any.
    count : int
        Number of violations found (the message lists the first few).
    """

    def __init__(
        self, message: str, *, file: str | None = None, column: str | None = None, count: int = 1
    ) -> None:
        super().__init__(message)
        self.file = file
        self.column = column
        self.count = count


class EmptyFileError(RecordingFormatError):
    """The file has no bytes or no header line."""


class TruncatedFileError(RecordingFormatError):
    """The last line is incomplete (the file was cut while copying or downloading)."""


class MalformedRowError(RecordingFormatError):
    """A line inside the file has the wrong number of fields."""


class MissingColumnError(RecordingFormatError):
    """A required column is absent from the header."""

    @classmethod
    def check(cls, names, required, label: str) -> None:
        """Raise when any of ``required`` (in order) is not among the column ``names``."""
        missing = [c for c in required if c not in names]
        if missing:
            raise cls(
                f"{label}: missing column(s) {', '.join(missing)}; expected header "
                f"{','.join(required)} (extra columns are allowed)",
                file=label,
                column=missing[0],
                count=len(missing),
            )


class NonNumericValueError(RecordingFormatError):
    """A numeric column holds text or an empty value."""


class NonFiniteValueError(RecordingFormatError):
    """A position, heading or velocity is NaN or infinite."""


class TrackMismatchError(RecordingFormatError):
    """tracks and tracksMeta do not match 1:1 by trackId (or tracksMeta repeats a trackId)."""


class NonContiguousFramesError(RecordingFormatError):
    """Frames of a track have gaps or repeats."""


class TrackMetaInconsistentError(RecordingFormatError):
    """numFrames / initialFrame / finalFrame disagree with the track's rows."""


class RecordingIdMismatchError(RecordingFormatError):
    """recordingId differs between the three files (or from the file name)."""


def listing(places: Sequence[str], total: int | None = None) -> str:
    """``"a, b, c and 7 more"`` from the first places and the total count."""
    total = len(places) if total is None else total
    shown = ", ".join(places[:MAX_LISTED])
    rest = total - min(len(places), MAX_LISTED)
    return f"{shown} and {rest} more" if rest > 0 else shown
