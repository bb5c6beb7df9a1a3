"""Ego policy training (GEP, GIS, NEP, CEIS) on the batched simulator, with SB3 PPO.

- :mod:`~isgmt_train.ego.config` — :class:`EgoTrainConfig`, the hyperparameters of a run.
- :mod:`~isgmt_train.ego.weighting` — :class:`ImportanceWeightedReward`, the SB3 wrapper
  that multiplies each world's ego reward by ``p_nat(β)/p_train(β)`` (eq. 4).
- :mod:`~isgmt_train.ego.train` — :func:`train_ego` (one PPO run, saved as ``.zip`` plus
  JSON sidecar), :func:`load_policy`.
- :mod:`~isgmt_train.ego.ceis` — :func:`train_ceis`, Algorithm 1 of the paper.
- :mod:`~isgmt_train.ego.rollout` — :func:`run_episodes`, batched deterministic rollouts,
  one world per β (what the CE search calls).

torch and SB3 are imported lazily: ``import isgmt_train.ego`` is cheap. See
``docs/training.md``.
"""

from isgmt_train.ego.config import EgoTrainConfig

__all__ = ["EgoTrainConfig", "load_policy", "run_episodes", "train_ceis", "train_ego"]


def __getattr__(name):  # torch / SB3 are heavy: import on first use
    if name in ("train_ego", "load_policy"):
        from isgmt_train.ego import train

        return getattr(train, name)
    if name == "train_ceis":
        from isgmt_train.ego.ceis import train_ceis

        return train_ceis
    if name == "run_episodes":
        from isgmt_train.ego.rollout import run_episodes

        return run_episodes
    raise AttributeError(name)
