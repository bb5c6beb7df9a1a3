"""The boundary type between IRL feature extraction and the β estimator.

A *decision* is one point along a vehicle's track where the driver picks one of a finite
set of candidate speed profiles over a horizon. Decisions of all vehicles are stored flat
(ragged per vehicle): row ``d`` belongs to vehicle ``vehicle[d]``. Candidate 0 of every
decision is the chosen (observed) one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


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
    """

    r1: np.ndarray
    r2: np.ndarray
    valid: np.ndarray
    vehicle: np.ndarray
    recording_id: np.ndarray
    track_id: np.ndarray
    vehicle_class: np.ndarray
    settings: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n_dec, n_cand = np.shape(self.r1)
        if np.shape(self.r2) != (n_dec, n_cand) or np.shape(self.valid) != (n_dec, n_cand):
            raise ValueError("r1, r2 and valid must share the shape (n_decisions, n_candidates)")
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
#: Parquet key-value metadata key holding the dataset root the table was extracted from.
BETA_TABLE_ROOT_KEY = "isgmt.root"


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

