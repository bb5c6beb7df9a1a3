"""isgmt_data: from levelX drone recordings to a naturalistic density of driver aggressiveness β.

Stages, in the order data flows:

- :mod:`isgmt_data.ingest`  — read/validate/write inD, rounD, uniD, exiD recordings.
- :mod:`isgmt_data.scenes`  — geometry of the locations (lanes, routes, conflict zones).
- :mod:`isgmt_data.irl`     — per-vehicle β by maximum-entropy IRL.
- :mod:`isgmt_data.synth`   — synthetic recordings with ground-truth β (drivers that
  decide by the IRL's own decision model).
- :mod:`isgmt_data.density` — KDE of β and its versioned artifact.

:mod:`isgmt_data.behaviour` is the single definition of the reward ``r1 + β·r2``,
:mod:`isgmt_data.idm` of the car-following law and :mod:`isgmt_data.shapes` of the road
layout names (location shapes, scene kinds, simulator scenarios); ``docs/architecture.md``
lists the one home of every shared concept.
"""

__version__ = "0.1.0"
