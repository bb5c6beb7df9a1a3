"""Turn simulated traffic into a levelX recording (25 Hz, every published column).

Drivers come from :func:`~isgmt_data.synth.traffic.simulate_traffic` (speeds piecewise
linear between model steps, so positions between steps are exact quadratics); added
here are pedestrians and bicycles on side paths (zero width and length, as published)
and a few parked cars present for the whole recording, so that the vehicle filters
matter. Every column is derived from one motion: heading = direction of the path (so of
the velocity), x/y velocity = speed along it, lon/lat acceleration = along-path
acceleration and ``v²·κ``, rotated into x/y.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from isgmt_data.behaviour import DT
from isgmt_data.scenes.boxes import boxes_overlap

#: Frame rate of the levelX recordings [Hz].
FRAME_RATE: float = 25.0
WEEKDAYS = ("monday", "tuesday", "wednesday", "thursday", "friday")


def _route_curvature(path) -> tuple[np.ndarray, np.ndarray]:
    """Signed curvature [1/m] of a polyline at its segment midpoints' arc lengths."""
    d = np.diff(path.points, axis=0)
    h = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    mid = 0.5 * (path.s[1:] + path.s[:-1])
    if len(h) < 2:
        return np.array([0.0, path.length]), np.zeros(2)
    k = np.diff(h) / np.maximum(np.diff(mid), 1e-9)
    return 0.5 * (mid[1:] + mid[:-1]), k


def _frames_of(spawn_step: np.ndarray, n_steps: np.ndarray):
    """25 Hz frames covered by step samples ``spawn_step .. spawn_step + n_steps − 1``."""
    per_step = FRAME_RATE * DT  # 2.5 frames per step
    f0 = np.round(spawn_step * per_step).astype(np.int64)
    nf = np.floor((n_steps - 1) * per_step + 1e-9).astype(np.int64) + 1
    owner = np.repeat(np.arange(len(f0)), nf)
    local = np.arange(nf.sum()) - np.repeat(np.r_[0, np.cumsum(nf)[:-1]], nf)
    return f0, nf, owner, local


def driver_columns(traffic, scene) -> dict[str, np.ndarray]:
    """Per-frame columns of the simulated drivers (flat, grouped by vehicle).

    Returns
    -------
    dict
        ``veh`` (vehicle index), ``frame``, ``x``, ``y``, ``heading`` [rad], ``v``,
        ``a_lon``, ``a_lat`` of shape (n_rows,), and per vehicle ``f0``, ``nf``.
    """
    n_steps = np.diff(traffic.offsets)
    f0, nf, owner, local = _frames_of(traffic.spawn_step, n_steps)
    t_rel = local / FRAME_RATE  # since the vehicle's first sample [s]
    i = np.minimum(np.floor(t_rel / DT + 1e-9).astype(np.int64), n_steps[owner] - 2)
    i = np.maximum(i, 0)
    tau = t_rel - i * DT
    base = traffic.offsets[:-1][owner] + i
    s_i, v_i = traffic.s[base], traffic.v[base]
    nxt = np.minimum(base + 1, traffic.offsets[1:][owner] - 1)
    a_i = (traffic.v[nxt] - v_i) / DT
    s = s_i + v_i * tau + 0.5 * a_i * tau * tau
    # between two steps a vehicle stays between its two positions: a step the overlap
    # hold stopped (v_i > 0, s_{i+1} = s_i) would otherwise carry it past s_i at the
    # 25-Hz frames in between, into the box it was held from (the one overlapping pair
    # in 2 h at six locations with the right of way on); elsewhere a no-op (s_{i+1} is
    # the trapezoid of v_i, v_{i+1})
    s_j = traffic.s[nxt]
    s = np.clip(s, np.minimum(s_i, s_j), np.maximum(s_i, s_j))
    v = np.maximum(v_i + a_i * tau, 0.0)
    names = traffic.route_names
    route = traffic.route[owner]
    x = np.empty_like(s)
    y = np.empty_like(s)
    hd = np.empty_like(s)
    kap = np.empty_like(s)
    for r in np.unique(route):  # routes, not vehicles
        m = route == r
        path = scene.routes[names[r]].path
        sr = np.clip(s[m], 0.0, path.length)
        xy = path.position(sr)
        x[m], y[m] = xy[:, 0], xy[:, 1]
        hd[m] = path.heading(np.minimum(sr, path.length - 1e-9))
        ks, kv = _route_curvature(path)
        kap[m] = np.interp(sr, ks, kv)
    return {
        "veh": owner, "frame": f0[owner] + local, "x": x, "y": y, "heading": hd, "v": v,
        "a_lon": a_i, "a_lat": v * v * kap, "f0": f0, "nf": nf,
    }


