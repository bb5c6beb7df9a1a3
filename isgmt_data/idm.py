"""The Intelligent Driver Model (Treiber, Hennecke & Helbing 2000): the one car-following law.

Every longitudinal reaction in isgmt is this formula: the simulator's vehicles
(``isgmt_train.sim``, whose compiled kernel is held equal to :func:`idm_acceleration` by a
parity test), the leader term of the IRL's candidate profiles and the partners' braking
toward a conflict point (``isgmt_data.irl``), which the synthetic drivers share. Where the
users differ, they differ by a named parameter of this function, not by a second formula.

Parameter names are the same everywhere (the configs prefix them with ``idm_``):

======================  ==========================================  =====
``accel``               maximum acceleration ``a``                  m/s²
``decel``               comfortable deceleration ``b``              m/s²
``s0``                  jam gap                                     m
``time_headway``        desired time headway ``T``                  s
``delta``               acceleration exponent                       --
======================  ==========================================  =====
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Gaps are floored at this [m] before dividing (a touching leader gives a large but
#: finite braking demand).
GAP_FLOOR = 0.1


def desired_gap(v: Any, v_lead: Any, *, decel: float, accel: float, s0: Any, time_headway: Any) -> Any:
    """IDM desired gap ``s* = s0 + max(0, v·T + v·Δv / (2·sqrt(a·b)))`` [m].

    Parameters
    ----------
    v, v_lead : array-like
        Own and leader speed [m/s] (``Δv = v − v_lead``, closing speed).
    decel, accel : float
        Comfortable deceleration and maximum acceleration [m/s²].
    s0 : array-like
        Jam gap [m].
    time_headway : array-like
        Desired time headway [s].
    """
    v = np.asarray(v, dtype=np.float64)
    dv = v - v_lead
    return s0 + np.maximum(v * time_headway + v * dv / (2.0 * np.sqrt(accel * decel)), 0.0)


def idm_acceleration(
    v: Any,
    v_des: Any,
    gap: Any,
    v_lead: Any,
    *,
    accel: Any,
    decel: Any,
    s0: Any,
    time_headway: Any,
    delta: float = 4.0,
    free_accel: Any = None,
    interaction_weight: Any = 1.0,
    stop_time: float = 0.5,
) -> np.ndarray:
    """IDM acceleration [m/s²], elementwise over broadcastable arrays.

    ``free_accel · min(1 − (v/v_des)^δ, 1) − accel · w · (s*/max(gap, GAP_FLOOR))²``

    Parameters
    ----------
    v, v_des : array-like
        Own speed and desired speed [m/s]. ``v_des = inf`` gives the interaction term
        alone (free term 1: the candidates' leader law, whose free part is the
        candidate's own acceleration). A desired speed of 0 or less brakes toward
        standstill at ``−v / stop_time``.
    gap : array-like
        Bumper-to-bumper gap to the leader or obstacle [m]; ``inf`` (or a very large
        value) when free.
    v_lead : array-like
        Leader speed [m/s] (0 for a standing obstacle such as a claimed conflict point).
    accel, decel, s0, time_headway, delta
        The IDM parameters (table in the module docstring).
    free_accel : array-like, optional
        Coefficient of the free term [m/s²] when it differs from ``accel`` (the
        partners' free driving uses the candidates' acceleration so that two waiting
        drivers agree on who arrives first); default ``accel``.
    interaction_weight : array-like
        Factor ``w`` in [0, 1] on the interaction term (a partner's braking for a
        conflict point that is claimed only to a degree; 0 drops it).
    stop_time : float
        Time constant of the stop law for ``v_des <= 0`` [s].

    Returns
    -------
    ndarray of the broadcast shape
    """
    v = np.asarray(v, dtype=np.float64)
    v_des = np.asarray(v_des, dtype=np.float64)
    # The two common special cases skip work whose result is known exactly (the
    # candidates' leader law: v_des = inf, free term 1; free driving: no interaction),
    # so the result is the same to the bit as the general path.
    if v_des.ndim == 0 and np.isposinf(v_des):
        free = 1.0
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = v / np.maximum(v_des, 1e-3)
        if delta == 2.0:
            ratio = ratio * ratio
        elif delta == 4.0:
            ratio = (ratio * ratio) * (ratio * ratio)
        else:
            ratio = ratio**delta
        free = np.minimum(1.0 - ratio, 1.0)
        stopping = v_des <= 0.0
        if stopping.any():
            free = np.where(stopping, -v / stop_time, free)
    if np.ndim(interaction_weight) == 0 and interaction_weight == 0.0:
        braking = 0.0
    else:
        q = desired_gap(v, v_lead, decel=decel, accel=accel, s0=s0, time_headway=time_headway)
        q = q / np.maximum(gap, GAP_FLOOR)
        braking = interaction_weight * (q * q)
    acc = accel * (free - braking) if free_accel is None else free_accel * free - accel * braking
    if np.ndim(acc) < v.ndim:  # both special cases at once leave a scalar
        acc = np.full(v.shape, acc)
    return acc


__all__ = ["GAP_FLOOR", "desired_gap", "idm_acceleration"]
