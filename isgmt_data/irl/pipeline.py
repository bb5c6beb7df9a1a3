"""The IRL pipeline: dataset discovery → reader → vehicle selection → features → estimator.

:func:`extract_betas` gives the betas table (SPEC §5) and its provenance;
:func:`isgmt_data.irl.types.write_betas` writes it as ``betas.parquet`` (the provenance
in the file's key-value metadata; ``isgmt.root`` = the dataset root relative to the
file, which ``fit-kde`` uses to find a synthetic dataset's ground truth; the recordings'
files by name and sha256 in ``isgmt.inputs``; no timings, so identical runs write
identical bytes).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from isgmt_data.errors import InputError
from isgmt_data.irl.types import BETAS_COLUMNS, CURVE_COLUMN, CURVE_GRID, INITIAL_FRAME_COLUMN
from isgmt_data.provenance import file_record, package_version

__all__ = ["extract_betas"]


def _ranges(ids: Sequence[int]) -> str:
    """``[0, 1, 2, 5]`` → ``"00-02, 05"`` (compact recording lists for messages)."""
    ids = sorted(int(i) for i in ids)
    out: list[str] = []
    i = 0
    while i < len(ids):
        j = i
        while j + 1 < len(ids) and ids[j + 1] == ids[j] + 1:
            j += 1
        out.append(f"{ids[i]:02d}" if i == j else f"{ids[i]:02d}-{ids[j]:02d}")
        i = j + 1
    return ", ".join(out)


def _what_is_there(info: Any, dataset: str) -> str:
    """Human summary of the locations and recordings under a root, for error messages."""
    from isgmt_data.ingest import list_locations

    by_loc: dict[int | None, list[int]] = {}
    for r in info.recording_ids:
        by_loc.setdefault(info.location_ids.get(r), []).append(r)
    try:
        names = {loc.location_id: loc.slug for loc in list_locations(info.dataset or dataset)}
    except InputError:
        names = {}
    parts = []
    for lid, recs in sorted(by_loc.items(), key=lambda kv: (kv[0] is None, kv[0] or 0)):
        label = "unknown location" if lid is None else f"{names.get(lid, 'locationId')} ({lid})"
        parts.append(f"{label}: recordings {_ranges(recs)}")
    return "; ".join(parts) if parts else "no recordings"


def _resolve_recordings(
    info: Any, loc: Any, dataset: str, recordings: Sequence[int] | None
) -> list[int]:
    available = list(info.recordings_at(loc.location_id))
    root = info.root
    if not available:
        raise InputError(
            f"{root}: no {dataset} recordings of {loc.slug} (locationId {loc.location_id}); "
            f"it holds {_what_is_there(info, dataset)}. Pass one of those locations or another --root"
        )
    if recordings is None:
        return available
    wanted = [int(r) for r in recordings]
    if not wanted:
        raise InputError("--recordings is empty; pass ids such as 30,31 or leave it out for all")
    missing = [r for r in wanted if r not in available]
    if missing:
        raise InputError(
            f"{root}: recording(s) {_ranges(missing)} are not {loc.slug} recordings here; "
            f"{loc.slug} has {_ranges(available)}"
        )
    return sorted(set(wanted))


def _input_records(data_dir: Path, rec_ids: Sequence[int]) -> list[dict[str, str]]:
    """Name and sha256 of every file of the recordings read (tracks, meta): the data itself."""
    from isgmt_data.ingest.schema import recording_file

    paths = (recording_file(data_dir, rid, kind) for rid in rec_ids
             for kind in ("tracks", "tracks_meta", "recording_meta"))
    return [file_record(p) for p in paths if p.is_file()]


def _initial_frames(recs: list[Any], table: Any) -> np.ndarray:
    """The tracksMeta ``initialFrame`` of every row of ``table`` (by recordingId, trackId)."""
    import pandas as pd

    meta = pd.concat(
        [pd.DataFrame({"recordingId": np.full(r.n_tracks, r.recording_id, dtype=np.int64),
                       "trackId": r.track_ids.astype(np.int64),
                       INITIAL_FRAME_COLUMN: r.meta_column("initialFrame").astype(np.int64)})
         for r in recs],
        ignore_index=True,
    )
    keyed = table[["recordingId", "trackId"]].merge(meta, on=["recordingId", "trackId"], how="left",
                                                    validate="one_to_one")
    return keyed[INITIAL_FRAME_COLUMN].to_numpy(dtype=np.int64)


def extract_betas(
    root: str | os.PathLike[str],
    dataset: str,
    location: str | int,
    recordings: Sequence[int] | None = None,
    lam: float | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    *,
    estimator_params: dict[str, Any] | None = None,
    feature_params: dict[str, Any] | None = None,
    workers: int = 1,
) -> tuple[Any, dict[str, Any]]:
    """β̂ of every selected road user of a location's recordings.

    Parameters
    ----------
    root : path-like
        Dataset folder (``inD-dataset-v1.1/``), its ``data/`` folder, or a folder
        holding one dataset folder.
    dataset : str
        ``inD``, ``rounD``, … (case-insensitive).
    location : str or int
        Location name or id (``heckstrasse``, ``Heckstraße``, ``3``).
    recordings : sequence of int, optional
        Recording ids to use (default: all of the location under ``root``).
    lam : float, optional
        Rationality scale λ; estimated by pooled maximum likelihood when None.
    progress : callable, optional
        ``progress(stage, done, total)`` after each step, stages ``"read"``,
        ``"features"`` (per recording) and ``"estimate"`` (0/1, then 1/1).
    estimator_params : dict, optional
        Further keyword arguments of :class:`~isgmt_data.irl.MaxEntBetaEstimator`.
    feature_params : dict, optional
        Keyword arguments of :func:`~isgmt_data.irl.features.build_features`
        (``horizon_s`` [s], ``n_candidates``, ``config``).
    workers : int, default 1
        Processes computing the recordings' features in parallel; the result does not
        depend on it.

    Returns
    -------
    table : pandas.DataFrame
        One row per selected road user, columns
        :data:`~isgmt_data.irl.types.BETAS_COLUMNS` typed int64,
        float64, bool and string, then
        :data:`~isgmt_data.irl.types.INITIAL_FRAME_COLUMN` (the track's first frame)
        and :data:`~isgmt_data.irl.types.CURVE_COLUMN`: each vehicle's data
        log-likelihood on :data:`~isgmt_data.irl.types.CURVE_GRID` at λ (every
        vehicle, identifiable or not; zeros where the decisions say nothing on β).
    provenance : dict
        Plain data: package version, dataset, location, root, recordings, ``lambda``
        (λ̂ or the given λ), ``lambda_se``, ``lambda_se_robust`` (per-vehicle sandwich,
        ``MaxEntBetaEstimator.robust_lambda_se``), ``lambda_given``, counts, IRL settings
        (features and estimator), seconds per stage.

    Raises
    ------
    MissingInputError
        ``root`` does not exist.
    InputError
        Unknown dataset/location, a root holding another dataset, no recordings of the
        location (the message lists what is there), unknown recording ids, no vehicles.
    """
    import pandas as pd

    from isgmt_data.ingest import discover_dataset, get_location, normalize_dataset, read_recording
    from isgmt_data.irl.estimator import MaxEntBetaEstimator
    from isgmt_data.irl.features import build_features

    t_start = time.perf_counter()
    ds = normalize_dataset(dataset)
    loc = get_location(ds, location)
    info = discover_dataset(root)
    if info.dataset is not None and info.dataset != ds:
        raise InputError(
            f"{info.root}: holds the {info.dataset} dataset, not {ds}; pass --dataset "
            f"{info.dataset} or the root of a {ds} dataset"
        )
    rec_ids = _resolve_recordings(info, loc, ds, recordings)
    report = progress or (lambda stage, done, total: None)

    recs = []
    for i, rid in enumerate(rec_ids):
        recs.append(read_recording(info.data_dir, rid))
        report("read", i + 1, len(rec_ids))
    t_read = time.perf_counter()

    done = [0]

    def _feature_step(_n: int) -> None:
        done[0] += 1
        report("features", done[0], len(rec_ids))

    features = build_features(recs, progress=_feature_step, workers=workers, **(feature_params or {}))
    t_feat = time.perf_counter()
    if features.n_vehicles == 0:
        n_tracks = sum(r.n_tracks for r in recs)
        raise InputError(
            f"no vehicles to estimate in {loc.slug} recording(s) {_ranges(rec_ids)} "
            f"({n_tracks} tracks, none a moving car/truck/bus); check the recordings"
        )
    if features.n_decisions == 0:
        raise InputError(
            f"no decision points for the {features.n_vehicles} vehicles of {loc.slug} recording(s) "
            f"{_ranges(rec_ids)}: tracks too short for the decision horizon or without partners"
        )
    report("estimate", 0, 1)
    est = MaxEntBetaEstimator(lam=lam, **(estimator_params or {})).fit(features)
    curves = est.loglik_curves(CURVE_GRID).astype(np.float32)
    lam_se_robust = est.robust_lambda_se()  # vehicles as clusters: honest under correlated decisions
    report("estimate", 1, 1)
    t_est = time.perf_counter()

    frame = est.to_frame()
    n = len(frame)
    frame.insert(0, "location", pd.array([loc.slug] * n, dtype="string"))
    frame.insert(0, "dataset", pd.array([ds] * n, dtype="string"))
    table = frame[list(BETAS_COLUMNS)].reset_index(drop=True)
    table[INITIAL_FRAME_COLUMN] = _initial_frames(recs, table)
    table[CURVE_COLUMN] = list(curves)

    ident = table["identifiable"].to_numpy()
    beta_id = table["beta"].to_numpy()[ident]
    provenance: dict[str, Any] = {
        "isgmt_version": package_version(),
        "dataset": ds,
        "location": loc.slug,
        "location_id": int(loc.location_id),
        "root": os.fspath(Path(info.root).resolve()),
        "recordings": [int(r) for r in rec_ids],
        "inputs": _input_records(info.data_dir, rec_ids),
        "lambda": float(est.lambda_),
        "lambda_se": None if not np.isfinite(est.lambda_se_) else float(est.lambda_se_),
        "lambda_se_robust": None if not np.isfinite(lam_se_robust) else float(lam_se_robust),
        "lambda_given": lam is not None,
        "n_vehicles": int(n),
        "n_identifiable": int(ident.sum()),
        "n_converged": int(table["converged"].sum()),
        "n_decisions": int(features.n_decisions),
        "beta_mean": float(np.mean(beta_id)) if len(beta_id) else None,
        "beta_std": float(np.std(beta_id)) if len(beta_id) else None,
        "log_likelihood": float(est.log_likelihood_),
        "irl": {"features": dict(features.settings), "estimator": est.settings()},
        "seconds": {
            "read": round(t_read - t_start, 3),
            "features": round(t_feat - t_read, 3),
            "estimate": round(t_est - t_feat, 3),
        },
    }
    return table, provenance
