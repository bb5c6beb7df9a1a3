"""Social vehicle policies: what each social slot wants to do this step.

A social policy maps a :class:`~isgmt_train.sim.state.WorldState` to a
:class:`SocialCommand`: a desired speed per slot and, optionally, a virtual stop line
(the vehicle waits before a conflict zone). The step function turns the command into
IDM accelerations. Policies are pluggable: the scripted baseline below, discrete speed
choices of a learned policy (:func:`command_from_actions`), or any callable with the
same signature.

The scripted model (default) is IDM with β-dependent gap acceptance at conflict zones
(crossings and merges): a vehicle goes when the time windows in which it and another
vehicle occupy the zone are separated by at least a margin ``τ(β) = gap_base +
gap_slope·(β + 1)``; a vehicle with the right of way only gives way to a vehicle that
is already committed (inside the zone or unable to stop) or would arrive first, with the
margin reduced by ``priority_relief``. How hard a driver brakes to give way also grows
with β (below that, it treats the zone as committed and goes). So low β forces its way
(small, even negative, margins; little braking) and high β yields early and generously.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from isgmt_train.sim.dynamics import related_pairs, route_pairs
from isgmt_train.sim.scenarios import MAX_CONFLICTS
from isgmt_train.sim.state import EGO, WorldState

#: Distance a yielding vehicle keeps to the zone entry [m].
STOP_MARGIN = 1.0
#: Deceleration used to judge whether another vehicle can still stop before a zone [m/s²].
COMMIT_DECEL = 4.0
#: A social vehicle's own braking for giving way: COMMIT_DECEL_MIN + SLOPE·(β + 1) [m/s²],
#: capped at ``max_brake``.
COMMIT_DECEL_MIN = 2.0
COMMIT_DECEL_SLOPE = 1.5


class SocialCommand(NamedTuple):
    """What the social slots do this step.

    Attributes
    ----------
    v_des : ndarray of shape (n_worlds, n_vehicles)
        Desired speed [m/s] (the ego column is ignored).
    stop_gap : ndarray of shape (n_worlds, n_vehicles) or None
        Distance from each vehicle's front bumper to a virtual stop line it must not
        pass [m] (``inf`` for none); ``None``: no stop lines.
    """

    v_des: np.ndarray
    stop_gap: np.ndarray | None = None


SocialPolicy = Callable[[WorldState], SocialCommand]


def command_from_actions(state: WorldState, actions) -> SocialCommand:
    """Command of a discrete-speed social policy.

    Parameters
    ----------
    state : WorldState
    actions : array-like of int, shape (n_worlds, n_social)
        Index into ``config.social_speeds`` per social slot (slowest to fastest).
    """
    speeds = np.asarray(state.config.social_speeds)
    a = np.asarray(actions)
    if a.shape != (state.n_worlds, state.n_vehicles - 1):
        from isgmt_data.errors import InputError

        raise InputError(
            f"social actions must have shape (n_worlds, n_social) = "
            f"{(state.n_worlds, state.n_vehicles - 1)}, got {a.shape}"
        )
    v_des = state.v_des.copy()
    v_des[:, 1:] = speeds[np.clip(a, 0, len(speeds) - 1)]
    return SocialCommand(v_des=v_des)


def _time_to_cover(d, v, v_des, a):
    """Time [s] to cover distance ``d`` [m] from speed ``v`` accelerating at ``a`` up to ``v_des``."""
    v_top = np.maximum(v_des, v)
    v_top = np.maximum(v_top, 0.5)
    t_acc = (v_top - v) / a
    d_acc = 0.5 * (v + v_top) * t_acc
    t_in = (np.sqrt(v * v + 2.0 * a * np.maximum(d, 0.0)) - v) / a
    return np.where(d <= d_acc, t_in, t_acc + (d - d_acc) / v_top)


class ScriptedSocial:
    """β-dependent gap acceptance and yielding on top of IDM (the baseline social model).

    Stateless: parameters come from the state's config (``gap_base``, ``gap_slope``,
    ``priority_relief``) and per-vehicle arrays (``beta``, ``v_des``, ``idm_a``).
    """

    def __call__(self, state: WorldState) -> SocialCommand:
        """Command for every social slot of every world (see the module docstring)."""
        return SocialCommand(v_des=state.v_des, stop_gap=self.stop_gaps(state))

    @staticmethod
    def stop_gaps(state: WorldState) -> np.ndarray:
        """Distance to the nearest zone entry a vehicle must wait before [m] (inf: go).

        Only pairs (social vehicle i, any vehicle j) whose routes have a conflict zone are
        evaluated, as one compact list over all worlds.

        Returns
        -------
        ndarray of shape (n_worlds, n_vehicles)
        """
        cfg, lay = state.config, state.layout
        n_w, n_v = state.valid.shape
        half = 0.5 * cfg.vehicle_length
        out = np.full(n_w * n_v, np.inf)
        social = state.valid.copy()
        social[:, EGO] = False
        fi, fj, p = related_pairs(social, state.valid, route_pairs(state), lay.relation, 2)
        if len(fi) == 0:
            return out.reshape(n_w, n_v)
        # one row gather per pair for the vehicle data and one for the zone data
        veh = np.stack([state.s, state.v, state.v_des, state.idm_a, np.nan_to_num(state.beta)],
                       axis=-1).reshape(n_w * n_v, 5)
        vi = veh.take(fi, axis=0)
        vj = veh.take(fj, axis=0)
        s_i, v_i, vdes_i, a_i = vi[:, 0], vi[:, 1], vi[:, 2], vi[:, 3]
        s_j, v_j = vj[:, 0], vj[:, 1]
        tau = cfg.gap_base + cfg.gap_slope * (vi[:, 4] + 1.0)
        vj_pos = np.maximum(v_j, 0.1)
        stop_j = v_j * v_j / (2.0 * COMMIT_DECEL)
        # how hard a driver is willing to brake to give way grows with β: aggressive
        # drivers treat a zone as committed long before they could no longer stop
        brake_i = np.clip(COMMIT_DECEL_MIN + COMMIT_DECEL_SLOPE * (vi[:, 4] + 1.0),
                          COMMIT_DECEL_MIN, cfg.max_brake)
        stop_i = v_i * v_i / (2.0 * brake_i)
        rows = lay.conf_rows.take(p, axis=0)  # (n_pairs, MAX_CONFLICTS, 6)
        gap = np.full(len(fi), np.inf)
        for k in range(MAX_CONFLICTS):
            alo, ahi, blo, bhi, yields, ok = (rows[:, k, c] for c in range(6))
            d_in_i = alo - half - s_i
            d_out_i = ahi + half - s_i
            d_in_j = blo - half - s_j
            d_out_j = bhi + half - s_j
            live = (ok > 0) & (d_out_i > 0) & (d_out_j > 0) & (d_in_i > 0) & (stop_i <= d_in_i)
            if not live.any():
                continue
            # only the pairs still undecided go through the timing test
            q = np.flatnonzero(live)
            di, do = d_in_i[q], d_out_i[q]
            dj_in, dj_out, vq = d_in_j[q], d_out_j[q], vj_pos[q]
            commit_j = (dj_in <= 0) | (stop_j[q] > dj_in)
            A_i = _time_to_cover(di, v_i[q], vdes_i[q], a_i[q])
            C_i = _time_to_cover(do, v_i[q], vdes_i[q], a_i[q])
            A_j = np.maximum(dj_in, 0.0) / vq
            C_j = dj_out / vq
            yq = yields[q] > 0
            margin = np.where(yq, tau[q], tau[q] - cfg.priority_relief)
            # right of way: give way only to a vehicle already committed or arriving first
            must = (A_j < C_i + margin) & (A_i < C_j + margin) & (yq | commit_j | (A_j <= A_i))
            gap[q] = np.where(must, np.minimum(gap[q], di - STOP_MARGIN), gap[q])
        np.minimum.at(out, fi, gap)
        return np.maximum(out, 0.0).reshape(n_w, n_v)
