"""Plausible random recordings in the levelX layout, for tests and benchmarks.

These are *not* behavioural synthetic data (that is
:func:`~isgmt_data.synth.generate_dataset`, with ground-truth β); they are kinematically
consistent tracks of arbitrary size: road users moving on arcs at near-constant speed,
some parked, in a location's local frame.
"""

from __future__ import annotations

import numpy as np

from isgmt_data.ingest.recording import Recording

__all__ = ["random_recording"]


def random_recording(
    n_tracks: int = 20,
    mean_frames: int = 250,
    *,
    recording_id: int = 0,
    location_id: int = 3,
    frame_rate: float = 25.0,
    n_frames_total: int | None = None,
    parked_fraction: float = 0.05,
    background: bool = False,
    seed: int = 0,
) -> Recording:
    """A random but kinematically consistent recording.

    Parameters
    ----------
    n_tracks : int
        Number of tracks.
    mean_frames : int
        Mean track length [frames]; lengths are uniform in [mean/2, 3·mean/2].
    recording_id, location_id : int
        Ids written into the metadata.
    frame_rate : float
        [Hz].
    n_frames_total : int, optional
        Recording length [frames]; default ``2 * mean_frames`` (at least the longest
        track plus one).
    parked_fraction : float
        Share of cars that never move (present for the whole recording).
    background : bool
        Attach a plain grey 64×96 background image.
    seed : int
        Seed of ``numpy.random.default_rng``.

    Returns
    -------
    Recording
        With ``n_tracks`` tracks and about ``n_tracks * mean_frames`` rows.
    """
    rng = np.random.default_rng(seed)
    lo, hi = max(1, mean_frames // 2), max(2, (3 * mean_frames) // 2 + 1)
    n_fr = rng.integers(lo, hi, size=n_tracks)
    total = int(n_frames_total or max(2 * mean_frames, int(n_fr.max(initial=1)) + 1))
    n_fr = np.minimum(n_fr, total)
    classes = rng.choice(
        np.array(["car", "truck_bus", "pedestrian", "bicycle"]),
        size=n_tracks,
        p=[0.7, 0.05, 0.15, 0.1],
    )
    parked = (classes == "car") & (rng.random(n_tracks) < parked_fraction)
    n_fr = np.where(parked, total, n_fr)
    init = (rng.random(n_tracks) * (total - n_fr + 1)).astype(np.int64)
    speed = np.select(
        [classes == "pedestrian", classes == "bicycle", parked],
        [rng.uniform(0.8, 1.8, n_tracks), rng.uniform(3, 6, n_tracks), np.zeros(n_tracks)],
        rng.uniform(5, 14, n_tracks),
    )
    omega = rng.uniform(-0.15, 0.15, n_tracks)  # turn rate [rad/s]
    omega = np.where(np.abs(omega) < 1e-3, 1e-3, omega)
    h0 = rng.uniform(0, 2 * np.pi, n_tracks)
    x0 = rng.uniform(10, 90, n_tracks)
    y0 = rng.uniform(-60, -5, n_tracks)
    is_vru = np.isin(classes, ["pedestrian", "bicycle"])
    width = np.where(
        is_vru, 0.0, np.where(classes == "truck_bus", 2.5, rng.uniform(1.7, 2.0, n_tracks))
    )
    length = np.where(
        is_vru, 0.0, np.where(classes == "truck_bus", 9.0, rng.uniform(3.8, 5.0, n_tracks))
    )
    width, length = np.round(width, 4), np.round(length, 4)

    off = np.r_[0, np.cumsum(n_fr)]
    n = int(off[-1])
    trk = np.repeat(np.arange(n_tracks), n_fr)
    life = np.arange(n) - off[:-1][trk]
    t = life / frame_rate
    v, w, h = speed[trk], omega[trk], h0[trk] + omega[trk] * t
    # Exact integral of a constant-speed arc: position consistent with velocity.
    x = x0[trk] + v / w * (np.sin(h) - np.sin(h0[trk]))
    y = y0[trk] - v / w * (np.cos(h) - np.cos(h0[trk]))
    vx, vy = v * np.cos(h), v * np.sin(h)
    ax, ay = -v * w * np.sin(h), v * w * np.cos(h)
    r4 = lambda a: np.round(a, 4)  # noqa: E731 - the writer's precision, so round trips are exact
    tracks = {
        "trackId": trk.astype(np.int32),
        "frame": (init[trk] + life).astype(np.int32),
        "trackLifetime": life.astype(np.int32),
        "xCenter": r4(x),
        "yCenter": r4(y),
        "heading": r4(np.mod(np.degrees(h), 360.0)) % 360.0,
        "width": width[trk],
        "length": length[trk],
        "xVelocity": r4(vx),
        "yVelocity": r4(vy),
        "xAcceleration": r4(ax),
        "yAcceleration": r4(ay),
        "lonVelocity": r4(v),
        "latVelocity": np.zeros(n),
        "lonAcceleration": np.zeros(n),
        "latAcceleration": r4(v * w),
    }
    meta = {
        "trackId": np.arange(n_tracks, dtype=np.int32),
        "initialFrame": init.astype(np.int32),
        "finalFrame": (init + n_fr - 1).astype(np.int32),
        "numFrames": n_fr.astype(np.int32),
        "width": width,
        "length": length,
        "class": classes.astype(object),
    }
    rec_meta = {
        "recordingId": recording_id,
        "locationId": location_id,
        "frameRate": frame_rate,
        "speedLimit": 13.8889,
        "weekday": "Tuesday",
        "startTime": 8.0,
        "duration": round(total / frame_rate, 4),
        "latLocation": 50.7856,
        "lonLocation": 6.1287,
        "xUtmOrigin": 300127.0,
        "yUtmOrigin": 5629091.0,
        "orthoPxToMeter": 0.0081464,
    }
    bg = np.full((64, 96, 3), 128, np.uint8) if background else None
    return Recording.from_columns(rec_meta, meta, tracks, background=bg)
