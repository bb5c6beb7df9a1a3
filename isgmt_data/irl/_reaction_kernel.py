"""Compiled loop nest of :func:`isgmt_data.irl.partners.partner_reaction`.

Kept apart so that importing the IRL (every CLI start) does not import numba; the
kernel is compiled on first use and cached on disk (``cache=True``). Its arithmetic and
its order are those of the NumPy version it replaced (``tests/irl/test_partner_kernel.py``
holds the two equal on random states): the synthetic drivers and the IRL call it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from isgmt_data.idm import GAP_FLOOR


@njit(inline="always")
def _idm_free_term(u: float, u_des: float) -> float:
    # isgmt_data.idm.idm_acceleration's free term with delta = 4 and stop_time = 0.5 s,
    # in the same operation order (the parity test holds the two equal)
    if u_des <= 0.0:
        return -u / 0.5
    r = u / max(u_des, 1e-3)
    r = (r * r) * (r * r)
    return min(1.0 - r, 1.0)


@njit(cache=True, nogil=True, error_model="numpy")
def reaction_kernel(
    ds, v, valid, u_init, d_sub, d_par, dt, accel, decel, s0, headway, free_accel, b_max,
    u_floor, claim_time, claim_margin, claim_soft, clear_dist, collision_dist, collision_soft,
    caution_time, speed, collided,
):  # pragma: no cover - compiled; its parity test runs it
    """:func:`partner_reaction` for every decision, partner and candidate in one pass.

    One loop nest instead of ~60 NumPy passes over ``(n, P, K)`` per step: the
    arithmetic and its order are those of the array version it replaced (the test
    ``tests/irl/test_partner_kernel.py`` holds them equal on random states).
    """
    n, K, H1 = ds.shape
    P = valid.shape[1]
    t_h = (H1 - 1) * dt
    two_sqrt_ab = 2.0 * np.sqrt(accel * decel)
    t_par = np.empty(P)
    u = np.empty(P)
    pos = np.empty(P)
    run = np.empty(P)
    close0 = np.empty(P)
    weight = np.empty(P)
    for i in range(n):
        # the partner's own arrival: free IDM toward max(u0, u_floor), no obstacle
        for p in range(P):
            uf = u_init[i, p]
            uf_des = max(uf, u_floor)
            pf = 0.0
            tp = np.inf
            for step in range(1, H1):
                a = free_accel * _idm_free_term(uf, uf_des) - accel * 0.0
                un = max(uf + a * dt, 0.0)
                pf = pf + 0.5 * (uf + un) * dt
                uf = un
                if np.isinf(tp) and pf >= d_par[i, p]:
                    tp = step * dt
            if np.isinf(tp):
                tp = t_h + (d_par[i, p] - pf) / max(uf, 0.1)
            t_par[p] = tp
        for k in range(K):
            for p in range(P):
                d_s0 = d_sub[i, p]
                d_p0 = d_par[i, p]
                # the subject's arrival at the conflict point under candidate k
                i_hit = -1
                for step in range(H1):
                    if ds[i, k, step] >= d_s0:
                        i_hit = step
                        break
                if i_hit >= 0:
                    if i_hit > 0:
                        d_hi = ds[i, k, i_hit]
                        d_lo = ds[i, k, i_hit - 1]
                        frac = (d_s0 - d_lo) / max(d_hi - d_lo, 1e-9)
                    else:
                        frac = 0.0
                    t_sub = (max(i_hit - 1, 0) + min(max(frac, 0.0), 1.0)) * dt
                else:
                    t_sub = t_h + (d_s0 - ds[i, k, H1 - 1]) / max(v[i, k, H1 - 1], 0.5)
                tp = t_par[p]
                if claim_soft > 0:
                    r_a = min(max((tp - t_sub - claim_margin) / claim_soft + 0.5, 0.0), 1.0)
                    r_b = min(max((t_h + claim_time - t_sub) / claim_soft + 0.5, 0.0), 1.0)
                    cw = r_a * r_b
                else:
                    cw = 1.0 if (t_sub + claim_margin <= tp) and (t_sub < t_h + claim_time) else 0.0
                open_point = (d_s0 > -clear_dist) and (d_p0 > 0.0)
                cw = cw * (1.0 if open_point else 0.0)
                if caution_time > 0:
                    lag = max(t_sub - tp, 0.0)
                    cautious = (u_init[i, p] >= u_floor) and open_point
                    w = max(cw, np.exp(-lag / caution_time) * (1.0 if cautious else 0.0))
                else:
                    w = cw
                weight[p] = w
                u[p] = u_init[i, p]
                pos[p] = 0.0
            degree = 0.0
            for step in range(H1):
                m = -np.inf
                for p in range(P):
                    d_s = d_sub[i, p] - ds[i, k, step]
                    d_p = d_par[i, p] - pos[p]
                    gap = max(abs(d_s), abs(d_p))
                    if collision_soft > 0:
                        close = min(max((collision_dist + collision_soft - gap) / (2.0 * collision_soft), 0.0), 1.0)
                    else:
                        close = 1.0 if gap < collision_dist else 0.0
                    close = close * (1.0 if valid[i, p] else 0.0)
                    if step == 0:
                        close0[p] = close
                        run[p] = close
                    else:
                        run[p] = max(run[p], close)
                        m = max(m, run[p] - close0[p])
                    if step < H1 - 1:
                        # the claimed point is a standing obstacle, braked for to the degree claimed
                        occupied = weight[p] > 0.0 and d_s > -clear_dist and d_p > 0.0
                        iw = weight[p] if occupied else 0.0
                        uu = u[p]
                        u_des = max(u_init[i, p], u_floor)
                        q = s0 + max(uu * headway + uu * (uu - 0.0) / two_sqrt_ab, 0.0)
                        q = q / max(d_p, GAP_FLOOR)
                        a = free_accel * _idm_free_term(uu, u_des) - accel * (iw * (q * q))
                        a = max(a, -b_max)
                        u_new = max(uu + a * dt, 0.0)
                        pos[p] = pos[p] + 0.5 * (uu + u_new) * dt
                        u[p] = u_new
                        speed[i, p, k, step + 1] = u_new if valid[i, p] else 0.0
                    if step == 0:
                        speed[i, p, k, 0] = u_init[i, p] if valid[i, p] else 0.0
                if step > 0:
                    new_degree = max(m, degree)
                    collided[i, k, step] = new_degree - degree
                    degree = new_degree


__all__ = ["reaction_kernel"]
