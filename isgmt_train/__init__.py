"""isgmt_train: batched simulator, social meta-policy, ego training (GEP/GIS/NEP/CEIS)
and cross-entropy importance-sampling evaluation.

``import isgmt_train`` registers the gymnasium environments ``isgmt/TIntersection-v0``
and ``isgmt/Roundabout-v0``.
"""

__version__ = "0.1.0"

try:  # registration needs the simulator; keep the package importable while it grows
    from isgmt_train.sim import registration as _registration  # noqa: F401
except ModuleNotFoundError as _exc:  # pragma: no cover
    if _exc.name != "isgmt_train.sim.registration":
        raise
