"""isgmt_train: batched simulator, social meta-policy, ego training (GEP/GIS/NEP/CEIS)
and cross-entropy importance-sampling evaluation.

``import isgmt_train`` registers the gymnasium environments ``isgmt/TIntersection-v0``
and ``isgmt/Roundabout-v0``.
"""

import importlib
import importlib.util

__version__ = "0.1.0"

# Registration needs the simulator; the check keeps the package importable while it grows.
if importlib.util.find_spec("isgmt_train.sim.registration") is not None:
    importlib.import_module("isgmt_train.sim.registration")
