"""The behaviour model: the one definition of the social reward ``r = r1 + β·r2``.

SPEC §3. Per time step of :data:`DT` = 0.1 s, for road user ``i`` with aggressiveness
``β_i`` and interaction partner ``o``::

    r1_i = c_v · v_i / v_ref + c_exit · 1[i exits] − c_col · 1[i collides]
    r2_i = c_v · v_o / v_ref − c_col · 1[i collides]
    r_i  = r1_i + β_i · r2_i

β < 0 is aggressive (rewarded when the partner is slow), β = 0 selfish, β > 0
cooperative. The IRL features, the synthetic drivers and the simulator's social rewards
all call this module. Every function is elementwise over arrays (numpy or torch: only
arithmetic operators are used), so it batches over worlds, vehicles, candidates and time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

#: Decision / reward time step [s]. Recordings (25 Hz) are resampled to this rate.
DT: float = 0.1
#: Speed-term coefficient (authors' code).
C_V: float = 0.05
#: Reward for leaving the scene through one's exit.
C_EXIT: float = 3.0
#: Collision cost, shared by r1 and r2.
C_COL: float = 3.0
#: Support of β.
BETA_MIN: float = -1.0
BETA_MAX: float = 3.0
#: Guiding set B̄ = {−1, −0.5, …, 3} (9 values).
GUIDING_BETAS: tuple[float, ...] = tuple(float(b) for b in np.arange(-1.0, 3.0 + 1e-9, 0.5))
#: KL anchoring radius d of the meta-policy regulariser.
KL_RADIUS: float = 0.5


@dataclass(frozen=True)
class RewardParams:
    """Coefficients of the behaviour model (defaults from the authors' code).

    Attributes
    ----------
    v_ref : float
        Reference speed [m/s]: the scenario's top desired speed.
    c_v, c_exit, c_col : float
        Speed, exit and collision coefficients (dimensionless reward units).
    """

    v_ref: float
    c_v: float = C_V
    c_exit: float = C_EXIT
    c_col: float = C_COL

    def __post_init__(self) -> None:
        if not self.v_ref > 0:
            raise ValueError(f"v_ref must be > 0 m/s, got {self.v_ref}")


def r1(speed: Any, exited: Any, collided: Any, params: RewardParams) -> Any:
    """Primary reward per step: own progress, exit bonus, collision cost.

    Parameters
    ----------
    speed : array-like
        Own speed v_i [m/s], any shape.
    exited : array-like of bool
        True at the step where the road user leaves the scene through its exit.
    collided : array-like of bool
        True at the step where the road user collides.
    params : RewardParams

    Returns
    -------
    array of the broadcast shape, float
    """
    return (
        params.c_v * speed / params.v_ref
        + params.c_exit * (exited * 1.0)
        - params.c_col * (collided * 1.0)
    )


def r2(partner_speed: Any, collided: Any, params: RewardParams) -> Any:
    """Secondary (social) reward per step: the partner's progress and the shared collision cost.

    Parameters
    ----------
    partner_speed : array-like
        Speed of the interaction partner v_o [m/s] (the mean over several partners; 0 and
        masked out by the caller when there is none).
    collided : array-like of bool
        True at the step where the road user collides.
    params : RewardParams
    """
    return params.c_v * partner_speed / params.v_ref - params.c_col * (collided * 1.0)


def reward(r1_value: Any, r2_value: Any, beta: Any) -> Any:
    """Total reward ``r1 + β·r2`` (elementwise, broadcasting β over steps/candidates)."""
    return r1_value + beta * r2_value


def step_reward(
    speed: Any,
    partner_speed: Any,
    exited: Any,
    collided: Any,
    beta: Any,
    params: RewardParams,
) -> Any:
    """Convenience: ``r1 + β·r2`` from the raw per-step quantities (same units as above)."""
    return reward(r1(speed, exited, collided, params), r2(partner_speed, collided, params), beta)
