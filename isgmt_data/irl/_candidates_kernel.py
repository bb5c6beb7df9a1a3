"""Compiled loops of :func:`~isgmt_data.irl.candidates.candidate_profiles` and
:func:`~isgmt_data.irl.candidates.distinct_prefixes`.

Kept apart so that importing the IRL (every CLI start) does not import numba; the kernels
are compiled on first use and cached on disk (``cache=True``). Their arithmetic and its
order are those of the NumPy versions they replaced, the IDM leader term included
(:func:`isgmt_data.idm.idm_acceleration` with ``v_des = inf``): the synthetic drivers and
the IRL call them, and ``tests/irl/test_candidate_kernel.py`` holds the two equal on
random states.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from isgmt_data.idm import GAP_FLOOR


@njit(inline="always")
def _nan_min(a: float, b: float) -> float:
    # np.minimum: NaN if either is NaN
    if a != a or b != b:
        return np.nan
    return a if a <= b else b


@njit(inline="always")
def _nan_max(a: float, b: float) -> float:
    # np.maximum: NaN if either is NaN
    if a != a or b != b:
        return np.nan
    return a if a >= b else b


@njit(cache=True, nogil=True, error_model="numpy")
def profiles_kernel(
    v0, vmax, gap0, u_lead, accel_law, levels, target, relax, dt, a_dec, a_acc, b_max,
    idm_accel, idm_decel, idm_s0, idm_headway, horizon,
):  # pragma: no cover - compiled; its parity test runs it
    """Speeds and distances of every candidate of every decision, ``(n, K, H + 1)`` each.

    ``accel_law``: the candidates' law is the acceleration ``levels[k]`` (capped so as not
    to exceed ``vmax``); else it approaches ``target[i, k]`` at ``(target − v) / relax``
    clipped to ``[−a_dec, a_acc]``. A finite ``gap0[i]`` adds the IDM leader term (the
    smaller acceleration wins); every step is floored at ``−b_max`` and speeds at 0.
    """
    n = v0.shape[0]
    K = levels.shape[0] if accel_law else target.shape[1]
    H = horizon
    v = np.empty((n, K, H + 1))
    ds = np.empty((n, K, H + 1))
    two_sqrt_ab = 2.0 * np.sqrt(idm_accel * idm_decel)
    for i in range(n):
        leader = math.isfinite(gap0[i])
        for k in range(K):
            vi = v0[i]
            si = 0.0
            v[i, k, 0] = vi
            ds[i, k, 0] = 0.0
            for step in range(1, H + 1):
                if accel_law:
                    lev = levels[k]
                    if lev > 0:
                        a = _nan_min(lev, _nan_max(vmax[i] - vi, 0.0) / dt)
                    else:
                        a = lev
                else:
                    a = _nan_min(_nan_max((target[i, k] - vi) / relax, -a_dec), a_acc)
                if leader:
                    gap = gap0[i] + u_lead[i] * (step - 1) * dt - si
                    dv = vi - u_lead[i]
                    q = idm_s0 + _nan_max(vi * idm_headway + vi * dv / two_sqrt_ab, 0.0)
                    q = q / _nan_max(gap, GAP_FLOOR)
                    a_int = idm_accel * (1.0 - 1.0 * (q * q))
                    a = _nan_min(a, a_int)
                a = _nan_max(a, -b_max)
                v_new = _nan_max(vi + a * dt, 0.0)
                si = si + 0.5 * (vi + v_new) * dt
                vi = v_new
                v[i, k, step] = vi
                ds[i, k, step] = si
    return v, ds


@njit(cache=True, nogil=True, error_model="numpy")
def distinct_kernel(v_end, d_end, tol):  # pragma: no cover - compiled; its parity test runs it
    """``ok[i, k]``: candidate ``k`` differs by ``tol`` or more from every lower-numbered one.

    ``v_end``, ``d_end`` (n, K): speed and distance / duration at the end of the committed
    stretch [m/s]; the difference of two candidates is the larger of the two.
    """
    n, K = v_end.shape
    ok = np.ones((n, K), dtype=np.bool_)
    for i in range(n):
        for k in range(1, K):
            for j in range(k):
                diff = _nan_max(abs(v_end[i, j] - v_end[i, k]), abs(d_end[i, j] - d_end[i, k]))
                if diff < tol:
                    ok[i, k] = False
                    break
    return ok
