"""What the drone's measurement does to the simulated tracks: noise, smoothing, cuts.

The levelX recordings are measured, not simulated. Their authors report (Bock et al.,
"The inD Dataset", IEEE IV 2020, arXiv:1911.07602; the same pipeline for rounD) a
positional error "typically less than 10 cm" and a Bayesian smoothing of positions,
speeds and accelerations after tracking. A recording also starts and ends while traffic
is under way, and tracks start and end where road users cross the image border.
:func:`measure` turns the exact per-frame columns of
:func:`~isgmt_data.synth.recording.build_columns` into such a measurement:

1. **Noise**: each position gets white noise of ``noise_m`` (per axis, per frame) plus a
   slowly varying offset (an AR(1) process of ``jitter_m``, correlation time
   ``jitter_tau_s``: the detector's box wanders with the appearance of the vehicle). The
   defaults put the total error at ≈ 6 cm rms per axis, within the published 10 cm.
2. **Smoothing**: a Rauch–Tung–Striebel smoother of a constant-acceleration model per
   axis (the Bayesian smoothing of the pipeline), vectorised over tracks; positions,
   velocities and accelerations are its smoothed states, heading is the direction of the
   smoothed velocity (held when slower than 0.5 m/s), lon/lat components are rotations
   of the x/y ones.
3. **Cuts**: the first ``warmup_s`` of the simulation are dropped (the recording starts
   mid-traffic: tracks present at frame 0 start there) and rows whose centre lies
   outside the background image, less half the road user's length, are dropped (tracks
   start and end at the image border); a track keeps its longest inside stretch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MeasurementConfig", "measure", "smooth_tracks"]


@dataclass(frozen=True)
class MeasurementConfig:
    """The measurement model (defaults: on, at the published magnitude).

    Attributes
    ----------
    noise_m : float
        White position noise per axis and frame [m] (0: none).
    jitter_m : float
        Standard deviation of the slowly varying position offset per axis [m].
    jitter_tau_s : float
        Its correlation time [s].
    smooth : bool
        Apply the RTS smoother (positions, velocities, accelerations).
    accel_noise : float
        Process noise of the smoother: white jerk spectral density [m²/s⁵].
    warmup_s : float
        Simulated time dropped before the first frame [s] (a whole number of 0.2 s).
    cut_at_border : bool
        Drop rows outside the background image.
    """

    noise_m: float = 0.05
    jitter_m: float = 0.03
    jitter_tau_s: float = 1.0
    smooth: bool = True
    accel_noise: float = 20.0
    warmup_s: float = 60.0
    cut_at_border: bool = True

    @property
    def exact(self) -> bool:
        """No noise and no smoothing (positions are the simulation's)."""
        return self.noise_m == 0 and self.jitter_m == 0 and not self.smooth


#: The measurement switched off: exact tracks, simulation from frame 0, no border cut.
EXACT = MeasurementConfig(noise_m=0.0, jitter_m=0.0, smooth=False, warmup_s=0.0, cut_at_border=False)


def _local_index(offsets: np.ndarray) -> np.ndarray:
    n = np.diff(offsets)
    return np.arange(offsets[-1]) - np.repeat(offsets[:-1], n)


def smooth_tracks(
    z: np.ndarray, offsets: np.ndarray, dt: float, meas_sd: float, q: float, budget: int = 200_000
) -> np.ndarray:
    """RTS smoother of a constant-acceleration model, per track and axis.

    Tracks are smoothed in groups of similar length (at most ``budget`` padded frames per
    group, which bounds memory); see :func:`_smooth_group` for the parameters and the
    result, shape (n_rows, 2, 3).
    """
    nf = np.diff(offsets)
    out = np.zeros((len(z), 2, 3))
    order = np.argsort(nf, kind="stable")
    lo = 0
    while lo < len(order):
        hi = lo + 1
        while hi < len(order) and nf[order[hi]] * (hi + 1 - lo) <= budget:
            hi += 1
        grp = order[lo:hi]
        rows = np.concatenate([np.arange(offsets[g], offsets[g + 1]) for g in grp])
        g_off = np.r_[0, np.cumsum(nf[grp])]
        out[rows] = _smooth_group(z[rows], g_off, dt, meas_sd, q)
        lo = hi
    return out


def _smooth_group(z: np.ndarray, offsets: np.ndarray, dt: float, meas_sd: float, q: float) -> np.ndarray:
    """RTS smoother of a constant-acceleration model, per track and axis.

    Parameters
    ----------
    z : ndarray of shape (n_rows, 2)
        Measured positions [m], rows grouped by track.
    offsets : ndarray of shape (n_tracks + 1,)
        Track ``i`` is rows ``offsets[i]:offsets[i+1]``.
    dt : float
        Frame interval [s].
    meas_sd : float
        Measurement noise [m] (per axis).
    q : float
        White-jerk spectral density [m²/s⁵].

    Returns
    -------
    ndarray of shape (n_rows, 2, 3)
        Smoothed position [m], velocity [m/s], acceleration [m/s²] per axis.
    """
    n_tr = len(offsets) - 1
    nf = np.diff(offsets)
    F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    Q = q * np.array([
        [dt**5 / 20, dt**4 / 8, dt**3 / 6],
        [dt**4 / 8, dt**3 / 3, dt**2 / 2],
        [dt**3 / 6, dt**2 / 2, dt],
    ])
    r = max(meas_sd, 1e-3) ** 2
    T = int(nf.max(initial=0))
    # states of all tracks at local frame k (tracks shorter than k are left as they are)
    xf = np.zeros((T, n_tr, 2, 3))
    Pf = np.zeros((T, n_tr, 3, 3))
    xp = np.zeros((T, n_tr, 2, 3))
    Pp = np.zeros((T, n_tr, 3, 3))
    x = np.zeros((n_tr, 2, 3))
    P = np.broadcast_to(np.diag([r, 100.0, 100.0]), (n_tr, 3, 3)).copy()
    x[:, :, 0] = z[offsets[:-1]] if n_tr else 0.0
    for k in range(T):  # frames of a track's life (vectorised over tracks)
        live = nf > k
        if k > 0:
            x_pred = x @ F.T
            P_pred = F @ P @ F.T + Q
        else:
            x_pred, P_pred = x, P
        xp[k], Pp[k] = x_pred, P_pred
        zk = np.zeros((n_tr, 2))
        zk[live] = z[offsets[:-1][live] + k]
        S = P_pred[:, 0, 0] + r
        K = P_pred[:, :, 0] / S[:, None]  # (n_tr, 3), same gain for both axes
        innov = zk - x_pred[:, :, 0]
        x_new = x_pred + K[:, None, :] * innov[:, :, None]
        P_new = P_pred - K[:, :, None] * P_pred[:, None, 0, :]
        x = np.where(live[:, None, None], x_new, x)
        P = np.where(live[:, None, None], P_new, P)
        xf[k], Pf[k] = x, P
    xs = xf.copy()
    for k in range(T - 2, -1, -1):  # backward pass
        live = nf > k + 1
        C = Pf[k] @ F.T @ np.linalg.inv(Pp[k + 1])
        upd = xf[k] + np.einsum("nij,naj->nai", C, xs[k + 1] - xp[k + 1])
        xs[k] = np.where(live[:, None, None], upd, xf[k])
    loc = _local_index(offsets)
    owner = np.repeat(np.arange(n_tr), nf)
    return xs[loc, owner]


def measure(
    tracks_meta: dict[str, np.ndarray],
    tracks: dict[str, np.ndarray],
    driver_track_id: np.ndarray,
    cfg: MeasurementConfig,
    rng: np.random.Generator,
    *,
    frame_rate: float,
    image_extent: tuple[float, float, float, float] | None,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], np.ndarray]:
    """Apply the measurement model to a recording's columns.

    Parameters
    ----------
    tracks_meta, tracks : dict of str to ndarray
        As returned by :func:`~isgmt_data.synth.recording.build_columns` (rows grouped by
        track, trackIds by first frame).
    driver_track_id : ndarray of shape (n_drivers,)
        trackId of each simulated driver.
    cfg : MeasurementConfig
    rng : numpy.random.Generator
        Source of the noise.
    frame_rate : float
        [Hz].
    image_extent : tuple of float or None
        (xmin, xmax, ymin, ymax) [m] of the background image (None: no border cut).

    Returns
    -------
    tracks_meta, tracks, driver_track_id
        Renumbered by first frame; a driver whose track was dropped entirely gets −1.
    """
    tm = dict(tracks_meta)
    tr = dict(tracks)
    n_tr = len(tm["trackId"])
    nf = tm["numFrames"].astype(np.int64)
    offsets = np.r_[0, np.cumsum(nf)]
    dt = 1.0 / frame_rate
    if not cfg.exact and n_tr:
        z = np.stack([tr["xCenter"], tr["yCenter"]], axis=1).astype(np.float64)
        owner = np.repeat(np.arange(n_tr), nf)
        if cfg.jitter_m > 0:
            # AR(1) offset per track, its stationary sd jitter_m
            phi = np.exp(-dt / cfg.jitter_tau_s)
            e = rng.normal(0.0, cfg.jitter_m * np.sqrt(1 - phi * phi), z.shape)
            start = offsets[:-1]
            e[start] = rng.normal(0.0, cfg.jitter_m, (n_tr, 2))
            # the recursion j_k = φ j_{k-1} + e_k within each track: one filter over all
            # rows (J), less what the previous tracks carry in, φ^(k−s+1)·J_{s−1}. (A
            # cumsum scaled by φ^(−k) overflowed past ~17,700 frames, 12 min, and its
            # huge sums wiped out the jitter of every later track.)
            from scipy.signal import lfilter

            J = lfilter([1.0], [1.0, -phi], e, axis=0)
            loc = _local_index(offsets).astype(np.float64)
            before = np.repeat(np.where(start[:, None] > 0, J[np.maximum(start - 1, 0)], 0.0), nf, axis=0)
            z = z + J - phi ** (loc + 1.0)[:, None] * before
        if cfg.noise_m > 0:
            z = z + rng.normal(0.0, cfg.noise_m, z.shape)
        if cfg.smooth:
            sd = float(np.hypot(cfg.noise_m, cfg.jitter_m))
            st = smooth_tracks(z, offsets, dt, sd, cfg.accel_noise)
            pos, vel, acc = st[:, :, 0], st[:, :, 1], st[:, :, 2]
        else:
            pos = z
            vel = np.stack([tr["xVelocity"], tr["yVelocity"]], axis=1)
            acc = np.stack([tr["xAcceleration"], tr["yAcceleration"]], axis=1)
        # a standing road user keeps the true heading (as the detector's box does);
        # a moving one points along its smoothed velocity
        spd = np.hypot(vel[:, 0], vel[:, 1])
        h_true = np.deg2rad(tr["heading"])
        h = np.where(spd > 0.5, np.arctan2(vel[:, 1], vel[:, 0]), h_true)
        c, s = np.cos(h), np.sin(h)
        tr["xCenter"], tr["yCenter"] = pos[:, 0], pos[:, 1]
        tr["heading"] = np.mod(np.rad2deg(h), 360.0)
        tr["heading"] = np.where(np.round(tr["heading"], 4) >= 360.0, 0.0, tr["heading"])
        tr["xVelocity"], tr["yVelocity"] = vel[:, 0], vel[:, 1]
        tr["xAcceleration"], tr["yAcceleration"] = acc[:, 0], acc[:, 1]
        tr["lonVelocity"] = vel[:, 0] * c + vel[:, 1] * s
        tr["latVelocity"] = -vel[:, 0] * s + vel[:, 1] * c
        tr["lonAcceleration"] = acc[:, 0] * c + acc[:, 1] * s
        tr["latAcceleration"] = -acc[:, 0] * s + acc[:, 1] * c
        del owner

    keep = np.ones(len(tr["frame"]), bool)
    warm = int(round(cfg.warmup_s * frame_rate))
    if warm:
        keep &= tr["frame"] >= warm
    if cfg.cut_at_border and image_extent is not None:
        x0, x1, y0, y1 = image_extent
        half = 0.5 * np.asarray(tr["length"], dtype=np.float64)
        inside = (tr["xCenter"] > x0 + half) & (tr["xCenter"] < x1 - half) \
            & (tr["yCenter"] > y0 + half) & (tr["yCenter"] < y1 - half)
        keep &= inside
    return _keep_rows(tm, tr, driver_track_id, keep, offsets, warm)


