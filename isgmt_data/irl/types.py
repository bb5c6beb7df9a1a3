"""The IRL stage's two boundary types: decision features in, the β table (``betas.parquet``) out.

A *decision* is one point along a vehicle's track where the driver picks one of a finite
set of candidate speed profiles over a horizon. Decisions of all vehicles are stored flat
(ragged per vehicle): row ``d`` belongs to vehicle ``vehicle[d]``. Candidate 0 of every
decision is the chosen (observed) one.

The β table (SPEC §5) has one home here: its columns and types
(:data:`BETA_TABLE_COLUMNS`, :data:`BETA_TABLE_EXTRA_COLUMNS`), :func:`write_betas`
(atomic Parquet with the provenance as ``isgmt.*`` key-value metadata),
:func:`read_betas_file` (validated) and the metadata decoding
(:func:`decode_betas_metadata`, :func:`read_betas_metadata`). ``extract`` writes it,
``fit-kde`` reads it.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from isgmt_data.errors import InputError, MissingInputError
from isgmt_data.provenance import json_default

__all__ = [
    "BETAS_COLUMNS",
    "BETA_TABLE_COLUMNS",
    "BETA_TABLE_EXTRA_COLUMNS",
    "BETA_TABLE_METADATA_PREFIX",
    "BETA_TABLE_ROOT_KEY",
    "BETA_TABLE_VOLATILE_KEYS",
    "CURVE_COLUMN",
    "CURVE_GRID",
    "CURVE_GRID_KEY",
    "DecisionFeatures",
    "INITIAL_FRAME_COLUMN",
    "chosen_first",
    "decode_betas_metadata",
    "read_betas_file",
    "read_betas_metadata",
    "read_curves",
    "write_betas",
]


@dataclass(frozen=True)
class DecisionFeatures:
    """Summed rewards of every candidate at every decision point.

    Attributes
    ----------
    r1 : ndarray of shape (n_decisions, n_candidates), float64
        ``R1`` of each candidate, the behaviour model's ``r1`` summed over the horizon.
    r2 : ndarray of shape (n_decisions, n_candidates), float64
        ``R2`` of each candidate (partner's progress, shared collision cost), summed.
    valid : ndarray of shape (n_decisions, n_candidates), bool
        Candidate exists (sets may be smaller than ``n_candidates``). ``valid[:, 0]`` is
        always True: candidate 0 is the chosen (observed) one.
    vehicle : ndarray of shape (n_decisions,), int64
        Index into the per-vehicle arrays below; non-decreasing.
    recording_id, track_id : ndarray of shape (n_vehicles,), int64
        Identity of each vehicle in its recording.
    vehicle_class : ndarray of shape (n_vehicles,), object (str)
        levelX class of each vehicle (``car``, ``truck_bus``, …).
    settings : dict
        Plain-data description of how the candidates were built (horizon [s], number of
        candidates, partner model, …), carried into the artifacts' provenance.
    residual : ndarray of shape (n_decisions, n_candidates, 2), float64, optional
        How far each candidate's committed stretch ends from the observed one: speed at
        the end and mean speed over the stretch, candidate minus observation [m/s]
        (column 0: the nearest candidate, the one taken as chosen). The estimator's
        observation model (``MaxEntBetaEstimator(observation=...)``) reads it to weigh
        every candidate by how well it explains a noisy track; None (features drawn
        from the choice model) means the choice is known exactly.
    """

    r1: np.ndarray
    r2: np.ndarray
    valid: np.ndarray
    vehicle: np.ndarray
    recording_id: np.ndarray
    track_id: np.ndarray
    vehicle_class: np.ndarray
    settings: dict[str, Any] = field(default_factory=dict)
    residual: np.ndarray | None = None

    def __post_init__(self) -> None:
        n_dec, n_cand = np.shape(self.r1)
        if np.shape(self.r2) != (n_dec, n_cand) or np.shape(self.valid) != (n_dec, n_cand):
            raise ValueError("r1, r2 and valid must share the shape (n_decisions, n_candidates)")
        if self.residual is not None and np.shape(self.residual) != (n_dec, n_cand, 2):
            raise ValueError("residual must have shape (n_decisions, n_candidates, 2)")
        if np.shape(self.vehicle) != (n_dec,):
            raise ValueError("vehicle must have shape (n_decisions,)")
        n_veh = len(self.track_id)
        if len(self.recording_id) != n_veh or len(self.vehicle_class) != n_veh:
            raise ValueError("recording_id, track_id and vehicle_class must have one entry per vehicle")
        if n_dec and (self.vehicle.min() < 0 or self.vehicle.max() >= n_veh):
            raise ValueError("vehicle indices must lie in [0, n_vehicles)")
        if n_dec and not np.all(self.valid[:, 0]):
            raise ValueError("candidate 0 (the chosen, observed one) must be valid at every decision")

    @property
    def n_vehicles(self) -> int:
        """Number of vehicles (rows of the per-vehicle arrays)."""
        return len(self.track_id)

    @property
    def n_decisions(self) -> int:
        """Number of decision points over all vehicles."""
        return int(np.shape(self.r1)[0])

    def decisions_per_vehicle(self) -> np.ndarray:
        """Number of decisions of each vehicle, shape (n_vehicles,)."""
        return np.bincount(self.vehicle, minlength=self.n_vehicles)


#: Columns of ``betas.parquet`` required by SPEC §5, in order, with their Arrow type names.
BETA_TABLE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("dataset", "string"),
    ("location", "string"),
    ("recordingId", "int64"),
    ("trackId", "int64"),
    ("class", "string"),
    ("beta", "float64"),
    ("beta_se", "float64"),
    ("n_decisions", "int64"),
    ("identifiable", "bool"),
    ("converged", "bool"),
)
#: Estimator flags written after the required columns: ``finite_root`` False = the
#: likelihood alone has no finite maximiser (β̂ from the prior/bounds); ``at_bound`` = β̂
#: is a bound of the support.
BETA_TABLE_EXTRA_COLUMNS: tuple[tuple[str, str], ...] = (
    ("finite_root", "bool"),
    ("at_bound", "bool"),
)
#: Columns of ``betas.parquet`` in the order :func:`write_betas` writes them.
BETAS_COLUMNS: tuple[str, ...] = tuple(
    name for name, _ in BETA_TABLE_COLUMNS + BETA_TABLE_EXTRA_COLUMNS
)
#: Prefix of the key-value metadata keys that hold the provenance (``isgmt.lambda``, …).
BETA_TABLE_METADATA_PREFIX = "isgmt."
#: Parquet key-value metadata key holding the dataset root the table was extracted from.
BETA_TABLE_ROOT_KEY = BETA_TABLE_METADATA_PREFIX + "root"
#: Provenance keys :func:`write_betas` leaves out of the file: they differ between
#: identical runs (``seconds``: the stages' timings [s]), and the file is byte-identical.
BETA_TABLE_VOLATILE_KEYS: tuple[str, ...] = ("seconds",)


#: β grid of the per-vehicle log-likelihood curves: the support [−1, 3] with a margin of
#: 0.5 on each side, step 0.025 (201 points), so one-sided curves show their slope past
#: the support's ends.
CURVE_GRID: np.ndarray = np.linspace(-1.5, 3.5, 201)
#: Optional column of ``betas.parquet``: each vehicle's data log-likelihood
#: ``ℓ_v(β) − max ℓ_v`` on :data:`CURVE_GRID` at the fitted λ (fixed-size list of
#: float32; all zeros when the vehicle's decisions carry no information on β).
CURVE_COLUMN = "loglik_curve"
#: Optional column of ``betas.parquet``: the frame the vehicle's track starts in (levelX's
#: tracksMeta ``initialFrame``, int64), so one recording can be split into time blocks
#: (``fit-kde --split-by time``) when a site has too few recordings to split by recording.
INITIAL_FRAME_COLUMN = "initialFrame"
#: Metadata key holding the curve grid as ``[lo, hi, n]`` (checked when read).
CURVE_GRID_KEY = BETA_TABLE_METADATA_PREFIX + "curve_grid"


def _curve_grid_spec() -> list[float]:
    return [float(CURVE_GRID[0]), float(CURVE_GRID[-1]), int(CURVE_GRID.size)]


def chosen_first(choice: np.ndarray, *columns: np.ndarray) -> tuple[np.ndarray, ...]:
    """Swap each row's chosen candidate into column 0 (the layout of :class:`DecisionFeatures`).

    Parameters
    ----------
    choice : ndarray of shape (n,), int
        Index of the chosen candidate of each decision.
    *columns : ndarray of shape (n, K)
        Per-candidate arrays (R1, R2, valid, ...), left untouched.

    Returns
    -------
    tuple of ndarray of shape (n, K)
        Copies with columns 0 and ``choice`` exchanged per row. The swap is its own
        inverse: applying it again with the same ``choice`` restores the original order.
    """
    rows = np.arange(len(choice))
    out = []
    for a in columns:
        b = np.array(a, copy=True)
        b[rows, 0], b[rows, choice] = a[rows, choice], a[rows, 0]
        out.append(b)
    return tuple(out)



def _arrow_type(name: str) -> Any:
    import pyarrow as pa

    return {"string": pa.string(), "int64": pa.int64(), "float64": pa.float64(), "bool": pa.bool_()}[name]


def write_betas(table: Any, path: str | os.PathLike[str], provenance: dict[str, Any]) -> Path:
    """Write a β table atomically as Parquet with provenance metadata.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per vehicle with (at least) the :data:`BETAS_COLUMNS`, as returned by
        :func:`~isgmt_data.irl.pipeline.extract_betas`; written in that column order
        with the declared Arrow types.
    path : path-like
        Output file (its folder is created when missing). A failed write leaves the
        previous file, if any, intact.
        An optional :data:`INITIAL_FRAME_COLUMN` is written after them, then an optional
        :data:`CURVE_COLUMN` (one array of :data:`CURVE_GRID`'s length per
        row) is written after them, and the grid as ``isgmt.curve_grid``.
    provenance : dict
        Plain-data provenance; each top-level key ``k`` is stored as ``isgmt.k`` with a
        JSON value (numpy values and paths converted by
        :func:`isgmt_data.provenance.json_default`). The keys of
        :data:`BETA_TABLE_VOLATILE_KEYS` (timings) are left out, and ``root`` is stored
        relative to the file's folder (``isgmt.root``, for finding a synthetic dataset's
        ground truth), so identical runs write identical bytes and no host path.

    Returns
    -------
    Path
        The written file.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from isgmt_data._atomic import atomic_path

    schema = pa.schema(
        [(name, _arrow_type(t)) for name, t in BETA_TABLE_COLUMNS + BETA_TABLE_EXTRA_COLUMNS]
    )
    arrow = pa.Table.from_pandas(table[list(BETAS_COLUMNS)], schema=schema, preserve_index=False)
    if INITIAL_FRAME_COLUMN in table:
        arrow = arrow.append_column(
            pa.field(INITIAL_FRAME_COLUMN, pa.int64()),
            pa.array(np.asarray(table[INITIAL_FRAME_COLUMN], dtype=np.int64)),
        )
    if CURVE_COLUMN in table:
        curves = np.asarray(np.stack(list(table[CURVE_COLUMN])) if len(table) else
                            np.zeros((0, CURVE_GRID.size)), dtype=np.float32)
        if curves.shape != (len(table), CURVE_GRID.size):
            raise ValueError(f"{CURVE_COLUMN} must hold {CURVE_GRID.size} values per row")
        flat = pa.array(curves.reshape(-1), type=pa.float32())
        arrow = arrow.append_column(
            pa.field(CURVE_COLUMN, pa.list_(pa.float32(), CURVE_GRID.size)),
            pa.FixedSizeListArray.from_arrays(flat, CURVE_GRID.size),
        )
    path = Path(path)
    kept = {k: v for k, v in provenance.items() if k not in BETA_TABLE_VOLATILE_KEYS}
    if CURVE_COLUMN in table:
        kept["curve_grid"] = _curve_grid_spec()
    if kept.get("root") is not None:
        kept["root"] = os.path.relpath(Path(kept["root"]).resolve(), path.parent.resolve())
    meta = {
        f"{BETA_TABLE_METADATA_PREFIX}{k}".encode(): json.dumps(v, default=json_default).encode()
        for k, v in kept.items()
    }
    arrow = arrow.replace_schema_metadata({**(arrow.schema.metadata or {}), **meta})
    with atomic_path(path) as tmp:
        pq.write_table(arrow, tmp)
    return path


