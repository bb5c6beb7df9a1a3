"""Importance-sampling evaluation of ego policies and the training distributions of β.

- :mod:`~isgmt_train.evaluation.estimates` — log likelihood ratios (scenario-level and
  per-vehicle), :class:`ISEstimate` of the success / collision / timeout rates with
  standard errors, intervals, ESS, largest-weight share and Pareto-k̂, and
  :func:`summarize_over_seeds`.
- :mod:`~isgmt_train.evaluation.cross_entropy` — :func:`cross_entropy_search`, the CE
  proposal search of SPEC §4 with likelihood-ratio-weighted elite updates.
- :mod:`~isgmt_train.evaluation.proposals` — :class:`TrainingDistribution` for GEP, GIS,
  NEP and CEIS (a true mixture of CE proposals, balance-heuristic weights).

Pure array statistics: nothing here imports the simulator. See ``docs/evaluation.md``.
"""

from isgmt_train.evaluation.cross_entropy import CEResult, cross_entropy_search, elite_mean
from isgmt_train.evaluation.estimates import (
    OUTCOME_CODES,
    OUTCOMES,
    ISEstimate,
    RateEstimate,
    effective_sample_size,
    estimate,
    log_weights,
    log_weights_per_vehicle,
    max_weight_share,
    outcome_codes,
    pareto_khat,
    self_normalized_mean,
    summarize_over_seeds,
    wilson_interval,
)
from isgmt_train.evaluation.proposals import (
    SCHEMES,
    TrainingDistribution,
    make_training_distribution,
)

__all__ = [
    "OUTCOMES",
    "OUTCOME_CODES",
    "SCHEMES",
    "CEResult",
    "ISEstimate",
    "RateEstimate",
    "TrainingDistribution",
    "cross_entropy_search",
    "effective_sample_size",
    "elite_mean",
    "estimate",
    "log_weights",
    "log_weights_per_vehicle",
    "make_training_distribution",
    "max_weight_share",
    "outcome_codes",
    "pareto_khat",
    "self_normalized_mean",
    "summarize_over_seeds",
    "wilson_interval",
]
