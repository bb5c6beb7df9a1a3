"""isgmt_train: batched simulator, social meta-policy, ego training (GEP/GIS/NEP/CEIS)
and cross-entropy importance-sampling evaluation.

``import isgmt_train`` registers the gymnasium environments ``isgmt/TIntersection-v0``
and ``isgmt/Roundabout-v0``.
"""

from isgmt_data import __version__  # one distribution, one version
from isgmt_train.sim import registration as _registration  # noqa: F401  (gymnasium ids)

__all__ = ["__version__"]
