"""Per-vehicle aggressiveness β by maximum-entropy IRL (SPEC §3).

- :class:`DecisionFeatures` — candidate rewards of every decision (the boundary type).
- :func:`build_features` — from recordings to :class:`DecisionFeatures` (features module).
- :class:`MaxEntBetaEstimator` — λ̂ by pooled maximum likelihood and β̂ of all vehicles
  at once (batched safeguarded Newton).
- :func:`extract_betas` — the whole pipeline: discovery → reader → selection → features
  → estimator, giving the betas table (SPEC §5).
"""

from __future__ import annotations

from isgmt_data.irl.estimator import MaxEntBetaEstimator, sample_decision_features
from isgmt_data.irl.features import build_features, select_vehicles
from isgmt_data.irl.pipeline import extract_betas, read_betas_metadata, write_betas
from isgmt_data.irl.types import DecisionFeatures

__all__ = [
    "DecisionFeatures",
    "MaxEntBetaEstimator",
    "build_features",
    "extract_betas",
    "read_betas_metadata",
    "sample_decision_features",
    "select_vehicles",
    "write_betas",
]
