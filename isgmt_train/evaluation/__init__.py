"""Evaluation of any ego policy: batched rollouts, the CE search, IS estimates, reports.

- :mod:`~isgmt_train.evaluation.estimates` — log likelihood ratios (scenario-level and
  per-vehicle), :class:`ISEstimate` of the success / collision / timeout rates with
  standard errors, intervals, ESS, largest-weight share and Pareto-k̂, and
  :func:`summarize_over_seeds`.
- :mod:`~isgmt_train.evaluation.cross_entropy` — :func:`cross_entropy_search`, the
  failure-targeted multilevel CE search of SPEC §4 (Gaussian or mixture family with a
  defensive component; the paper's reward rule as an option),
  :func:`repeat_cross_entropy_search` (many at once, for studies) and
  :func:`make_proposal`, one Gaussian component.
- :mod:`~isgmt_train.evaluation.rollout` — :func:`run_episode_records` /
  :func:`run_episodes`, batched deterministic rollouts of a policy, one world per β;
  :func:`criticality`, the CE score; :func:`episode_runner`, the callable the CE search
  wants.
- :mod:`~isgmt_train.evaluation.conflicts` — :func:`conflict_time`, closeness to a
  collision counting only vehicles whose path conflicts with the ego's (the
  ``conflict-ttc`` collision measure of the criticality, an option).
- :mod:`~isgmt_train.evaluation.toys` — exact toy egos (threshold, logistic, two-sided)
  with known failure probabilities, for the CE study.
- :mod:`~isgmt_train.evaluation.evaluate` — :func:`evaluate_policy`, the SPEC §4
  procedure on a policy file or object.
- :mod:`~isgmt_train.evaluation.report` — :func:`write_report`: ``report.json``,
  ``metrics.csv`` and the figures.
- :mod:`~isgmt_train.evaluation.policy_files` — :func:`save_policy`, :func:`load_policy`
  (``ego.pt`` weights + ``ego.json`` sidecar, never a pickle), :func:`import_sb3` (an SB3
  ``.zip`` made elsewhere, explicitly) and :func:`resolve_social`: the one place policy
  files are written and read.
- :mod:`~isgmt_train.evaluation.seeds` — :func:`subseed`, derived seeds.

Imports the simulator, never a training stage (``ego``, ``social``); torch and SB3 only
when an SB3 policy is read or run. See ``docs/evaluation.md``.
"""

from isgmt_train.evaluation.conflicts import conflict_time
from isgmt_train.evaluation.cross_entropy import (
    EVENTS,
    FAMILIES,
    RULES,
    STOP_REASONS,
    CEResult,
    CEStudy,
    cross_entropy_search,
    make_proposal,
    repeat_cross_entropy_search,
)
from isgmt_train.evaluation.estimates import (
    ESS_FRACTION_LIMIT,
    KHAT_LIMIT,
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
from isgmt_train.evaluation.evaluate import check_budget, evaluate_policy
from isgmt_train.evaluation.policy_files import (
    build_policy,
    import_sb3,
    load_policy,
    policy_network,
    resolve_social,
    save_policy,
    social_record,
)
from isgmt_train.evaluation.report import METRIC_COLUMNS, METRIC_ROWS, write_report
from isgmt_train.evaluation.rollout import (
    COLLISION_MEASURES,
    FAILURE_LEVEL,
    EpisodeRecords,
    criticality,
    episode_runner,
    policy_actor,
    run_episode_records,
    run_episodes,
)
from isgmt_train.evaluation.seeds import subseed

__all__ = [
    "COLLISION_MEASURES",
    "ESS_FRACTION_LIMIT",
    "FAILURE_LEVEL",
    "KHAT_LIMIT",
    "METRIC_ROWS",
    "EpisodeRecords",
    "criticality",
    "run_episode_records",
    "EVENTS",
    "FAMILIES",
    "METRIC_COLUMNS",
    "OUTCOMES",
    "OUTCOME_CODES",
    "RULES",
    "STOP_REASONS",
    "CEResult",
    "CEStudy",
    "ISEstimate",
    "RateEstimate",
    "build_policy",
    "check_budget",
    "conflict_time",
    "cross_entropy_search",
    "effective_sample_size",
    "episode_runner",
    "estimate",
    "evaluate_policy",
    "import_sb3",
    "load_policy",
    "log_weights",
    "log_weights_per_vehicle",
    "make_proposal",
    "max_weight_share",
    "outcome_codes",
    "pareto_khat",
    "policy_network",
    "policy_actor",
    "repeat_cross_entropy_search",
    "resolve_social",
    "social_record",
    "run_episodes",
    "save_policy",
    "self_normalized_mean",
    "subseed",
    "summarize_over_seeds",
    "wilson_interval",
    "write_report",
]
