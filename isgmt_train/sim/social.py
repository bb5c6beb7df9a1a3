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

from isgmt_train.sim.dynamics import route_grids, valid_pairs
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
        tab = lay.flat
        n_w, n_v = state.valid.shape
        half = 0.5 * cfg.vehicle_length
        out = np.full(n_w * n_v, np.inf)
        # cheap per-vehicle filters first: i must still be able to wait before some zone,
        # j must not have cleared all of its zones
        rows = state.valid & (state.s + half < tab["last_zone_lo"].take(state.route))
        rows[:, EGO] = False
        cols = state.valid & (state.s - half < tab["last_zone_hi"].take(state.route))
        # candidate pairs straight from the boolean (w, i, j) grid of the two filters (far
        # fewer than all present pairs), then the conflict relation on the compact list
        pair, _, conf = route_grids(state)
        fi, fj, p = valid_pairs(rows, state.route, lay.relation_bits[2], lay.n_routes, cols=cols,
                                grids=(conf, pair))
        if len(fi) == 0:
            return out.reshape(n_w, n_v)
        # per-vehicle quantities once, in float32 like the zone tables (half the memory
        # traffic), then gathered per pair only as far as each test needs them
        beta = state.beta.reshape(-1)
        beta = np.where(beta == beta, beta, 0.0)  # NaN (empty slots, the ego) -> 0
        v = state.v.reshape(-1)
        brake = np.clip(COMMIT_DECEL_MIN + COMMIT_DECEL_SLOPE * (beta + 1.0), COMMIT_DECEL_MIN, cfg.max_brake)
        # how hard a driver is willing to brake to give way grows with β: aggressive
        # drivers treat a zone as committed long before they could no longer stop
        f32 = np.float32
        per_i = {
            "s": state.s.reshape(-1).astype(f32), "v": v.astype(f32),
            "vdes": state.v_des.reshape(-1).astype(f32), "a": state.idm_a.reshape(-1).astype(f32),
            "tau": (cfg.gap_base + cfg.gap_slope * (beta + 1.0)).astype(f32),
            "stop": (v * v / (2.0 * brake)).astype(f32),
        }
        per_j = {"s": per_i["s"], "v": np.maximum(v, 0.1).astype(f32),
                 "stop": (v * v / (2.0 * COMMIT_DECEL)).astype(f32)}
        s_i, s_j, stop_i = per_i["s"].take(fi), per_i["s"].take(fj), per_i["stop"].take(fi)
        for k, sub in ((0, None), (1, np.flatnonzero(tab["n_conf"].take(p) > 1))):
            if sub is None:
                args = (p, fi, fj, s_i, s_j, stop_i)
            elif len(sub):
                args = (p[sub], fi[sub], fj[sub], s_i[sub], s_j[sub], stop_i[sub])
            else:
                continue
            wi, g = _zone_gap(tab, k, *args, per_i, per_j, half, cfg.priority_relief)
            if len(wi):  # pairs where i must wait; the rest leave ``out`` at inf
                np.minimum.at(out, wi, g.astype(np.float64))
        return np.maximum(out, 0.0).reshape(n_w, n_v)


def _zone_gap(tab, k, p, fi, fj, s_i, s_j, stop_i, per_i, per_j, half, relief):
    """Stop lines for conflict zone ``k`` of pairs ``(fi, fj)`` with route pairs ``p``.

    Returns
    -------
    wi : ndarray of int
        Flat index of the waiting vehicle of every pair where it must wait.
    gap : ndarray of float32, same length
        Its distance to the stop line [m].
    """
    alo = tab[f"conf_alo_{k}"].take(p)
    d_in_i = alo - half - s_i
    d_out_j = tab[f"conf_bhi_{k}"].take(p) + half - s_j
    live = (d_in_i > 0) & (d_out_j > 0) & (stop_i <= d_in_i)
    q = np.flatnonzero(live)
    if len(q) == 0:
        return q, np.zeros(0, np.float32)
    # only the pairs still undecided go through the timing test, gathering what it needs
    pq, iq, jq = p.take(q), fi.take(q), fj.take(q)
    di = d_in_i.take(q)
    do = tab[f"conf_ahi_{k}"].take(pq) + half - s_i.take(q)
    dj_in = tab[f"conf_blo_{k}"].take(pq) - half - s_j.take(q)
    dj_out = d_out_j.take(q)
    vq = per_j["v"].take(jq)
    vi, vd, ai, tau = (per_i[n].take(iq) for n in ("v", "vdes", "a", "tau"))
    commit_j = (dj_in <= 0) | (per_j["stop"].take(jq) > dj_in)
    A_i = _time_to_cover(di, vi, vd, ai)
    C_i = _time_to_cover(do, vi, vd, ai)
    A_j = np.maximum(dj_in, 0.0) / vq
    C_j = dj_out / vq
    yq = tab[f"conf_yields_{k}"].take(pq)
    margin = np.where(yq, tau, tau - np.float32(relief))
    # right of way: give way only to a vehicle already committed or arriving first
    must = np.flatnonzero((A_j < C_i + margin) & (A_i < C_j + margin) & (yq | commit_j | (A_j <= A_i)))
    return iq.take(must), di.take(must) - np.float32(STOP_MARGIN)