def _keep_rows(tm, tr, driver_track_id, keep, offsets, frame_shift):
    """Keep the longest run of kept rows of every track; renumber tracks by first frame."""
    n_tr = len(offsets) - 1
    nf = np.diff(offsets)
    owner = np.repeat(np.arange(n_tr), nf)
    start = np.r_[True, (keep[1:] != keep[:-1]) | (owner[1:] != owner[:-1])]
    run = np.cumsum(start) - 1
    run_len = np.bincount(run)
    run_owner = owner[start]
    run_keep = keep[start]
    score = np.where(run_keep, run_len, -1)
    best = np.full(n_tr, -1)
    best_len = np.full(n_tr, 0)
    order = np.lexsort((-score, run_owner))
    first = np.r_[True, run_owner[order][1:] != run_owner[order][:-1]]
    sel = order[first]
    ok = score[sel] >= 2  # a track needs two frames
    best[run_owner[sel][ok]] = sel[ok]
    best_len[run_owner[sel][ok]] = run_len[sel][ok]
    row_keep = (best[owner] == run) & (best[owner] >= 0)
    alive = best >= 0
    frame = tr["frame"] - frame_shift
    new_f0 = np.full(n_tr, np.iinfo(np.int64).max)
    np.minimum.at(new_f0, owner[row_keep], frame[row_keep])
    old_ids = np.nonzero(alive)[0]
    order = old_ids[np.lexsort((old_ids, new_f0[old_ids]))]
    new_id = np.full(n_tr, -1, np.int64)
    new_id[order] = np.arange(len(order))
    rows = np.nonzero(row_keep)[0]
    rows = rows[np.argsort(new_id[owner[rows]], kind="stable")]
    out_tr = {k: np.asarray(v)[rows] for k, v in tr.items()}
    out_tr["frame"] = frame[rows].astype(np.int32)
    out_tr["trackId"] = new_id[owner[rows]].astype(np.int32)
    f0_rows = new_f0[owner[rows]]
    out_tr["trackLifetime"] = (out_tr["frame"] - f0_rows).astype(np.int32)
    out_tm = {k: np.asarray(v)[order] for k, v in tm.items()}
    out_tm["trackId"] = np.arange(len(order), dtype=np.int32)
    out_tm["initialFrame"] = new_f0[order].astype(np.int32)
    out_tm["numFrames"] = best_len[order].astype(np.int32)
    out_tm["finalFrame"] = (new_f0[order] + best_len[order] - 1).astype(np.int32)
    drv = np.asarray(driver_track_id, dtype=np.int64)
    return out_tm, out_tr, new_id[drv]
