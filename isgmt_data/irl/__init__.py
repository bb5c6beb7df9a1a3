"""Per-vehicle aggressiveness β by maximum-entropy IRL (SPEC §3).

- :class:`DecisionFeatures` — candidate rewards of every decision (the boundary type).
- :func:`build_features` — from recordings to :class:`DecisionFeatures` (features module).
- :class:`MaxEntBetaEstimator` — λ̂ by pooled maximum likelihood and β̂ of all vehicles
  at once (batched safeguarded Newton).
- :func:`extract_betas` — the whole pipeline: discovery → reader → selection → features
  → estimator, giving the betas table (SPEC §5).
- :func:`write_betas`, :func:`read_betas_file`, :func:`read_betas_metadata` — the
  ``betas.parquet`` file (types module, the table's one home).
"""

from __future__ import annotations

from isgmt_data.irl.estimator import MaxEntBetaEstimator
from isgmt_data.irl.features import build_features, select_vehicles
from isgmt_data.irl.pipeline import extract_betas
from isgmt_data.irl.types import DecisionFeatures, read_betas_file, read_betas_metadata, write_betas

__all__ = [
    "DecisionFeatures",
    "MaxEntBetaEstimator",
    "build_features",
    "extract_betas",
    "read_betas_file",
    "read_betas_metadata",
    "select_vehicles",
    "write_betas",
]