def decode_betas_metadata(raw: dict[bytes, bytes] | None) -> dict[str, Any]:
    """Key-value metadata of a β table, minus pandas/Arrow internals, JSON-decoded.

    Parameters
    ----------
    raw : dict of bytes to bytes, or None
        ``pyarrow.Schema.metadata`` of the file.

    Returns
    -------
    dict
        Full keys (``isgmt.lambda``, …, and any other the writer added); each value
        JSON-decoded where it is JSON, else the text (files written by other tools).
    """
    out: dict[str, Any] = {}
    for k, v in (raw or {}).items():
        key = k.decode("utf-8", "replace")
        if key == "pandas" or key.startswith("ARROW:"):
            continue
        text = v.decode("utf-8", "replace")
        try:
            out[key] = json.loads(text)
        except ValueError:
            out[key] = text
    return out


def _checked_file(path: str | os.PathLike[str]) -> Path:
    path = Path(path)
    if not path.is_file():
        raise MissingInputError(
            f"β table {path} not found; run 'isgmt-data extract' first or pass the file"
        )
    return path


def read_betas_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``isgmt.*`` provenance of a β table, keys without the prefix, JSON-decoded.

    Parameters
    ----------
    path : path-like
        A ``betas.parquet`` file (only its schema is read).

    Returns
    -------
    dict
        ``lambda``, ``recordings``, ``root``, ``irl``, … as :func:`write_betas` stored them.

    Raises
    ------
    MissingInputError
        The file does not exist.
    InputError
        The file is not Parquet.
    """
    import pyarrow.parquet as pq

    path = _checked_file(path)
    try:
        raw = pq.read_schema(path).metadata
    except Exception as exc:  # noqa: BLE001 — arrow raises several types for bad files
        raise InputError(f"{path}: not a readable parquet β table ({exc})") from None
    n = len(BETA_TABLE_METADATA_PREFIX)
    return {
        k[n:]: v
        for k, v in decode_betas_metadata(raw).items()
        if k.startswith(BETA_TABLE_METADATA_PREFIX)
    }


def _is_kind(arrow_type: Any, declared: str) -> bool:
    """Whether a column's Arrow type holds values of the declared kind.

    Any width of integer passes for ``int64``, integers for ``float64`` too, and any
    string encoding for ``string``; an all-null column (Arrow type ``null``, e.g. an
    empty table written from pandas) passes for every kind.
    """
    import pyarrow as pa

    t = pa.types
    if t.is_null(arrow_type):
        return True
    if t.is_dictionary(arrow_type):
        arrow_type = arrow_type.value_type
    if declared == "string":
        # string_view exists from pyarrow 16 on
        is_view = getattr(t, "is_string_view", lambda _: False)
        return t.is_string(arrow_type) or t.is_large_string(arrow_type) or is_view(arrow_type)
    if declared == "int64":
        return t.is_integer(arrow_type)
    if declared == "float64":
        return t.is_floating(arrow_type) or t.is_integer(arrow_type)
    return t.is_boolean(arrow_type)


def read_betas_file(path: str | os.PathLike[str]) -> tuple[Any, dict[str, Any]]:
    """Read one β table, refusing files without the SPEC §5 columns and types.

    Parameters
    ----------
    path : path-like
        A ``betas.parquet`` file (from :func:`write_betas`, or any Parquet file with the
        :data:`BETA_TABLE_COLUMNS`).

    Returns
    -------
    table : pandas.DataFrame
        Every column of the file (the required ones plus any others), as stored.
    metadata : dict
        :func:`decode_betas_metadata` of the file.

    Raises
    ------
    MissingInputError
        The file does not exist.
    InputError
        Not Parquet; required columns missing (all named with the file) or holding
        values of another kind (the column and its Arrow type named).
    """
    import pyarrow.parquet as pq

    path = _checked_file(path)
    try:
        arrow = pq.read_table(path)
    except Exception as exc:  # noqa: BLE001 — arrow raises several types for bad files
        raise InputError(f"{path}: not a readable parquet β table ({exc})") from None
    required = [name for name, _ in BETA_TABLE_COLUMNS]
    missing = [c for c in required if c not in arrow.column_names]
    if missing:
        raise InputError(
            f"{path}: missing column(s) {', '.join(missing)}; a β table needs "
            f"{', '.join(required)} (as written by 'isgmt-data extract')"
        )
    wrong = [
        f"{name} ({arrow.schema.field(name).type}, needs {declared})"
        for name, declared in BETA_TABLE_COLUMNS
        if not _is_kind(arrow.schema.field(name).type, declared)
    ]
    if wrong:
        raise InputError(
            f"{path}: column(s) of the wrong type: {', '.join(wrong)} "
            "(as written by 'isgmt-data extract')"
        )
    metadata = decode_betas_metadata(arrow.schema.metadata)
    if CURVE_COLUMN in arrow.column_names and metadata.get(CURVE_GRID_KEY) != _curve_grid_spec():
        raise InputError(
            f"{path}: its {CURVE_COLUMN} column is on the grid {metadata.get(CURVE_GRID_KEY)}, "
            f"this isgmt uses {_curve_grid_spec()}; re-run 'isgmt-data extract'"
        )
    return arrow.to_pandas(), metadata


def read_curves(table: Any, where: str = "the β table") -> np.ndarray:
    """The per-vehicle log-likelihood curves of a β table as one array.

    Parameters
    ----------
    table : pandas.DataFrame
        Rows read by :func:`read_betas_file` (possibly filtered or pooled).
    where : str
        Names the input in the error message.

    Returns
    -------
    ndarray of shape (n_rows, len(CURVE_GRID)), float64
        ``ℓ_v(β) − max ℓ_v`` on :data:`CURVE_GRID`.

    Raises
    ------
    InputError
        The table has no :data:`CURVE_COLUMN` (written before the curves existed) or a
        row holds a value of another length.
    """
    if CURVE_COLUMN not in table:
        raise InputError(
            f"{where} has no {CURVE_COLUMN} column (written by an older 'isgmt-data extract'); "
            "re-run extract, or use --method kde"
        )
    if len(table) == 0:
        return np.zeros((0, CURVE_GRID.size))
    try:
        curves = np.stack([np.asarray(v, dtype=np.float64) for v in table[CURVE_COLUMN]])
    except (TypeError, ValueError):
        curves = np.zeros((0,))
    if curves.shape != (len(table), CURVE_GRID.size) or not np.isfinite(curves).all():
        raise InputError(
            f"{where}: {CURVE_COLUMN} must hold {CURVE_GRID.size} finite numbers per row; "
            "re-run 'isgmt-data extract'"
        )
    return curves