def _offset_path(points: np.ndarray, offset: float, length: float) -> np.ndarray:
    """The first ``length`` metres of a polyline shifted ``offset`` metres to its right."""
    from isgmt_data.scenes.geometry import Polyline

    pl = Polyline(points)
    s = np.linspace(0.0, min(length, pl.length), max(int(min(length, pl.length) / 0.5), 2))
    p = pl.position(s)
    h = pl.heading(np.minimum(s, pl.length - 1e-9))
    right = np.stack([np.sin(h), -np.cos(h)], axis=1)
    return p + offset * right


#: Least free space between two parked cars on one strip, bumper to bumper [m].
PARKING_GAP = 1.0


def _park(scene, names, routes, s, width, length, reach):
    """Poses of parked cars on the strips beside their routes, no two overlapping.

    Routes of one entry share their approach, hence its strip: a car whose box would
    meet an earlier one's is moved along its route to stand ``PARKING_GAP`` behind it
    (or ahead of it when there is no room behind), and dropped if that still overlaps.

    Returns
    -------
    x, y, heading : lists of float
        Centres [m] and headings [rad] of the kept cars.
    keep : ndarray of bool
    """
    w = scene.lane_width
    n = len(routes)
    s = np.array(s, float)  # where each car stands along its route [m], updated when moved
    pose = np.zeros((n, 3))
    keep = np.ones(n, bool)

    def place(i, si):
        pl = scene.routes[names[routes[i]]].path
        h = float(pl.heading(si))
        p = pl.position(si) + (0.5 * w + 1.2) * np.array([np.sin(h), -np.cos(h)])
        return np.array([p[0], p[1], h])

    def clash(i):
        j = np.flatnonzero(keep[:i])
        if len(j) == 0:
            return None
        hit = boxes_overlap(np.repeat(pose[i:i + 1, :2], len(j), 0), np.full(len(j), pose[i, 2]),
                            np.full(len(j), length[i]), np.full(len(j), width[i]),
                            pose[j, :2], pose[j, 2], length[j], width[j], margin=0.5 * PARKING_GAP)
        return int(j[np.argmax(hit)]) if hit.any() else None

    for i in range(n):
        pose[i] = place(i, s[i])
        j = clash(i)
        if j is None:
            continue
        step = 0.5 * (length[i] + length[j]) + PARKING_GAP
        for si in (s[j] - step, s[j] + step):
            if 1.0 <= si <= max(reach[routes[i]] - 3.0, 1.0):
                pose[i] = place(i, si)
                if clash(i) is None:
                    s[i] = si
                    break
        else:
            keep[i] = False
    return list(pose[keep, 0]), list(pose[keep, 1]), list(pose[keep, 2]), keep


