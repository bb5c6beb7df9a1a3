"""Per-vehicle aggressiveness β by maximum-entropy IRL (SPEC §3).

- :class:`DecisionFeatures` — candidate rewards of every decision (the boundary type).
- :func:`build_features` — from recordings to :class:`DecisionFeatures` (features module).
- :class:`MaxEntBetaEstimator` — λ̂ by pooled maximum likelihood and β̂ of all vehicles
  at once (batched safeguarded Newton).
- :func:`extract_betas` — the whole pipeline: discovery → reader → selection → features
  → estimator, giving the betas table (SPEC §5).
"""

from __future__ import annotations

import importlib.util

from isgmt_data.irl.estimator import MaxEntBetaEstimator, sample_decision_features
from isgmt_data.irl.types import DecisionFeatures

__all__ = ["DecisionFeatures", "MaxEntBetaEstimator", "sample_decision_features"]

# The features and the pipeline modules are written in parallel; export them once present.
if importlib.util.find_spec("isgmt_data.irl.features") is not None:
    from isgmt_data.irl.features import build_features, select_vehicles  # noqa: F401

    __all__ += ["build_features", "select_vehicles"]
if importlib.util.find_spec("isgmt_data.irl.pipeline") is not None:
    from isgmt_data.irl.pipeline import extract_betas, write_betas  # noqa: F401

    __all__ += ["extract_betas", "write_betas"]
