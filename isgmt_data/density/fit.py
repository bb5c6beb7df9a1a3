"""From ``betas.parquet`` tables to a fitted density: reading, filtering, splitting, fitting.

The library side of ``isgmt-data fit-kde`` (the command only parses arguments and prints).
Input: one or more β tables with the SPEC §5 columns (``dataset, location, recordingId,
trackId, class, beta, beta_se, n_decisions, identifiable, converged``), pooled.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from isgmt_data.density.kde import GaussianKDE, se_weights
from isgmt_data.errors import InputError, MissingInputError
from isgmt_data.irl.types import (
    BETA_TABLE_METADATA_PREFIX,
    BETA_TABLE_ROOT_KEY,
    BETA_TABLE_VOLATILE_KEYS,
    CURVE_GRID,
    INITIAL_FRAME_COLUMN,
    read_betas_file,
    read_curves,
)
from isgmt_data.provenance import file_sha256

__all__ = [
    "Selection",
    "build_provenance",
    "find_truth",
    "FIT_METHODS",
    "fit_betas",
    "fit_deconvolved",
    "load_truth",
    "posterior_table",
    "read_betas",
    "select_betas",
    "SPLIT_PARTS",
    "split_by_recording",
    "split_into_parts",
]


def read_betas(paths: list[str | os.PathLike[str]]) -> tuple[pd.DataFrame, list[dict[str, Any]]]:
    """Read and pool β tables.

    Parameters
    ----------
    paths : list of path-like
        ``betas.parquet`` files (at least one), each read by
        :func:`isgmt_data.irl.types.read_betas_file`.

    Returns
    -------
    table : pandas.DataFrame
        All rows of all files, with the SPEC §5 columns
        (:data:`~isgmt_data.irl.types.BETA_TABLE_COLUMNS`, plus any others) and a
        column ``source`` (index of the file in ``paths``).
    inputs : list of dict
        Per file: ``name``, ``path`` (resolved; kde.pkl keeps only the name), ``sha256`` of its bytes, ``rows``, ``metadata`` (its parquet
        key-value metadata, JSON-decoded where possible).

    Raises
    ------
    MissingInputError
        A file does not exist.
    InputError
        A file is not parquet, or lacks columns or has columns of another type (the
        message names them and the file).
    """
    if not paths:
        raise InputError("no β table given; pass betas.parquet (written by 'isgmt-data extract')")
    frames, inputs = [], []
    for i, p in enumerate(paths):
        path = Path(p)
        df, metadata = read_betas_file(path)
        df["source"] = i
        frames.append(df)
        inputs.append(
            {
                "name": path.name,
                "path": os.fspath(path.resolve()),  # for find_truth; not stored in kde.pkl
                "sha256": file_sha256(path),
                "rows": int(len(df)),
                "metadata": metadata,
            }
        )
    return pd.concat(frames, ignore_index=True), inputs


#: Fewest β a density is fitted to (a bandwidth rule needs a spread).
MIN_FIT_SAMPLES = 2


@dataclass
class Selection:
    """Rows kept for the fit and why the others were left out.

    Attributes
    ----------
    table : pandas.DataFrame
        The kept rows.
    n_rows : int
        Rows read.
    left_out : dict[str, int]
        Counts by reason, in the order the filters apply: ``nan_beta``,
        ``not_identifiable``, ``not_converged``, ``outside_support``.
    """

    table: pd.DataFrame
    n_rows: int
    left_out: dict[str, int] = field(default_factory=dict)

    @property
    def n_used(self) -> int:
        return int(len(self.table))

    @property
    def n_left_out(self) -> int:
        return int(sum(self.left_out.values()))


def _as_bool(col: pd.Series, name: str) -> np.ndarray:
    try:
        return col.fillna(False).astype(bool).to_numpy()
    except (TypeError, ValueError):
        raise InputError(f"column {name} must be boolean (true/false)") from None


def select_betas(
    table: pd.DataFrame, keep_all: bool = False, support: tuple[float, float] | None = None
) -> Selection:
    """Drop rows that should not enter the density, counting each reason.

    Parameters
    ----------
    table : pandas.DataFrame
        Pooled β table (see :func:`read_betas`).
    keep_all : bool, default=False
        Keep non-identifiable and non-converged rows (NaN β are always dropped).
    support : (float, float), optional
        Rows with β outside ``[lo, hi]`` are dropped (the density is 0 there).

    Returns
    -------
    Selection

    Raises
    ------
    InputError
        No row is left (empty table, all NaN, or all filtered): the message gives the counts.
    """
    beta = pd.to_numeric(table["beta"], errors="coerce").to_numpy(dtype=np.float64)
    keep = np.isfinite(beta)
    left: dict[str, int] = {"nan_beta": int((~keep).sum())}
    if not keep_all:
        for col, reason in (("identifiable", "not_identifiable"), ("converged", "not_converged")):
            ok = _as_bool(table[col], col)
            left[reason] = int((keep & ~ok).sum())
            keep &= ok
    if support is not None:
        lo, hi = support
        inside = (beta >= lo) & (beta <= hi)
        left["outside_support"] = int((keep & ~inside).sum())
        keep &= inside
    sel = Selection(
        table=table.loc[keep].reset_index(drop=True), n_rows=int(len(table)), left_out=left
    )
    if sel.n_used < MIN_FIT_SAMPLES:
        if sel.n_rows == 0:
            raise InputError(
                "the β table is empty (0 rows); nothing to fit; extract from longer or more "
                "recordings (isgmt-data extract --recordings …)"
            )
        reasons = ", ".join(f"{k.replace('_', ' ')}: {v}" for k, v in left.items() if v)
        hint = "" if keep_all else "; --keep-all keeps non-identifiable / non-converged rows"
        raise InputError(
            f"only {sel.n_used} usable β among {sel.n_rows} rows ({reasons}); a density needs at "
            f"least {MIN_FIT_SAMPLES}: extract from longer or more recordings (isgmt-data extract "
            f"--recordings …; for synthetic data, synth --duration / --recordings){hint}"
        )
    return sel


def _recording_keys(table: pd.DataFrame) -> pd.Series:
    """One label per recording, unique across pooled datasets/locations."""
    return (
        table["dataset"].astype(str)
        + "/"
        + table["location"].astype(str)
        + "/"
        + table["recordingId"].astype(str)
    )


def split_by_recording(
    table: pd.DataFrame,
    holdout_recordings: list[int] | None = None,
    holdout_fraction: float | None = None,
    seed: int = 0,
) -> tuple[pd.DataFrame, pd.DataFrame, dict[str, Any]]:
    """Split the rows into training and test sets by whole recordings.

    Parameters
    ----------
    table : pandas.DataFrame
        Selected β rows.
    holdout_recordings : list of int, optional
        Recording ids that form the test set (in every pooled dataset/location).
    holdout_fraction : float in (0, 1), optional
        Fraction of the recordings (rounded, at least 1, at most all but one) drawn for
        the test set with ``numpy.random.default_rng(seed)``.
    seed : int, default=0

    Returns
    -------
    train, test : pandas.DataFrame
    info : dict
        ``train_recordings``, ``test_recordings`` (lists of "dataset/location/id"), and
        the arguments.
    """
    if (holdout_recordings is None) == (holdout_fraction is None):
        raise InputError("give exactly one of --holdout-recordings and --holdout-fraction")
    keys = _recording_keys(table)
    all_keys = sorted(keys.unique())
    if len(all_keys) < 2:
        raise InputError(
            f"a split by recording needs at least 2 recordings, the input has {len(all_keys)}"
        )
    rec_ids = pd.to_numeric(table["recordingId"], errors="coerce")
    if holdout_recordings is not None:
        wanted = {int(r) for r in holdout_recordings}
        present = {int(r) for r in rec_ids.dropna().unique()}
        unknown = sorted(wanted - present)
        if unknown:
            raise InputError(
                f"--holdout-recordings {','.join(map(str, unknown))} not in the input; "
                f"recordings present: {','.join(map(str, sorted(present)))}"
            )
        test_mask = rec_ids.isin(wanted).to_numpy()
    else:
        frac = float(holdout_fraction)  # type: ignore[arg-type]
        if not 0.0 < frac < 1.0:
            raise InputError(f"--holdout-fraction must lie in (0, 1), got {holdout_fraction}")
        n_test = min(max(1, round(frac * len(all_keys))), len(all_keys) - 1)
        rng = np.random.default_rng(seed)
        chosen = set(rng.choice(np.array(all_keys, dtype=object), size=n_test, replace=False))
        test_mask = keys.isin(chosen).to_numpy()
    train, test = table.loc[~test_mask], table.loc[test_mask]
    if len(train) == 0 or len(test) == 0:
        raise InputError("the split leaves no usable β on one side; choose other recordings")
    info = {
        "by": "recording",
        "holdout_recordings": None
        if holdout_recordings is None
        else sorted(int(r) for r in holdout_recordings),
        "holdout_fraction": holdout_fraction,
        "seed": seed,
        "train_recordings": sorted(keys[~test_mask].unique().tolist()),
        "test_recordings": sorted(keys[test_mask].unique().tolist()),
    }
    return train.reset_index(drop=True), test.reset_index(drop=True), info


#: Parts of the paper's data split, in the order ``--split`` names them.
SPLIT_PARTS: tuple[str, ...] = ("train", "eval", "test")


def split_into_parts(
    table: pd.DataFrame,
    parts: list[str],
    fractions: list[float] | None = None,
    seed: int = 0,
    by: str = "recording",
) -> tuple[dict[str, pd.DataFrame], dict[str, Any]]:
    """Split the rows into disjoint parts (the paper's train/eval/test).

    ``by="recording"`` (the paper's split): the recordings are shuffled with
    ``numpy.random.default_rng(seed)`` and dealt out in the order of ``parts``: part i
    gets ``fractions[i]`` of the recordings (largest remainder rounding; a part rounded to
    none takes one from the largest part), so no recording is in two parts.

    ``by="time"``, for a site with fewer recordings than parts (rounD's Thiergarten has
    one): every recording's span of track start frames is cut into one contiguous block
    per part, ``fractions[i]`` of the span each, the blocks in an order of the parts drawn
    with ``default_rng(seed)``; a vehicle belongs to the block its track starts in. Blocks
    rather than a shuffle of vehicles, because neighbours in time meet each other and
    share the traffic: a random split would put those pairs on both sides.

    Parameters
    ----------
    table : pandas.DataFrame
        Selected β rows.
    parts : list of str
        Distinct names among ``"train"``, ``"eval"``, ``"test"`` (at least 2).
    fractions : list of float, optional
        Share of the recordings per part, positive, normalised here. Default: equal
        shares.
    seed : int, default=0
    by : {"recording", "time"}, default="recording"
        Split by whole recordings, or into time blocks within each recording (needs the
        :data:`~isgmt_data.irl.types.INITIAL_FRAME_COLUMN` that ``extract`` writes).

    Returns
    -------
    rows : dict of str to pandas.DataFrame
        The rows of each part.
    info : dict
        ``by``, ``parts``, ``fractions``, ``seed`` and ``<part>_recordings`` (lists of
        "dataset/location/id") for every part; with ``by="time"`` also
        ``<part>_frames``: per recording the ``[first, last)`` start frames of its block.

    Raises
    ------
    InputError
        Unknown or repeated parts, bad fractions, fewer recordings than parts (by
        recording), a table without start frames or a part left empty (by time).
    """
    parts = [str(p).strip().lower() for p in parts]
    unknown = [p for p in parts if p not in SPLIT_PARTS]
    if unknown or len(set(parts)) != len(parts) or len(parts) < 2:
        raise InputError(
            f"--split must name 2 or 3 distinct parts among {','.join(SPLIT_PARTS)}, "
            f"got {','.join(parts)}"
        )
    frac = np.ones(len(parts)) if fractions is None else np.asarray(fractions, dtype=np.float64)
    if frac.shape != (len(parts),) or not np.isfinite(frac).all() or (frac <= 0).any():
        raise InputError(
            f"--split-fractions needs {len(parts)} positive numbers, one per part, got "
            f"{list(fractions or [])}"
        )
    frac = frac / frac.sum()
    by = str(by).strip().lower()
    if by == "time":
        return _split_into_time_blocks(table, parts, frac, seed)
    if by != "recording":
        raise InputError(f"--split-by must be recording or time, got {by!r}")
    keys = _recording_keys(table)
    all_keys = np.array(sorted(keys.unique()), dtype=object)
    n = len(all_keys)
    if n < len(parts):
        raise InputError(
            f"a split into {len(parts)} parts by recording needs at least {len(parts)} "
            f"recordings, the input has {n}; --split-by time splits each recording into "
            "time blocks instead"
        )
    # largest remainder, then a recording for every part from the largest one
    share = frac * n
    counts = np.floor(share).astype(int)
    counts[np.argsort(-(share - counts), kind="stable")[: n - counts.sum()]] += 1
    while (counts == 0).any():  # at most len(parts) - 1 moves
        counts[np.argmax(counts)] -= 1
        counts[np.argmin(counts)] += 1
    order = np.random.default_rng(seed).permutation(all_keys)
    ends = np.cumsum(counts)
    rows: dict[str, pd.DataFrame] = {}
    info: dict[str, Any] = {
        "by": "recording",
        "parts": parts,
        "fractions": [float(f) for f in frac],
        "seed": seed,
    }
    for part, lo, hi in zip(parts, ends - counts, ends, strict=True):
        chosen = sorted(order[lo:hi].tolist())
        rows[part] = table.loc[keys.isin(chosen).to_numpy()].reset_index(drop=True)
        info[f"{part}_recordings"] = chosen
    return rows, info


def _split_into_time_blocks(
    table: pd.DataFrame, parts: list[str], frac: np.ndarray, seed: int
) -> tuple[dict[str, pd.DataFrame], dict[str, Any]]:
    """:func:`split_into_parts` with ``by="time"`` (``frac`` normalised)."""
    if INITIAL_FRAME_COLUMN not in table:
        raise InputError(
            f"--split-by time needs the {INITIAL_FRAME_COLUMN} column of each vehicle, which "
            "this β table lacks (written by an older extract); re-run 'isgmt-data extract'"
        )
    keys = _recording_keys(table).to_numpy()
    start = pd.to_numeric(table[INITIAL_FRAME_COLUMN], errors="coerce").to_numpy(dtype=np.float64)
    if not np.isfinite(start).all():
        raise InputError(f"--split-by time: {INITIAL_FRAME_COLUMN} has missing values; "
                         "re-run 'isgmt-data extract'")
    order = np.random.default_rng(seed).permutation(len(parts))  # which part gets which block
    edges_of = np.concatenate([[0.0], np.cumsum(frac[order])])
    part_of_row = np.empty(len(table), dtype=np.int64)
    frames: dict[str, dict[str, list[int]]] = {p: {} for p in parts}
    for key in sorted(set(keys)):  # one pass per recording, not per vehicle
        rows = keys == key
        lo, hi = float(start[rows].min()), float(start[rows].max()) + 1.0
        cuts = lo + edges_of * (hi - lo)
        block = np.clip(np.searchsorted(cuts, start[rows], side="right") - 1, 0, len(parts) - 1)
        part_of_row[rows] = order[block]
        for b, p_idx in enumerate(order):
            frames[parts[p_idx]][key] = [int(math.ceil(cuts[b])), int(math.ceil(cuts[b + 1]))]
    rows_by_part: dict[str, pd.DataFrame] = {}
    info: dict[str, Any] = {"by": "time", "parts": parts, "fractions": [float(f) for f in frac],
                            "seed": seed}
    for i, part in enumerate(parts):
        mask = part_of_row == i
        if not mask.any():
            raise InputError(f"--split-by time leaves the {part} part without usable β; "
                             "use longer recordings or other --split-fractions")
        rows_by_part[part] = table.loc[mask].reset_index(drop=True)
        info[f"{part}_recordings"] = sorted(set(keys[mask].tolist()))
        info[f"{part}_frames"] = frames[part]
    return rows_by_part, info


def fit_betas(
    table: pd.DataFrame,
    bandwidth: str | float = "scott",
    support: tuple[float, float] | None = None,
    boundary: str = "reflect",
    weights: str = "none",
) -> GaussianKDE:
    """Fit a :class:`GaussianKDE` to the ``beta`` column.

    Parameters
    ----------
    table : pandas.DataFrame
        Selected rows (``beta`` finite and inside ``support``; ``beta_se`` for weights).
    bandwidth, support, boundary
        As :class:`GaussianKDE`.
    weights : {"none", "se"}, default="none"
        ``"se"``: weights ``∝ 1/(se² + h₀²)`` (:func:`se_weights`) with ``h₀`` the
        bandwidth of an unweighted pilot fit; the bandwidth is then chosen again with
        those weights (its rule uses their effective sample size).

    Returns
    -------
    GaussianKDE
        Fitted.
    """
    if weights not in ("none", "se"):
        raise InputError(f"--weights must be 'none' or 'se', got {weights!r}")
    beta = table["beta"].to_numpy(dtype=np.float64)
    kde = GaussianKDE(bandwidth=bandwidth, support=support, boundary=boundary).fit(beta)
    if weights == "se":
        se = pd.to_numeric(table["beta_se"], errors="coerce").to_numpy(dtype=np.float64)
        w = se_weights(se, kde.bandwidth_)
        kde = GaussianKDE(bandwidth=bandwidth, support=support, boundary=boundary).fit(
            beta, sample_weight=w
        )
    return kde


#: ``fit-kde --method``: ``deconvolve`` (the population density from every vehicle's
#: likelihood curve), ``kde`` (KDE of the identifiable, converged β̂), ``paper`` (KDE of
#: every finite β̂, the paper's choice).
FIT_METHODS: tuple[str, ...] = ("deconvolve", "kde", "paper")


def fit_deconvolved(
    table: pd.DataFrame,
    support: tuple[float, float] | None = (-1.0, 3.0),
    n_bootstrap: int = 200,
    seed: int = 0,
    where: str = "the β table",
) -> Any:
    """The population density from every row's likelihood curve (empirical Bayes).

    Parameters
    ----------
    table : pandas.DataFrame
        β rows with the ``loglik_curve`` column (all vehicles, identifiable or not).
    support : (float, float)
        Support of β (finite).
    n_bootstrap : int
        Bootstrap replicates over recordings and vehicles within them (0: no band).
    seed : int
        Seed of the folds (one recording: random vehicle folds) and the bootstrap.
    where : str
        Names the input in error messages.

    Returns
    -------
    isgmt_data.density.deconvolve.DeconvolvedDensity
        Fitted; ``kde_`` is the density to save, ``uncertainty_`` its band.

    Raises
    ------
    InputError
        No curves in the table (re-run extract), no finite support, no rows.
    """
    from isgmt_data.density.deconvolve import DeconvolvedDensity

    if support is None:
        raise InputError("--method deconvolve needs a finite --support (e.g. -1,3)")
    if len(table) == 0:
        raise InputError(f"{where} has no rows; nothing to fit")
    curves = read_curves(table, where)
    groups = _recording_keys(table).to_numpy()
    return DeconvolvedDensity(
        support=tuple(support), n_bootstrap=int(n_bootstrap), random_state=seed
    ).fit(curves, CURVE_GRID, groups=groups)


def posterior_table(deconvolved: Any, table: pd.DataFrame) -> pd.DataFrame:
    """Each vehicle's posterior mean and 90 % interval of β given the fitted population.

    Parameters
    ----------
    deconvolved : DeconvolvedDensity
        Fitted by :func:`fit_deconvolved`.
    table : pandas.DataFrame
        The rows it was fitted to (with their curves).

    Returns
    -------
    pandas.DataFrame
        ``dataset, location, recordingId, trackId, class, beta, beta_se, identifiable``
        and ``beta_posterior_mean``, ``beta_posterior_q05``, ``beta_posterior_q95`` (β):
        a β per vehicle that is not the noisy MLE (shrunk towards the population where
        the vehicle's data say little).
    """
    mean, lo, hi = deconvolved.posterior(read_curves(table), CURVE_GRID)
    cols = ["dataset", "location", "recordingId", "trackId", "class", "beta", "beta_se", "identifiable"]
    out = table[cols].reset_index(drop=True).copy()
    out["beta_posterior_mean"] = mean
    out["beta_posterior_q05"] = lo
    out["beta_posterior_q95"] = hi
    return out


def _unique(values: pd.Series) -> Any:
    u = sorted({str(v) for v in values.dropna().unique()})
    return u[0] if len(u) == 1 else u


def build_provenance(
    table: pd.DataFrame,
    inputs: list[dict[str, Any]],
    selection: Selection,
    settings: dict[str, Any],
    split: dict[str, Any] | None = None,
    part: str = "all",
) -> dict[str, Any]:
    """Provenance block of the artifact (plain types, JSON-ready).

    Parameters
    ----------
    table : pandas.DataFrame
        Rows used for this density.
    inputs : list of dict
        From :func:`read_betas` (paths, sha256, metadata with λ̂ / IRL settings).
    selection : Selection
        Filter counts (over all rows read, before any split).
    settings : dict
        Fit settings (bandwidth method, support, boundary, weights, keep_all).
    split : dict, optional
        From :func:`split_by_recording` or :func:`split_into_parts`.
    part : {"all", "train", "eval", "test"}
    """
    rec = pd.to_numeric(table["recordingId"], errors="coerce").dropna().astype(int)
    return {
        "dataset": _unique(table["dataset"]),
        "location": _unique(table["location"]),
        "recordings": sorted({int(r) for r in rec}),
        "n_vehicles": int(len(table)),
        "n_rows_read": selection.n_rows,
        "n_left_out": selection.n_left_out,
        "left_out": dict(selection.left_out),
        "classes": {str(k): int(v) for k, v in table["class"].astype(str).value_counts().items()},
        "part": part,
        "split": split,
        "fit": settings,
        "inputs": [_input_provenance(inp) for inp in inputs],
    }


def _input_provenance(inp: dict[str, Any]) -> dict[str, Any]:
    """An input as kde.pkl records it: name, sha256, rows and the data's metadata.

    Host paths (the file's, the dataset root) and timings stay out: the same betas file
    gives the same provenance, so the same content hash, wherever it lies.
    """
    host = {BETA_TABLE_ROOT_KEY, *(BETA_TABLE_METADATA_PREFIX + k for k in BETA_TABLE_VOLATILE_KEYS)}
    return {
        "name": inp.get("name", Path(inp["path"]).name if "path" in inp else None),
        "sha256": inp.get("sha256"),
        "rows": inp.get("rows"),
        "metadata": {k: v for k, v in inp.get("metadata", {}).items() if k not in host},
    }


def load_truth(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a ground-truth ``density.json`` (``{"x": [...], "density": [...], ...}``).

    Raises
    ------
    MissingInputError, InputError
        Missing file; not JSON; ``x``/``density`` missing, of different lengths, not
        increasing or not finite.
    """
    path = Path(path)
    if not path.is_file():
        raise MissingInputError(f"ground-truth density {path} not found")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not a JSON document ({exc})") from None
    if not isinstance(doc, dict) or "x" not in doc or "density" not in doc:
        raise InputError(f"{path}: a ground-truth density needs fields 'x' and 'density'")
    try:
        x = np.asarray(doc["x"], dtype=np.float64)
        p = np.asarray(doc["density"], dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{path}: 'x' and 'density' must be lists of numbers") from None
    if x.ndim != 1 or x.shape != p.shape or x.size < 2:
        raise InputError(f"{path}: 'x' and 'density' must be lists of equal length >= 2")
    if (
        not (np.isfinite(x).all() and np.isfinite(p).all())
        or np.any(np.diff(x) <= 0)
        or np.any(p < 0)
    ):
        raise InputError(f"{path}: 'x' must increase and 'density' be finite and >= 0")
    doc["x"], doc["density"], doc["path"] = x, p, os.fspath(path)
    return doc


def find_truth(inputs: list[dict[str, Any]]) -> Path | None:
    """``<isgmt.root>/groundtruth/density.json`` of the first input that has one, else None."""
    for inp in inputs:
        root = inp.get("metadata", {}).get(BETA_TABLE_ROOT_KEY)
        if isinstance(root, str) and root:
            # relative to the betas file since issue 12; older files hold an absolute path
            base = Path(inp["path"]).parent if "path" in inp else Path(".")
            cand = base / root / "groundtruth" / "density.json"
            if cand.is_file():
                return cand
    return None


def parse_support(text: str | None) -> tuple[float, float] | None:
    """``"lo,hi"`` → (lo, hi); ``"none"`` → None (the real line)."""
    if text is None:
        return None
    if text.strip().lower() in ("none", "inf", "real"):
        return None
    parts = text.split(",")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise InputError(
            f"--support must be LO,HI (β units, e.g. -1,3) or 'none', got {text!r}"
        ) from None
    if math.isnan(lo) or math.isnan(hi) or not lo < hi:
        raise InputError(f"--support needs LO < HI, got {text!r}")
    return lo, hi


def parse_bandwidth(text: str) -> str | float:
    """``scott`` | ``silverman`` | ``cv`` | a positive number (kernel std, β units)."""
    t = text.strip().lower()
    if t in ("scott", "silverman", "cv"):
        return t
    try:
        v = float(t)
    except ValueError:
        raise InputError(
            f"--bandwidth must be scott, silverman, cv or a positive number (β units), got {text!r}"
        ) from None
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"--bandwidth must be > 0 (β units), got {text!r}")
    return v