def vru_and_parked(
    scene, rng: np.random.Generator, n_frames: int, *, ped_rate: float = 1 / 20,
    bike_rate: float = 1 / 40, n_parked: int = 3,
) -> list[dict[str, Any]]:
    """Pedestrians, bicycles (constant speed along side paths) and parked cars.

    Returns a list of track groups, each a dict with ``class``, ``width``, ``length``
    (per track) and flat per-frame ``frame``, ``x``, ``y``, ``heading``, ``v`` plus the
    per-track ``f0`` and ``nf``.
    """
    duration = n_frames / FRAME_RATE
    names = scene.route_names()
    w = scene.lane_width
    groups = []
    # beside each approach lane, to its right: a parking strip (parked cars, centre 1.2 m
    # past the kerb), a cycle path (3.0 m) and a footway (4.3 m); the VRU paths end 5 m
    # before the route's first crossing or merge, so they never run through a road
    reach = {}
    for k, n in enumerate(names):
        zones = [c.s_a[0] for c in scene.conflicts_of(n) if c.kind != "diverge"]
        reach[k] = max(min([40.0, *[z - 5.0 for z in zones]]), 5.0)
    for cls, rate, speed, off in (
        ("pedestrian", ped_rate, (1.0, 1.7), 0.5 * w + 4.3),
        ("bicycle", bike_rate, (3.0, 6.0), 0.5 * w + 3.0),
    ):
        n = rng.poisson(rate * duration)
        if n == 0:
            continue
        t0 = np.sort(rng.uniform(0.0, duration - 10.0, n))
        r = rng.integers(0, len(names), n)
        spd = rng.uniform(*speed, n)
        # each VRU walks its route's side path (first 40 m, the approach arm)
        paths = [_offset_path(scene.routes[names[k]].path.points, off, reach[k]) for k in range(len(names))]
        plen = np.array([np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)) for p in paths])
        f0 = np.round(t0 * FRAME_RATE).astype(np.int64)
        nf = np.minimum(np.floor(plen[r] / spd * FRAME_RATE).astype(np.int64) + 1, n_frames - f0)
        owner = np.repeat(np.arange(n), nf)
        local = np.arange(nf.sum()) - np.repeat(np.r_[0, np.cumsum(nf)[:-1]], nf)
        s = spd[owner] * local / FRAME_RATE
        x = np.empty(len(s))
        y = np.empty(len(s))
        hd = np.empty(len(s))
        for k in np.unique(r):  # routes, not road users
            m = r[owner] == k
            from isgmt_data.scenes.geometry import Polyline

            pl = Polyline(paths[k])
            xy = pl.position(s[m])
            x[m], y[m] = xy[:, 0], xy[:, 1]
            hd[m] = pl.heading(np.minimum(s[m], pl.length - 1e-9))
        groups.append({
            "class": np.full(n, cls), "width": np.zeros(n), "length": np.zeros(n),
            "frame": f0[owner] + local, "x": x, "y": y, "heading": hd, "v": spd[owner],
            "f0": f0, "nf": nf, "a_lon": np.zeros(len(s)), "a_lat": np.zeros(len(s)),
        })
    if n_parked:
        r = rng.choice(len(names), size=min(n_parked, len(names)), replace=False)
        n_parked = len(r)
        # the draws keep their order (s per car, then widths, then lengths), so a recording
        # whose parked cars stand apart is the same as before the overlap fix below
        s = np.array([rng.uniform(5.0, max(min(30.0, reach[k] - 3.0), 6.0)) for k in r])
        width, length = rng.uniform(1.7, 2.0, n_parked), rng.uniform(4.0, 5.0, n_parked)
        x, y, hd, keep = _park(scene, names, r, s, width, length, reach)
        n_parked = int(keep.sum())
        width, length = width[keep], length[keep]
        nf = np.full(n_parked, n_frames)
        owner = np.repeat(np.arange(n_parked), nf)
        local = np.arange(nf.sum()) - np.repeat(np.r_[0, np.cumsum(nf)[:-1]], nf)
        groups.append({
            "class": np.full(n_parked, "car"), "width": width,
            "length": length, "frame": local,
            "x": np.asarray(x)[owner], "y": np.asarray(y)[owner], "heading": np.asarray(hd)[owner],
            "v": np.zeros(len(owner)), "f0": np.zeros(n_parked, np.int64), "nf": nf,
            "a_lon": np.zeros(len(owner)), "a_lat": np.zeros(len(owner)),
        })
    return groups


