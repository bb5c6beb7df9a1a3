"""Synthetic data: levelX recordings whose drivers have known aggressiveness β, and test data.

- :func:`generate_dataset` (:mod:`~isgmt_data.synth.dataset`) writes a dataset folder in
  the published layout plus the ground truth in ``ROOT/groundtruth/``. The drivers are
  Boltzmann-rational in the IRL's own decision model (:mod:`isgmt_data.synth.traffic`),
  so comparing the IRL's β̂ with the truth is a fair test of the estimator. Their β's are
  drawn from **stand-in densities, not the real data** (:mod:`isgmt_data.synth.standins`).
- :func:`sample_root` (:mod:`~isgmt_data.synth.sample`) — the embedded sample dataset
  ``extract`` uses without ``--root``, generated once into the user cache.
- :func:`sample_decision_features` (:mod:`~isgmt_data.synth.decisions`) — decision
  features drawn from the IRL's choice model, for the estimator's tests and benchmarks.
- :class:`RightOfWayConfig` (:mod:`~isgmt_data.synth.right_of_way`) — stop lines from the
  scene's right of way (plus the contact zones of :mod:`~isgmt_data.synth.contact_zones`,
  where boxes touch although the lanes never meet), the deadlock breaker and the
  no-overlap hold (off by default until the must-show runs pass).
- :class:`MeasurementConfig` (:mod:`~isgmt_data.synth.measurement`) — position noise, RTS
  smoothing, start mid-traffic and border cuts (``generate_dataset(measurement=...)``).
- :func:`random_recording` (:mod:`~isgmt_data.synth.random_tracks`) — kinematically
  consistent random tracks of any size (no behaviour), for the ingest tests and benchmarks.
"""

from __future__ import annotations

from isgmt_data.synth.dataset import check_request, dataset_root, generate_dataset
from isgmt_data.synth.decisions import sample_decision_features
from isgmt_data.synth.measurement import MeasurementConfig
from isgmt_data.synth.random_tracks import random_recording
from isgmt_data.synth.right_of_way import RightOfWayConfig
from isgmt_data.synth.sample import SAMPLE_PARAMS, sample_root
from isgmt_data.synth.traffic import DEFAULT_LAMBDA

__all__ = [
    "DEFAULT_LAMBDA",
    "MeasurementConfig",
    "RightOfWayConfig",
    "SAMPLE_PARAMS",
    "check_request",
    "dataset_root",
    "generate_dataset",
    "random_recording",
    "sample_decision_features",
    "sample_root",
]
