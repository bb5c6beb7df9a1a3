"""Per-track quantities and filters, vectorised over all tracks of a recording.

Per-row helpers return arrays of shape (n_rows,) aligned with ``Recording.tracks``;
per-track helpers return arrays of shape (n_tracks,) aligned with
``Recording.tracks_meta``. Sums over tracks use ``np.add.reduceat`` on the track offsets,
never a Python loop over tracks. Filters return boolean masks over tracks.

Parked and standing road users are told by motion over the whole track (path length,
extent and the share of frames spent moving), not by comparing first and last frame: a
car that waits at the stop line for a minute and then leaves is not parked.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from isgmt_data.ingest.recording import Recording
from isgmt_data.ingest.schema import VEHICLE_CLASSES

#: Speed above which a road user counts as moving [m/s].
MOVING_SPEED = 0.5


def row_track_index(rec: Recording) -> np.ndarray:
    """Track position (row of ``tracks_meta``) of every row, shape (n_rows,), int64."""
    return np.repeat(np.arange(rec.n_tracks, dtype=np.int64), np.diff(rec.track_offsets))


def heading_rad(rec: Recording) -> np.ndarray:
    """Heading of every row [rad] in [0, 2π), counter-clockwise from +x, shape (n_rows,).

    The files store degrees; this is the one place that converts them.
    """
    return np.deg2rad(rec.column("heading"))


def speed(rec: Recording) -> np.ndarray:
    """Speed of every row [m/s], ``hypot(xVelocity, yVelocity)``, shape (n_rows,)."""
    return np.hypot(rec.column("xVelocity"), rec.column("yVelocity"))


def _per_track_sum(rec: Recording, values: np.ndarray) -> np.ndarray:
    if rec.n_tracks == 0:
        return np.zeros(0, dtype=np.float64)
    return np.add.reduceat(values, rec.track_offsets[:-1])


def path_length(rec: Recording) -> np.ndarray:
    """Distance travelled along each track [m], shape (n_tracks,).

    Sum of the distances between consecutive positions of the same track.
    """
    x, y = rec.column("xCenter"), rec.column("yCenter")
    step = np.zeros(rec.n_rows, dtype=np.float64)
    if rec.n_rows > 1:
        step[1:] = np.hypot(np.diff(x), np.diff(y))
        # The first row of every track starts fresh (no step from the previous track).
        step[rec.track_offsets[:-1]] = 0.0
    return _per_track_sum(rec, step)


def extent(rec: Recording) -> np.ndarray:
    """Diagonal of the bounding box of each track's positions [m], shape (n_tracks,)."""
    if rec.n_tracks == 0:
        return np.zeros(0)
    starts = rec.track_offsets[:-1]
    x, y = rec.column("xCenter"), rec.column("yCenter")
    dx = np.maximum.reduceat(x, starts) - np.minimum.reduceat(x, starts)
    dy = np.maximum.reduceat(y, starts) - np.minimum.reduceat(y, starts)
    return np.hypot(dx, dy)


def duration(rec: Recording) -> np.ndarray:
    """Time each track is present [s], ``numFrames / frameRate``, shape (n_tracks,)."""
    return np.diff(rec.track_offsets) / rec.frame_rate


def moving_fraction(rec: Recording, speed_threshold: float = MOVING_SPEED) -> np.ndarray:
    """Share of each track's frames with speed above ``speed_threshold`` [m/s], (n_tracks,)."""
    moving = (speed(rec) > speed_threshold).astype(np.float64)
    n = np.diff(rec.track_offsets)
    return _per_track_sum(rec, moving) / np.maximum(n, 1)


def standing_time(rec: Recording, speed_threshold: float = MOVING_SPEED) -> np.ndarray:
    """Time each track spends at or below ``speed_threshold`` [s], shape (n_tracks,)."""
    still = (speed(rec) <= speed_threshold).astype(np.float64)
    return _per_track_sum(rec, still) / rec.frame_rate


def class_mask(rec: Recording, classes: str | Iterable[str]) -> np.ndarray:
    """Tracks whose class is one of ``classes`` (``"car"`` or ``["car", "van"]``)."""
    wanted = [classes] if isinstance(classes, str) else list(classes)
    return np.isin(rec.meta_column("class").astype(str), wanted)


def vehicle_mask(rec: Recording) -> np.ndarray:
    """Motor vehicles that drive on their own: cars, vans, trucks, buses (not trailers)."""
    return class_mask(rec, sorted(VEHICLE_CLASSES - {"trailer"}))


def trailer_mask(rec: Recording) -> np.ndarray:
    """Trailers (rounD): separate tracks that move with their tractor."""
    return class_mask(rec, "trailer")


def parked_mask(
    rec: Recording,
    *,
    max_path_length: float = 3.0,
    max_extent: float = 2.0,
    min_moving_fraction: float = 0.05,
    speed_threshold: float = MOVING_SPEED,
) -> np.ndarray:
    """Road users that do not take part in traffic: they (almost) never move.

    A track is parked when it covers little ground (path length ≤ ``max_path_length``
    [m] or bounding-box diagonal ≤ ``max_extent`` [m]) *and* moves faster than
    ``speed_threshold`` [m/s] in less than ``min_moving_fraction`` of its frames. A car
    standing for a long time and then leaving covers ground, so it is not parked.

    Returns
    -------
    ndarray of shape (n_tracks,), bool
    """
    small = (path_length(rec) <= max_path_length) | (extent(rec) <= max_extent)
    return small & (moving_fraction(rec, speed_threshold) < min_moving_fraction)


def standing_mask(
    rec: Recording, *, min_standing_s: float = 10.0, speed_threshold: float = MOVING_SPEED
) -> np.ndarray:
    """Tracks that stand still for at least ``min_standing_s`` [s] in total (parked or not)."""
    return standing_time(rec, speed_threshold) >= min_standing_s


def min_duration_mask(rec: Recording, min_duration_s: float) -> np.ndarray:
    """Tracks present for at least ``min_duration_s`` [s]."""
    return duration(rec) >= min_duration_s


def select_tracks(
    rec: Recording,
    *,
    classes: str | Iterable[str] | None = None,
    exclude_parked: bool = True,
    exclude_trailers: bool = True,
    min_duration_s: float = 0.0,
) -> np.ndarray:
    """Combined filter: class, not parked, not a trailer, long enough.

    Parameters
    ----------
    rec : Recording
    classes : str or iterable of str, optional
        Keep only these classes; default the motor vehicles of :func:`vehicle_mask`.
    exclude_parked, exclude_trailers : bool
    min_duration_s : float
        Minimum presence [s].

    Returns
    -------
    ndarray of shape (n_tracks,), bool
    """
    mask = vehicle_mask(rec) if classes is None else class_mask(rec, classes)
    if exclude_trailers:
        mask &= ~trailer_mask(rec)
    if exclude_parked:
        mask &= ~parked_mask(rec)
    if min_duration_s > 0:
        mask &= min_duration_mask(rec, min_duration_s)
    return mask