def build_columns(
    traffic, scene, rng: np.random.Generator, n_frames: int, recording_id: int
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], np.ndarray]:
    """``tracks_meta`` and ``tracks`` columns of one recording, trackIds by first frame.

    Returns
    -------
    tracks_meta, tracks : dict of str to ndarray
        Columns as published (``recordingId`` and ``trackLifetime`` included).
    driver_track_id : ndarray of shape (n_drivers,)
        trackId of each simulated driver (for the ground truth).
    """
    drv = driver_columns(traffic, scene)
    n_drv = len(drv["f0"])
    groups = [{
        "class": traffic.vehicle_class.astype(str), "width": traffic.width, "length": traffic.length,
        **{k: drv[k] for k in ("frame", "x", "y", "heading", "v", "f0", "nf", "a_lon", "a_lat")},
    }] + vru_and_parked(scene, rng, n_frames)
    cls = np.concatenate([g["class"] for g in groups])
    width = np.concatenate([g["width"] for g in groups])
    length = np.concatenate([g["length"] for g in groups])
    f0 = np.concatenate([g["f0"] for g in groups]).astype(np.int64)
    nf = np.concatenate([g["nf"] for g in groups]).astype(np.int64)
    cols = {k: np.concatenate([g[k] for g in groups]) for k in ("frame", "x", "y", "heading", "v", "a_lon", "a_lat")}
    # rows of each track in order; tracks numbered by first frame (as in the recordings)
    n_tr = len(f0)
    order = np.lexsort((np.arange(n_tr), f0))
    track_id = np.empty(n_tr, dtype=np.int64)
    track_id[order] = np.arange(n_tr)
    row_owner = np.repeat(np.arange(n_tr), nf)
    rows = np.argsort(track_id[row_owner], kind="stable")
    tid_rows = track_id[row_owner][rows]
    frame = cols["frame"][rows].astype(np.int64)
    h = cols["heading"][rows]
    v = cols["v"][rows]
    a_lon = cols["a_lon"][rows]
    a_lat = cols["a_lat"][rows]
    c, s_ = np.cos(h), np.sin(h)
    tm_order = np.argsort(track_id)
    tracks_meta = {
        "recordingId": np.full(n_tr, recording_id, np.int32),
        "trackId": track_id[tm_order].astype(np.int32),
        "initialFrame": f0[tm_order].astype(np.int32),
        "finalFrame": (f0 + nf - 1)[tm_order].astype(np.int32),
        "numFrames": nf[tm_order].astype(np.int32),
        "width": np.round(width[tm_order], 2),
        "length": np.round(length[tm_order], 2),
        "class": cls[tm_order].astype(object),
    }
    wl = row_owner[rows]
    tracks = {
        "recordingId": np.full(len(rows), recording_id, np.int32),
        "trackId": tid_rows.astype(np.int32),
        "frame": frame.astype(np.int32),
        "trackLifetime": (frame - f0[wl]).astype(np.int32),
        "xCenter": cols["x"][rows],
        "yCenter": cols["y"][rows],
        "heading": np.mod(np.rad2deg(h), 360.0),
        "width": np.round(width[wl], 2),
        "length": np.round(length[wl], 2),
        "xVelocity": v * c,
        "yVelocity": v * s_,
        "xAcceleration": a_lon * c - a_lat * s_,
        "yAcceleration": a_lon * s_ + a_lat * c,
        "lonVelocity": v,
        "latVelocity": np.zeros(len(rows)),
        "lonAcceleration": a_lon,
        "latAcceleration": a_lat,
    }
    # 4-decimal rounding can turn 359.99996 into 360.0000: keep heading in [0, 360)
    tracks["heading"] = np.where(np.round(tracks["heading"], 4) >= 360.0, 0.0, tracks["heading"])
    return tracks_meta, tracks, track_id[:n_drv]
