"""A synthetic dataset folder: recordings in the published levelX layout plus ground truth.

:func:`generate_dataset` writes ``ROOT/data/XX_tracks.csv`` … (read by
:mod:`isgmt_data.ingest` like the real data) and ``ROOT/groundtruth/`` (never read by
``extract``): each driver's β, and the stand-in density they were drawn from.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from isgmt_data._atomic import write_text_atomic
from isgmt_data.errors import InputError
from isgmt_data.synth.traffic import DEFAULT_LAMBDA

__all__ = ["check_request", "dataset_root", "generate_dataset"]

_ROOT_RE = re.compile(r"^[A-Za-z]+-dataset-v\d+\.\d+")


def dataset_root(out: str | os.PathLike[str], dataset: str) -> Path:
    """The dataset folder to write into for ``--out``.

    ``out`` itself when its name looks like a dataset folder (``inD-dataset-v1.1``), when
    it does not exist yet, or when it is empty or already holds a ``data/`` folder;
    otherwise (an existing folder with other content: a parent) ``out/<dataset>-dataset-v1.1``.
    """
    out = Path(out)
    if _ROOT_RE.match(out.name) or not out.exists():
        return out
    if not out.is_dir():
        raise InputError(f"--out {out} exists and is not a folder; pass a folder for the dataset")
    if (out / "data").is_dir() or not any(out.iterdir()):
        return out
    return out / f"{dataset}-dataset-v1.1"


def generate_dataset(
    out_root: str | os.PathLike[str],
    *,
    dataset: str = "inD",
    location: str = "heckstrasse",
    n_recordings: int = 1,
    duration_s: float = 900.0,
    seed: int = 0,
    lam: float | None = None,
    progress: Callable[[float], None] | None = None,
    density: str = "standin",
    measurement=None,
    traffic=None,
) -> Path:
    """Write ``n_recordings`` synthetic recordings of a location; return the dataset folder.

    Parameters
    ----------
    out_root : path-like
        Dataset folder, or a parent folder in which ``<dataset>-dataset-v1.1`` is created
        (see :func:`dataset_root`).
    dataset : str
        ``inD`` or ``rounD`` (case-insensitive).
    location : str
        Location name, alias or id (``heckstrasse``, ``Heckstraße``, ``3``, ``neuweiler``).
    n_recordings : int
        Number of recordings; their ids are the location's real recording ids in order
        (Heckstraße 30–32, Neuköllner Str. 00–06, Neuweiler 02–23, …).
    duration_s : float
        Length of each recording [s].
    seed : int
        Seed of every random draw: the same seed writes the same bytes.
    lam : float, optional
        Rationality scale λ of the drivers (ground truth); default
        :data:`DEFAULT_LAMBDA`.
    progress : callable, optional
        Called with the fraction of a recording simulated since its last call, several
        times per recording (every 5 s of simulated traffic, a warm-up included); the
        calls of one recording add up to 1, those of a run to ``n_recordings``.
    density : {"standin", "bimodal", "skewed"}, default "standin"
        Density the drivers' β are drawn from
        (:func:`isgmt_data.synth.standins.density_for`).
    measurement : MeasurementConfig, optional
        The drone's measurement (:mod:`isgmt_data.synth.measurement`: position noise and
        jitter, the RTS smoothing, a start mid-traffic, tracks cut at the image border);
        default none (exact tracks from frame 0; the sample leaves it off too: on
        measured tracks the IRL misses its recovery targets even with its Gaussian
        observation model, docs/irl.md, docs/synthetic-data.md).
    traffic : TrafficConfig, optional
        The traffic model (:class:`~isgmt_data.synth.traffic.TrafficConfig`: arrivals,
        right of way); default its defaults.

    Returns
    -------
    Path
        The dataset folder (``…/data`` and ``…/groundtruth`` inside).
    """
    from isgmt_data.behaviour import DT
    from isgmt_data.ingest import Recording, write_recording
    from isgmt_data.scenes import get_scene, render_background
    from isgmt_data.synth.recording import FRAME_RATE, WEEKDAYS, build_columns
    from isgmt_data.synth.standins import density_for
    from isgmt_data.synth.traffic import simulate_traffic

    ds, loc, lam = check_request(dataset, location, n_recordings, duration_s, lam)
    ids = list(loc.recording_ids or ())
    try:
        scene = get_scene(loc.slug)
    except InputError as exc:
        raise InputError(f"no synthetic scene for {loc.name} ({ds}): {exc}") from None

    root = dataset_root(out_root, ds)
    data_dir = root / "data"
    gt_dir = root / "groundtruth"
    background = render_background(scene)
    dens = density_for(density, loc.slug)
    speed_limit = float(loc.speed_limit or scene.speed_limit)
    # Bendplatz, Frankenburg and Kackertstraße: the reference gives no position, and
    # none is made up; the columns stay, empty (NaN), as the reader accepts
    lat, lon = scene.lat_lon or (np.nan, np.nan)
    utm = loc.utm_origin or scene.utm_origin or (np.nan, np.nan)
    from isgmt_data.synth.measurement import EXACT, measure

    meas = EXACT if measurement is None else measurement
    traffic_cfg = traffic  # (the loop below names each recording's result `traffic`)
    warm_steps = int(round(meas.warmup_s / DT))
    if warm_steps % 2 or abs(warm_steps * DT - meas.warmup_s) > 1e-9:
        raise InputError(f"warmup_s must be a multiple of 0.2 s, got {meas.warmup_s}")
    seeds = np.random.SeedSequence(int(seed)).spawn(n_recordings)
    # progress in recordings: each model step is this fraction of one (warm-up included)
    share = 1.0 / int(round((duration_s + meas.warmup_s) / DT))
    n_frames = int(round((duration_s + meas.warmup_s) * FRAME_RATE))
    m_px = scene.m_per_px
    image = (0.0, scene.image_size[0] * m_px, -scene.image_size[1] * m_px, 0.0)
    for rid, ss in zip(ids[:n_recordings], seeds, strict=False):
        s_traffic, s_extra, s_meas = ss.spawn(3)
        on_step = None if progress is None else (lambda k: progress(k * share))
        traffic = simulate_traffic(
            scene, duration_s=duration_s + meas.warmup_s, seed=int(s_traffic.generate_state(1)[0]), lam=lam,
            standin=dens, speed_limit=speed_limit, on_step=on_step, config=traffic_cfg,
        )
        tm, tr, drv_tid = build_columns(traffic, scene, np.random.default_rng(s_extra), n_frames, rid)
        if measurement is not None:
            tm, tr, drv_tid = measure(tm, tr, drv_tid, meas, np.random.default_rng(s_meas),
                                      frame_rate=FRAME_RATE, image_extent=image)
        meta = {
            "recordingId": rid,
            "locationId": loc.location_id,
            "frameRate": FRAME_RATE,
            "speedLimit": speed_limit,
            "weekday": WEEKDAYS[rid % len(WEEKDAYS)],
            "startTime": float(8 + rid % 10),
            "latLocation": float(lat),
            "lonLocation": float(lon),
            "xUtmOrigin": float(utm[0]),
            "yUtmOrigin": float(utm[1]),
            "orthoPxToMeter": float(loc.ortho_px_to_meter or scene.ortho_px_to_meter),
        }
        rec = Recording.from_columns(meta, tm, tr, background=background)
        write_recording(data_dir, rec)
        _write_groundtruth(gt_dir, rid, traffic, drv_tid)
    _write_density(gt_dir, dens, loc.slug, lam, ds)
    return root


def check_request(dataset: str, location: str, n_recordings: int, duration_s: float, lam: float | None):
    """Validate the arguments of :func:`generate_dataset` before any work.

    Returns
    -------
    (str, Location, float)
        Canonical dataset name, the location and λ.

    Raises
    ------
    InputError
        Unknown dataset/location, too many recordings for the location's id range, a
        duration under 30 s, λ not > 0.
    """
    from isgmt_data.ingest import get_location, normalize_dataset

    ds = normalize_dataset(dataset)
    loc = get_location(ds, location)
    if isinstance(n_recordings, bool) or not isinstance(n_recordings, int | np.integer) or n_recordings < 1:
        raise InputError(f"--recordings must be a whole number >= 1, got {n_recordings!r}")
    if not (np.isfinite(duration_s) and duration_s >= 30.0):
        raise InputError(f"--duration must be at least 30 s, got {duration_s!r}")
    lam = DEFAULT_LAMBDA if lam is None else float(lam)
    if not (np.isfinite(lam) and lam > 0):
        raise InputError(f"--lambda must be > 0, got {lam!r}")
    ids = list(loc.recording_ids or ())
    if n_recordings > len(ids):
        raise InputError(
            f"{loc.name} has {len(ids)} recording ids ({_id_range(ids)}); asked for "
            f"{n_recordings} recordings: use --recordings <= {len(ids)} or a longer --duration"
        )
    return ds, loc, lam


def _id_range(ids: list[int]) -> str:
    return f"{ids[0]:02d}–{ids[-1]:02d}" if ids else "none"


def _write_groundtruth(gt_dir: Path, rid: int, traffic, track_id: np.ndarray) -> None:
    """``XX_groundtruth.csv``: trackId, beta, class, route of every simulated driver."""
    seen = np.nonzero(track_id >= 0)[0]  # drivers that were in the recorded window
    order = seen[np.argsort(track_id[seen])]
    lines = ["trackId,beta,class,route"]
    names = traffic.route_names
    lines += [
        f"{int(track_id[i])},{traffic.beta[i]:.6f},{traffic.vehicle_class[i]},{names[traffic.route[i]]}"
        for i in order
    ]
    write_text_atomic(gt_dir / f"{rid:02d}_groundtruth.csv", "\n".join(lines) + "\n")


def _write_density(gt_dir: Path, dens, slug: str, lam: float, dataset: str) -> None:
    doc = {
        "description": dens.description,
        "standin": True,
        "dataset": dataset,
        "location": slug,
        "lambda": lam,
        "x": [round(float(v), 6) for v in dens.x],
        "density": [round(float(v), 8) for v in dens.density],
        "mean": round(dens.mean, 6),
        "std": round(dens.std, 6),
        "mode": round(dens.mode, 6),
        "target": list(dens.target),
        "published_summaries": dens.published,
    }
    write_text_atomic(gt_dir / "density.json", json.dumps(doc, indent=1, sort_keys=True) + "\n")
    write_text_atomic(
        gt_dir / "README.md",
        "# Ground truth of a synthetic dataset (isgmt)\n\n"
        f"The β of every simulated driver (`XX_groundtruth.csv`) was drawn from a **stand-in "
        f"density, not the real data**: {dens.description}. The drivers choose speed profiles "
        f"with probability ∝ exp(λ·(R1 + β·R2)), λ = {lam:g} (`density.json`). "
        "`isgmt-data extract` never reads this folder.\n",
    )
