"""The synthetic traffic model: Boltzmann-rational drivers with known β on a scene's routes.

Vehicles arrive on each entry arm as a Poisson process and drive a route of the scene.
Every ``M`` steps from its arrival (``CandidateConfig.commit_steps``) a driver picks one
candidate speed profile with probability ``∝ exp(λ·(R1_k + β·R2_k))``, the profiles
scored over the horizon of ``H ≥ M`` steps, and executes the first ``M`` steps of it; the
candidates, partners, reactions and rewards are those of the IRL
(:mod:`isgmt_data.irl.features`), computed from the same state at the decision time.
Car following is part of the candidates (IDM toward the leader), so drivers do not run
into each other on a lane.

Time runs in steps of :data:`~isgmt_data.behaviour.DT`; each step is vectorised over the
vehicles present (the loop is over time steps, never over vehicles). Arrivals happen on a
grid of ``spawn_grid_s`` (1 s: a whole number of model steps and of 25 Hz frames), so
every decision time falls on a recorded frame, and decisions of all vehicles fall on few
steps, where they are evaluated in one batch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from isgmt_data.behaviour import DT, RewardParams
from isgmt_data.irl.candidates import distinct_prefixes
from isgmt_data.irl.features import (
    FeatureConfig,
    choice_probabilities,
    decision_inputs,
    model_profiles,
    path_curvature,
    score_profiles,
    speed_cap,
)
from isgmt_data.scenes.conflicts import path_conflicts
from isgmt_data.synth.contact_zones import contact_zones
from isgmt_data.synth.right_of_way import (
    RightOfWayConfig,
    allowed_candidates,
    hold_overlaps,
    or_shortest,
    plan_overlaps,
    stop_limits,
    stopping_reach,
    zone_table,
)

#: Default rationality scale λ of the synthetic drivers (ground truth; tuned so that the
#: R2 differences between candidates × λ are of order 1 at interacting decisions).
DEFAULT_LAMBDA: float = 100.0

#: :func:`simulate_traffic` reports progress every this many model steps (5 s simulated).
PROGRESS_EVERY: int = 50

#: Below this speed [m/s] a vehicle is slow: two that have both been slow for
#: ``RightOfWayConfig.stalemate_s`` stop re-planning around each other (a creeping car
#: is not standing, but it is as stuck).
SLOW_SPEED: float = 1.0

#: Uniform range of truck widths [m].
TRUCK_WIDTH: tuple[float, float] = (2.4, 2.6)

#: Default arrivals per second on each entry arm with right of way, by scene kind [1/s].
#: Within the minor arms' capacity under the gap rules: at a 4-way 0.07 left Frankenburg's
#: minor arms queueing (seed 1, 1800 s: 7 vehicles standing > 60 s, the longest 119 s);
#: 0.05 does not (seeds 0 and 1).
DEFAULT_ARRIVAL_RATE: dict[str, float] = {"t-intersection": 0.1, "4-way": 0.05, "roundabout": 0.08}
#: Default arrivals per second on each entry arm without right of way (the earlier model).
#: At a roundabout without priority the ring can lock (two cooperative drivers each waiting
#: for the other, docs/synthetic-data.md): at 0.1 3 of 16 runs of 1800 s locked (Thiergarten
#: and Neuweiler, seeds 0-7), at 0.08 and 0.06 none, the longest standing 41 s and 15 s
#: (``benchmarks/synth_lock_rate.py``, ninth session).
FREE_ARRIVAL_RATE: dict[str, float] = {"t-intersection": 0.2, "4-way": 0.2, "roundabout": 0.06}


@dataclass(frozen=True)
class TrafficConfig:
    """Traffic of a synthetic recording.

    Attributes
    ----------
    arrival_rate : float or None
        Mean arrivals per second on each entry arm [1/s]; None: with right of way
        :data:`DEFAULT_ARRIVAL_RATE` of the scene kind (a minor arm's capacity is the
        gaps in the main road's streams: denser traffic queues without bound at the
        give-way lines), without it :data:`FREE_ARRIVAL_RATE`.
    truck_share : float
        Share of ``truck_bus`` among arriving vehicles.
    truck_length : tuple of float or None
        Uniform range of truck lengths [m]; None: 7–9 m with right of way (a longer
        rigid box on the stand-in scenes' 6.5 m right turns sweeps into the opposite
        lane, where a car waits at its give-way line), 8–12 m without.
    min_spawn_gap : float
        An arrival waits until the previous vehicle of its entry is this far ahead
        (bumper to bumper) [m].
    spawn_speed : tuple of float
        Arrival speed as a fraction of the route's speed cap, uniform in this range.
    spawn_grid_s : float
        Arrivals are rounded up to multiples of this [s]; a multiple of 0.2 s.
    features : FeatureConfig
        The decision model shared with the IRL.
    right_of_way : RightOfWayConfig
        Which candidates a driver may draw from (stop lines of closed zones, the
        deadlock breaker) and the no-overlap hold (:mod:`isgmt_data.synth.right_of_way`).
    """

    arrival_rate: float | None = None
    truck_share: float = 0.08
    truck_length: tuple[float, float] | None = None
    min_spawn_gap: float = 6.0
    spawn_speed: tuple[float, float] = (0.6, 1.0)
    spawn_grid_s: float = 1.0
    features: FeatureConfig = field(default_factory=FeatureConfig)
    right_of_way: RightOfWayConfig = field(default_factory=RightOfWayConfig)


@dataclass
class TrafficResult:
    """Trajectories of the simulated drivers at the model's step ``DT``.

    Attributes
    ----------
    route : ndarray of shape (n_vehicles,), int
        Route index (into ``route_names``).
    route_names : list of str
    spawn_step : ndarray of shape (n_vehicles,), int
        Step of the first sample (even: on a frame).
    beta : ndarray of shape (n_vehicles,)
        Ground-truth β.
    vehicle_class : ndarray of shape (n_vehicles,), str
    length, width : ndarray of shape (n_vehicles,)
        Vehicle size [m].
    offsets : ndarray of shape (n_vehicles + 1,)
        Vehicle ``i`` owns samples ``offsets[i]:offsets[i+1]`` of ``s`` and ``v``.
    s, v : ndarray of shape (n_samples,)
        Arc length along the route [m] and speed [m/s] at consecutive steps.
    decisions : dict of str to ndarray
        Per decision: ``vehicle``, ``step``, ``choice`` and the model's ``r1``, ``r2``,
        ``valid`` (n, K) — for checking that the IRL recomputes them —, ``allowed``
        (n, K) the candidates the right of way left to draw from and ``forced`` (n,)
        the deadlock breaker's decisions (the candidate that goes farthest, not drawn).
    lam : float
        Rationality scale used.
    """

    route: np.ndarray
    route_names: list[str]
    spawn_step: np.ndarray
    beta: np.ndarray
    vehicle_class: np.ndarray
    length: np.ndarray
    width: np.ndarray
    offsets: np.ndarray
    s: np.ndarray
    v: np.ndarray
    decisions: dict[str, np.ndarray]
    lam: float
    n_holds: int = 0


def _arrivals(rng: np.random.Generator, n_entries: int, rate: float, duration: float, grid: float):
    """Arrival times [s] per entry on a grid [s], concatenated and sorted by time."""
    times, entries = [], []
    for e in range(n_entries):  # a handful of entry arms, not vehicles
        n = rng.poisson(rate * duration * 1.2) + 5
        t = np.cumsum(rng.exponential(1.0 / rate, size=n))
        t = t[t < duration - 5.0]
        times.append(np.ceil(t / grid) * grid)
        entries.append(np.full(len(t), e))
    t = np.concatenate(times)
    e = np.concatenate(entries)
    order = np.lexsort((e, t))
    return t[order], e[order]


def simulate_traffic(
    scene,
    *,
    duration_s: float,
    seed: int,
    lam: float = DEFAULT_LAMBDA,
    standin=None,
    config: TrafficConfig | None = None,
    speed_limit: float | None = None,
    on_step: Callable[[int], None] | None = None,
) -> TrafficResult:
    """Simulate the drivers of one recording.

    Parameters
    ----------
    scene : Scene
        From :func:`isgmt_data.scenes.get_scene`.
    duration_s : float
        Recording length [s].
    seed : int
        Seed of every random draw (arrivals, routes, classes, β, choices).
    lam : float
        Rationality scale λ (ground truth).
    standin : StandinDensity, optional
        Ground-truth β density (default: the scene's stand-in).
    config : TrafficConfig, optional
    speed_limit : float, optional
        [m/s]; default the scene's. Also ``v_ref`` of the rewards (as in the IRL).
    on_step : callable, optional
        Called with the number of model steps (of ``DT``) simulated since its last call,
        every :data:`PROGRESS_EVERY` steps and at the end (a progress bar's advance).

    Returns
    -------
    TrafficResult
    """
    from isgmt_data.synth.standins import standin_density

    cfg = config or TrafficConfig()
    fc = cfg.features
    H, M = fc.candidates.horizon_steps, fc.candidates.commit
    if M % 2:
        raise ValueError(f"commit_steps must be even so that decisions fall on 25 Hz frames, got {M}")
    rng = np.random.default_rng(seed)
    dens = standin or standin_density(scene.name)
    v_limit = float(speed_limit or scene.speed_limit)
    params = RewardParams(v_ref=v_limit)

    names = scene.route_names()
    routes = [scene.routes[n] for n in names]
    R = len(routes)
    table, _ = scene.path_table(ds=fc.path_ds)
    curv = path_curvature(table, fc.curvature_smoothing)
    ia, ib = np.meshgrid(np.arange(R), np.arange(R), indexing="ij")
    has, ca, cb = path_conflicts(table, ia.ravel(), table, ib.ravel(), fc.partners.conflict_dist)
    has, ca, cb = has.reshape(R, R), ca.reshape(R, R), cb.reshape(R, R)
    has[np.arange(R), np.arange(R)] = False
    row = cfg.right_of_way
    t_len = cfg.truck_length or ((7.0, 9.0) if cfg.right_of_way.enabled else (8.0, 12.0))
    # where the largest boxes touch although the lanes do not meet: zones of their own
    contacts = [] if not row.enabled or row.contact_size is None else \
        contact_zones(scene, names, *row.contact_size, row.margin)
    zones = zone_table(scene, names, row.merge_clear, contacts)
    v_free = float(max(v_limit, scene.v_ref))

    # poses for the overlap check from a 5-cm table per route (one gather instead of a
    # loop over routes; the recorded positions stay the exact ones)
    pose_ds = 0.05
    route_len = table.lengths
    n_grid = int(np.ceil(route_len.max() / pose_ds)) + 2
    grid_s = np.minimum(np.arange(n_grid)[None, :] * pose_ds, route_len[:, None])
    pose_xy = np.stack([route_position_exact(routes, np.full(n_grid, r), grid_s[r]) for r in range(R)])
    pose_h = np.stack([route_heading_exact(routes, np.full(n_grid, r), grid_s[r]) for r in range(R)])
    pose_c, pose_s = np.cos(pose_h), np.sin(pose_h)

    def pose(r_idx, s_arc):
        u = np.clip(s_arc, 0.0, route_len[r_idx]) / pose_ds
        k = np.minimum(u.astype(np.int64), n_grid - 2)
        f = (u - k)[:, None]
        xy = pose_xy[r_idx, k] * (1 - f) + pose_xy[r_idx, k + 1] * f
        c = pose_c[r_idx, k] * (1 - f[:, 0]) + pose_c[r_idx, k + 1] * f[:, 0]
        s_ = pose_s[r_idx, k] * (1 - f[:, 0]) + pose_s[r_idx, k + 1] * f[:, 0]
        return xy, np.arctan2(s_, c)
    lengths_r = table.lengths
    entries = sorted({r.entry for r in routes})
    entry_of = np.array([entries.index(r.entry) for r in routes])
    # route choice per entry: uniform over the entry's routes
    spawn_every = int(round(cfg.spawn_grid_s / DT))
    if spawn_every < 2 or spawn_every % 2 or abs(spawn_every * DT - cfg.spawn_grid_s) > 1e-9:
        raise ValueError(f"spawn_grid_s must be a multiple of 0.2 s, got {cfg.spawn_grid_s}")
    rate = cfg.arrival_rate
    if rate is None:
        table_r = DEFAULT_ARRIVAL_RATE if cfg.right_of_way.enabled else FREE_ARRIVAL_RATE
        rate = table_r.get(scene.kind, table_r["t-intersection"])
    t_arr, e_arr = _arrivals(rng, len(entries), rate, duration_s, spawn_every * DT)
    N = len(t_arr)
    u_route = rng.uniform(size=N)
    route = np.empty(N, dtype=np.int64)
    for e in range(len(entries)):  # entries, not vehicles
        opts = np.nonzero(entry_of == e)[0]
        m = e_arr == e
        route[m] = opts[np.minimum((u_route[m] * len(opts)).astype(np.int64), len(opts) - 1)]
    is_truck = rng.uniform(size=N) < cfg.truck_share
    length = np.where(is_truck, rng.uniform(t_len[0], t_len[1], N), rng.uniform(4.0, 5.0, N))
    width = np.where(is_truck, rng.uniform(*TRUCK_WIDTH, N), rng.uniform(1.7, 2.0, N))
    beta = dens.sample(rng, N)
    u_speed = rng.uniform(cfg.spawn_speed[0], cfg.spawn_speed[1], N)
    arr_step = np.round(t_arr / DT).astype(np.int64)

    n_steps = int(round(duration_s / DT))
    alive = np.zeros(N, dtype=bool)
    done = np.zeros(N, dtype=bool)
    spawned = np.zeros(N, dtype=bool)
    s = np.zeros(N)
    v = np.zeros(N)
    spawn_step = np.full(N, -1, dtype=np.int64)
    plan_v = np.zeros((N, H + 1))
    plan_ds = np.zeros((N, H + 1))
    plan_s0 = np.zeros(N)
    plan_t0 = np.zeros(N, dtype=np.int64)
    hist_id, hist_step, hist_s, hist_v = [], [], [], []
    dec_veh, dec_step, dec_k, dec_r1, dec_r2, dec_ok, dec_info = [], [], [], [], [], [], []
    last_of_entry = np.full(len(entries), -1, dtype=np.int64)
    pending = 0  # arrivals are sorted by time; those not yet spawned wait in order per entry
    waiting = np.zeros(N, dtype=bool)
    standing = np.zeros(N)  # how long each vehicle has stood [s]
    slow = np.zeros(N)  # how long each vehicle has been slower than SLOW_SPEED [s]
    arrival_rank = np.arange(N)  # arrivals are sorted by time
    dec_allowed, dec_forced = [], []
    n_holds = 0

    for n in range(n_steps):
        if on_step is not None and n and n % PROGRESS_EVERY == 0:
            on_step(PROGRESS_EVERY)
        # --- arrivals (on the spawn grid, which is also a frame)
        if n % spawn_every == 0:
            while pending < N and arr_step[pending] <= n:
                waiting[pending] = True
                pending += 1
            cand = np.nonzero(waiting)[0]
            if len(cand):
                # first waiting vehicle of each entry
                ent = e_arr[cand]
                first = cand[np.unique(ent, return_index=True)[1]]
                for i in first:  # at most one per entry arm per step
                    e = e_arr[i]
                    j = last_of_entry[e]
                    gap = np.inf
                    lead_v = 0.0
                    if j >= 0 and alive[j]:
                        gap = s[j] - 0.5 * (length[j] + length[i])
                        lead_v = v[j]
                    if gap < cfg.min_spawn_gap:
                        continue
                    r = route[i]
                    cap = speed_cap(table, curv, np.array([r]), np.zeros(1), np.array([20.0]),
                                    v_limit, fc.a_lat_max)[0]
                    v_i = u_speed[i] * cap
                    if np.isfinite(gap):
                        v_i = min(v_i, lead_v + 0.4 * max(gap - cfg.min_spawn_gap, 0.0))
                    waiting[i] = False
                    spawned[i] = True
                    alive[i] = True
                    s[i] = 0.0
                    v[i] = v_i
                    spawn_step[i] = n
                    plan_t0[i] = n - M  # a plan that ends now: decide at once
                    last_of_entry[e] = i
        ids = np.nonzero(alive)[0]
        if len(ids) == 0:
            continue
        # --- decisions
        age = n - plan_t0[ids]
        due = age >= M
        deciding = ids[due]
        if len(deciding):
            nd = len(deciding)
            pos_d = np.arange(nd)
            others = ids
            ps = np.repeat(pos_d, len(others))
            po = np.tile(others, nd)
            keep = po != deciding[ps]
            ps, po = ps[keep], po[keep]
            ro = route[po]
            xy_o = route_position_exact(routes, ro, s[po])
            hd_o = route_heading_exact(routes, ro, s[po])
            rs = route[deciding]
            inputs = decision_inputs(
                table, curv, rs, s[deciding], v[deciding], length[deciding], v_limit,
                ps, xy_o, hd_o, v[po], length[po],
                has[rs[ps], ro], ca[rs[ps], ro], cb[rs[ps], ro], s[po], fc,
            )
            prof = model_profiles(inputs, fc)
            ok = distinct_prefixes(prof, M, fc.candidates.prefix_tol)
            R1, R2 = score_profiles(prof, inputs, params, fc)
            if row.enabled:
                limit, forced = stop_limits(
                    zones, row, deciding, ids, route, s, v, length, beta, inputs.v_max,
                    standing, arrival_rank, v_free,
                )
                allowed = allowed_candidates(prof.ds, prof.v, s[deciding], limit, ok, row.b_stop)
                if row.replan:
                    # re-plan around the others' plans; where every candidate would meet one,
                    # the one that brakes hardest (the hold stays the last resort)
                    step_of = np.minimum(n - plan_t0[ids][:, None] + np.arange(H + 1)[None, :], H)
                    s_pred = plan_s0[ids][:, None] + np.take_along_axis(plan_ds[ids], step_of, axis=1)
                    unsafe = plan_overlaps(deciding, prof.ds, ids, s_pred, route, s, length, width, pose, row.margin,
                                           check=allowed, slow_s=slow, stalemate_s=row.stalemate_s)
                    allowed = or_shortest(allowed & ~unsafe, allowed, stopping_reach(prof.ds, prof.v, row.b_stop))
            else:
                forced = np.zeros(nd, bool)
                allowed = ok
            p = choice_probabilities(R1, R2, beta[deciding], lam, allowed)
            u = rng.uniform(size=nd)
            k = np.minimum((np.cumsum(p, axis=1) < u[:, None]).sum(axis=1), p.shape[1] - 1)
            if forced.any():  # the deadlock breaker: the released driver goes
                far = np.where(allowed, prof.ds[:, :, -1], -np.inf)
                k = np.where(forced, np.argmax(far, axis=1), k)
            dec_allowed.append(allowed)
            dec_forced.append(forced)
            plan_v[deciding] = prof.v[pos_d, k]
            plan_ds[deciding] = prof.ds[pos_d, k]
            plan_s0[deciding] = s[deciding]
            plan_t0[deciding] = n
            dec_veh.append(deciding)
            dec_step.append(np.full(nd, n))
            dec_k.append(k)
            dec_r1.append(R1)
            dec_r2.append(R2)
            dec_ok.append(ok)
            pt = inputs.partners
            dec_info.append(np.stack([inputs.v0, inputs.v_max, inputs.leader_gap,
                                      pt.n_partners.astype(float), beta[deciding],
                                      pt.d_subject[:, 0], pt.d_partner[:, 0], pt.speed[:, 0]], axis=1))
        # --- record this step, then advance along the plans
        hist_id.append(ids)
        hist_step.append(np.full(len(ids), n))
        hist_s.append(s[ids].copy())
        hist_v.append(v[ids].copy())
        i_plan = n + 1 - plan_t0[ids]
        s_prev = s[ids].copy()
        s_new = plan_s0[ids] + plan_ds[ids, i_plan]
        v_new = plan_v[ids, i_plan]
        if row.enabled:
            held = hold_overlaps(zones, ids, route, s_prev, s_new, length, width, pose, row.margin,
                                 standing=standing[ids], stalemate_s=row.stalemate_s)
            if held.any():  # the last resort: stay, and stand until the next decision
                h = ids[held]
                n_holds += len(h)
                s_new[held] = s_prev[held]
                v_new[held] = 0.0
                plan_s0[h] = s_prev[held]
                plan_ds[h] = 0.0
                plan_v[h] = 0.0  # (the next decision stays on its schedule, as the IRL's)
        s[ids] = s_new
        v[ids] = v_new
        standing[ids] = np.where(v_new < row.stand_speed, standing[ids] + DT, 0.0)
        slow[ids] = np.where(v_new < SLOW_SPEED, slow[ids] + DT, 0.0)
        gone = ids[s[ids] > lengths_r[route[ids]]]
        alive[gone] = False
        done[gone] = True

    if on_step is not None and n_steps:
        on_step(n_steps - PROGRESS_EVERY * ((n_steps - 1) // PROGRESS_EVERY))
    hid = np.concatenate(hist_id) if hist_id else np.zeros(0, np.int64)
    hstep = np.concatenate(hist_step) if hist_step else np.zeros(0, np.int64)
    order = np.lexsort((hstep, hid))
    hid, hstep = hid[order], hstep[order]
    hs = np.concatenate(hist_s)[order] if hist_s else np.zeros(0)
    hv = np.concatenate(hist_v)[order] if hist_v else np.zeros(0)
    # vehicles with at least two samples become tracks, renumbered by arrival
    counts = np.bincount(hid, minlength=N)
    keep_v = counts >= 2
    new_id = np.cumsum(keep_v) - 1
    m = keep_v[hid]
    hid, hstep, hs, hv = new_id[hid[m]], hstep[m], hs[m], hv[m]
    counts = counts[keep_v]
    offsets = np.r_[0, np.cumsum(counts)]
    K = fc.candidates.n_candidates
    dv = np.concatenate(dec_veh) if dec_veh else np.zeros(0, np.int64)
    dm = keep_v[dv]
    decisions = {
        "vehicle": new_id[dv[dm]],
        "step": (np.concatenate(dec_step) if dec_step else np.zeros(0, np.int64))[dm],
        "choice": (np.concatenate(dec_k) if dec_k else np.zeros(0, np.int64))[dm],
        "r1": (np.concatenate(dec_r1) if dec_r1 else np.zeros((0, K)))[dm],
        "r2": (np.concatenate(dec_r2) if dec_r2 else np.zeros((0, K)))[dm],
        "valid": (np.concatenate(dec_ok) if dec_ok else np.zeros((0, K), bool))[dm],
        # v0, v_max, leader gap, number of partners, β, first partner's d_s, d_p, u
        "info": (np.concatenate(dec_info) if dec_info else np.zeros((0, 8)))[dm],
        "allowed": (np.concatenate(dec_allowed) if dec_allowed else np.zeros((0, K), bool))[dm],
        "forced": (np.concatenate(dec_forced) if dec_forced else np.zeros(0, bool))[dm],
    }
    return TrafficResult(
        route=route[keep_v],
        route_names=names,
        spawn_step=spawn_step[keep_v],
        beta=beta[keep_v],
        vehicle_class=np.where(is_truck, "truck_bus", "car")[keep_v],
        length=length[keep_v],
        width=width[keep_v],
        offsets=offsets,
        s=hs,
        v=hv,
        decisions=decisions,
        lam=float(lam),
        n_holds=n_holds,
    )


def route_position_exact(routes, route_idx: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Positions [m] on the routes' own polylines (what the recording shows), shape (n, 2)."""
    out = np.empty((len(s), 2))
    for r in np.unique(route_idx):  # routes, not vehicles
        m = route_idx == r
        out[m] = routes[r].path.position(s[m])
    return out


def route_heading_exact(routes, route_idx: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Headings [rad] of the routes' polylines at arc lengths ``s``, shape (n,)."""
    out = np.empty(len(s))
    for r in np.unique(route_idx):
        m = route_idx == r
        out[m] = routes[r].path.heading(np.minimum(s[m], routes[r].path.length - 1e-9))
    return out
