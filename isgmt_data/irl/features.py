"""IRL features: R1 and R2 of every candidate at every decision point of recorded tracks.

The model (SPEC §3) is shared with the synthetic generator (:mod:`isgmt_data.synth`):
both turn the *state at a decision time* — the subject's arc length and speed along its
path, its leader on the lane, its conflicting partners (distance to the conflict point,
speed) — into candidate profiles (:func:`~isgmt_data.irl.candidates.candidate_profiles`)
and their summed rewards (:func:`score_profiles`). The generator samples a choice from
``exp(λ·(R1 + β·R2))``; the IRL reads the same state back from the recorded tracks, finds
the chosen candidate from the observed trajectory, puts it in slot 0 and hands the
rewards to the β estimator.

From recordings (:func:`build_features`), without any map:

1. Vehicles: :func:`select_vehicles` (vehicle classes, moving).
2. Each vehicle's path is its own recorded trajectory; the arc length at each 25 Hz frame
   is the cumulative distance between positions.
3. Decision points every ``commit_steps`` (0.2 s) from the first frame, the generator's
   schedule, kept only where the committed stretch is recorded and no candidate could
   leave the scene within the horizon (a condition on the state, not on the choice, so
   it does not bias the estimate). Tracks cut by the end of the recording only show
   part of their path: their decisions are kept only where the known path reaches past
   anything the candidates could claim, and the last seconds of a recording (where
   partners' paths are cut) are dropped.
4. The end of the observed committed stretch (speed and distance travelled at the frame
   ``commit_steps`` model steps after the decision) tells which candidate was chosen
   (:func:`~isgmt_data.irl.candidates.match_prefix`); it goes to column 0, and twins
   (:func:`~isgmt_data.irl.candidates.distinct_prefixes`) are marked invalid. Every
   candidate's miss of the observation is kept (``DecisionFeatures.residual``): on
   measured tracks the nearest candidate is often a neighbour of the true one, and the
   estimator then reads the choice through an observation model (docs/irl.md).
5. Partners and leaders from the other vehicles present at the decision frame
   (:mod:`isgmt_data.irl.partners`), conflict points from the paths
   (:func:`isgmt_data.scenes.conflicts.path_conflicts`).

Rewards come only from :mod:`isgmt_data.behaviour` with ``v_ref`` = the recording's
speed limit (both generator and IRL use it; it only rescales λ).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from isgmt_data.behaviour import DT, RewardParams, r1, r2
from isgmt_data.errors import InputError
from isgmt_data.irl.candidates import (
    CandidateConfig,
    Profiles,
    _committed_end,
    candidate_profiles,
    distinct_prefixes,
    match_prefix,
)
from isgmt_data.irl.partners import (
    PartnerConfig,
    PartnerState,
    find_leaders,
    partner_reaction,
    select_partners,
)
from isgmt_data.irl.types import DecisionFeatures, chosen_first
from isgmt_data.scenes.conflicts import path_conflicts
from isgmt_data.scenes.geometry import PathTable

#: Fallback speed limit when a recording has none [m/s] (50 km/h, urban).
DEFAULT_SPEED_LIMIT: float = 50.0 / 3.6


@dataclass(frozen=True)
class FeatureConfig:
    """Everything that defines the decision model (shared by generator and IRL).

    Attributes
    ----------
    candidates : CandidateConfig
    partners : PartnerConfig
    path_ds : float
        Resampling step of paths for geometry [m].
    a_lat_max : float
        Candidates' target speeds are capped by ``sqrt(a_lat_max · R)`` with ``R`` the
        tightest radius of the path within reach of the horizon [m/s²].
    curvature_smoothing : float
        Curvature is averaged over this arc length before taking the radius [m].
    min_path_length : float
        Vehicles that move less than this are not drivers (parked) [m].
    """

    candidates: CandidateConfig = field(default_factory=CandidateConfig)
    partners: PartnerConfig = field(default_factory=PartnerConfig)
    path_ds: float = 2.0
    a_lat_max: float = 3.0
    curvature_smoothing: float = 5.0
    min_path_length: float = 10.0

    def settings(self) -> dict[str, Any]:
        """Plain-data description for provenance (``DecisionFeatures.settings``)."""
        out = {
            "horizon_s": self.candidates.horizon_s,
            "dt_s": DT,
            "n_candidates": self.candidates.n_candidates,
            "commit_s": self.candidates.commit * DT,
            "candidates": asdict(self.candidates),
            "partners": asdict(self.partners),
            "path_ds_m": self.path_ds,
            "a_lat_max_mps2": self.a_lat_max,
            "curvature_smoothing_m": self.curvature_smoothing,
            "partner_model": "IDM braking toward the conflict point while the subject occupies it",
            "v_ref": "recording speedLimit",
        }
        return out

    def with_horizon(self, horizon_s: float | None, n_candidates: int | None) -> FeatureConfig:
        """A copy with another horizon [s] and/or number of candidates."""
        cand = self.candidates
        kw: dict[str, Any] = {}
        if horizon_s is not None:
            steps = int(round(horizon_s / DT))
            if steps < 2 or abs(steps * DT - horizon_s) > 1e-9:
                raise InputError(f"horizon_s must be a multiple of {DT} s and >= {2 * DT} s, got {horizon_s}")
            kw["horizon_steps"] = steps
        if n_candidates is not None:
            if n_candidates < 2:
                raise InputError(f"n_candidates must be >= 2, got {n_candidates}")
            kw["n_candidates"] = int(n_candidates)
        if not kw:
            return self
        from dataclasses import replace

        return replace(self, candidates=replace(cand, **kw))


# ------------------------------------------------------------------- the shared model


@dataclass(frozen=True)
class DecisionInputs:
    """The state at ``n`` decision points: all the model needs (generator and IRL).

    Attributes
    ----------
    v0 : ndarray of shape (n,)
        Subject speed [m/s].
    remaining : ndarray of shape (n,)
        Arc length left on the subject's path [m] (exit when a candidate covers it).
    v_max : ndarray of shape (n,)
        Highest target speed [m/s] (speed limit, capped in curves).
    leader_gap, leader_speed : ndarray of shape (n,)
        Bumper gap [m] (``inf`` without leader) and speed [m/s] of the leader.
    partners : PartnerState
    """

    v0: np.ndarray
    remaining: np.ndarray
    v_max: np.ndarray
    leader_gap: np.ndarray
    leader_speed: np.ndarray
    partners: PartnerState


def path_curvature(table: PathTable, smoothing: float) -> np.ndarray:
    """Unsigned curvature [1/m] at every resampled point, shape ``(n_paths, n_max)``.

    Heading change between consecutive resampled chords divided by the spacing, averaged
    over ``smoothing`` metres (a centred moving mean), zero past the end of a path.
    """
    d = np.diff(table.xy, axis=1)
    h = np.unwrap(np.arctan2(d[..., 1], d[..., 0]), axis=1)
    seg = np.linalg.norm(d, axis=-1)
    dh = np.abs(np.diff(h, axis=1))
    dh[(seg[:, 1:] < 1e-9) | (seg[:, :-1] < 1e-9)] = 0.0
    kappa = np.zeros(table.xy.shape[:2])
    kappa[:, 1:-1] = dh / table.ds
    w = max(int(round(smoothing / table.ds)), 1)
    if w > 1:
        c = np.cumsum(np.pad(kappa, ((0, 0), (w // 2 + 1, w - w // 2 - 1))), axis=1)
        kappa = (c[:, w:] - c[:, :-w]) / w
    return kappa


def speed_cap(
    table: PathTable,
    curvature: np.ndarray,
    path: np.ndarray,
    s0: np.ndarray,
    reach: np.ndarray,
    v_limit: np.ndarray | float,
    a_lat_max: float,
) -> np.ndarray:
    """Highest target speed [m/s]: ``min(v_limit, sqrt(a_lat_max / κ_max))`` over the path
    between ``s0`` and ``s0 + reach`` (the stretch a candidate can reach), shape (n,)."""
    path = np.asarray(path, dtype=np.int64)
    n_max = curvature.shape[1]
    k0 = np.clip(np.floor(s0 / table.ds).astype(np.int64), 0, n_max - 1)
    k1 = np.clip(np.ceil((s0 + reach) / table.ds).astype(np.int64), 0, n_max - 1)
    width = int((k1 - k0).max(initial=0)) + 1
    k = k0[:, None] + np.arange(width)[None, :]
    inside = k <= k1[:, None]
    kap = np.where(inside, curvature[path[:, None], np.minimum(k, n_max - 1)], 0.0).max(axis=1)
    with np.errstate(divide="ignore"):
        v_curve = np.sqrt(a_lat_max / np.maximum(kap, 1e-9))
    return np.minimum(np.broadcast_to(np.asarray(v_limit, dtype=np.float64), path.shape), v_curve)


def decision_inputs(
    table: PathTable,
    curvature: np.ndarray,
    subj_path: np.ndarray,
    subj_s: np.ndarray,
    subj_v: np.ndarray,
    subj_length: np.ndarray,
    v_limit: np.ndarray | float,
    pair_subject: np.ndarray,
    other_xy: np.ndarray,
    other_heading: np.ndarray,
    other_speed: np.ndarray,
    other_length: np.ndarray,
    has_conflict: np.ndarray,
    conflict_subject: np.ndarray,
    conflict_other: np.ndarray,
    other_s: np.ndarray,
    config: FeatureConfig,
) -> DecisionInputs:
    """Assemble the state of ``n`` decisions from subjects and (subject, other) pairs.

    Parameters
    ----------
    table, curvature : PathTable and its :func:`path_curvature`
        Paths of the subjects.
    subj_path, subj_s, subj_v, subj_length : ndarray of shape (n,)
        Subject path index, arc length [m], speed [m/s], vehicle length [m].
    v_limit : float or ndarray of shape (n,)
        Speed limit [m/s].
    pair_subject : ndarray of shape (p,), int
        Decision of each (subject, other road user present) pair.
    other_xy, other_heading, other_speed, other_length : ndarray of shape (p, 2) / (p,)
        State of the other road user [m, rad, m/s, m].
    has_conflict, conflict_subject, conflict_other : ndarray of shape (p,)
        Whether the two paths conflict and where (arc on the subject's and the other's
        path [m], from :func:`~isgmt_data.scenes.conflicts.path_conflicts`).
    other_s : ndarray of shape (p,)
        Arc length of the other along its own path [m].
    config : FeatureConfig

    Returns
    -------
    DecisionInputs
    """
    cc, pc = config.candidates, config.partners
    n = len(subj_path)
    reach = cc.max_reach(subj_v)
    v_max = speed_cap(table, curvature, subj_path, subj_s, reach, v_limit, config.a_lat_max)
    d_sub = conflict_subject - subj_s[pair_subject]
    d_oth = conflict_other - other_s
    with np.errstate(invalid="ignore"):
        merging = np.asarray(has_conflict, dtype=bool) & (d_oth > 0.0)
    gap, lead_v, _ = find_leaders(
        table, subj_path, subj_s, subj_length, pair_subject, other_xy, other_heading,
        other_speed, other_length, pc, exclude=merging,
    )
    partners = select_partners(
        n, pair_subject, has_conflict, d_sub, d_oth, other_speed, subj_v, cc.horizon_steps, reach, pc
    )
    remaining = table.lengths[subj_path] - subj_s
    return DecisionInputs(
        v0=np.asarray(subj_v, dtype=np.float64),
        remaining=remaining,
        v_max=v_max,
        leader_gap=gap,
        leader_speed=lead_v,
        partners=partners,
    )


def model_profiles(inputs: DecisionInputs, config: FeatureConfig) -> Profiles:
    """The generated candidate profiles of each decision, shape ``(n, K, H + 1)``."""
    return candidate_profiles(
        inputs.v0, inputs.v_max, inputs.leader_gap, inputs.leader_speed, config.candidates
    )


def score_profiles(
    profiles: Profiles, inputs: DecisionInputs, params: RewardParams, config: FeatureConfig
) -> tuple[np.ndarray, np.ndarray]:
    """R1 and R2 of each candidate: the behaviour model's rewards summed over the horizon.

    Parameters
    ----------
    profiles : Profiles
        Shape ``(n, K, H + 1)``; step 0 is the decision time (not rewarded).
    inputs : DecisionInputs
    params : RewardParams
    config : FeatureConfig

    Returns
    -------
    R1, R2 : ndarray of shape (n, K)
        ``Σ_{i=1..H} r1(v_i, exited_i, collided_i)`` and ``Σ r2(ū_i, collided_i)`` with
        ``ū`` the mean reactive speed of the decision's partners whose speed depends on the
        choice (of all partners when none does; 0 without partner, so R2 is then the same
        for every candidate). ``collided`` covers every partner.
    """
    speed, collided = partner_reaction(profiles.ds, profiles.v, inputs.partners, config.partners)
    # mean over the partners the choice affects: a partner whose speed is the same under
    # every candidate only adds a constant and would dilute the others' differences
    affected = (np.ptp(speed, axis=2) > 1e-9).any(axis=-1) & inputs.partners.valid  # (n, P)
    w = np.where(affected.any(axis=1, keepdims=True), affected, inputs.partners.valid) * 1.0
    u_mean = np.einsum("np,npkh->nkh", w, speed) / np.maximum(w.sum(axis=1), 1.0)[:, None, None]
    rem = inputs.remaining[:, None, None]
    past = profiles.ds >= rem
    exited = past & ~np.concatenate([np.zeros_like(past[..., :1]), past[..., :-1]], axis=-1)
    step = slice(1, None)
    R1 = r1(profiles.v[..., step], exited[..., step], collided[..., step], params).sum(axis=-1)
    R2 = r2(u_mean[..., step], collided[..., step], params).sum(axis=-1)
    return R1, R2


def choice_probabilities(
    R1: np.ndarray, R2: np.ndarray, beta: np.ndarray, lam: float, valid: np.ndarray | None = None
) -> np.ndarray:
    """Boltzmann choice ``p_k ∝ exp(λ·(R1_k + β·R2_k))`` of shape (n, K); β of shape (n,).

    ``valid`` (n, K) bool, optional: candidates that exist (the others get probability 0;
    at least one per row must be valid).
    """
    u = lam * (R1 + np.asarray(beta, dtype=np.float64)[:, None] * R2)
    if valid is not None:
        u = np.where(valid, u, -np.inf)
    u -= u.max(axis=1, keepdims=True)
    p = np.exp(u)
    return p / p.sum(axis=1, keepdims=True)


# ------------------------------------------------------------------ from recordings


def _recording_columns(recording: Any) -> dict[str, np.ndarray]:
    """Track columns of a :class:`~isgmt_data.ingest.Recording` as numpy arrays."""
    return {
        "x": recording.column("xCenter").astype(np.float64),
        "y": recording.column("yCenter").astype(np.float64),
        "heading_deg": recording.column("heading").astype(np.float64),
        "vx": recording.column("xVelocity").astype(np.float64),
        "vy": recording.column("yVelocity").astype(np.float64),
    }


def _track_arc(x: np.ndarray, y: np.ndarray, offsets: np.ndarray, heading: np.ndarray | None = None) -> np.ndarray:
    """Distance along each track [m], restarting at 0 at each track's first row.

    The sum of the distances between consecutive positions; with ``heading`` [rad] a step
    against the heading counts negative. Exact tracks never step backwards, so the sign
    changes nothing there; on a measured track a standing vehicle's positions jitter by
    centimetres every frame, and unsigned steps would add up to metres of travel that
    never happened (≈ 3 m a minute at 5 cm noise), while signed ones cancel.
    """
    dx, dy = np.diff(x), np.diff(y)
    step = np.r_[0.0, np.hypot(dx, dy)]
    if heading is not None and len(x) > 1:
        back = dx * np.cos(heading[1:]) + dy * np.sin(heading[1:]) < 0.0
        step[1:] = np.where(back, -step[1:], step[1:])
    step[offsets[:-1][offsets[:-1] < len(x)]] = 0.0
    c = np.cumsum(step)
    starts = offsets[:-1]
    sizes = np.diff(offsets)
    return c - np.repeat(c[np.minimum(starts, max(len(c) - 1, 0))], sizes)


def _path_points(arc: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """Rows that reach farther along their track than any before them, shape (n_rows,) bool.

    The path of a track is drawn through these: a measured standing vehicle's jitter
    (forwards, backwards) would otherwise make a zig-zag whose length the arc of
    :func:`_track_arc` does not have. Every row of an exact track (its arc never
    decreases) is such a row.
    """
    owner = np.repeat(np.arange(len(sizes)), sizes)
    # one running maximum over all tracks: each track is lifted above the previous ones
    lift = 2.0 * float(np.max(np.abs(arc), initial=0.0)) + 1.0
    a = arc + owner * lift
    return a >= np.maximum.accumulate(a)


def select_vehicles(recording: Any, *, min_path_length: float = 10.0) -> np.ndarray:
    """Tracks whose drivers get a β: motor vehicles that take part in traffic.

    The ingest filters decide class and parking (:func:`isgmt_data.ingest.tracks.select_tracks`:
    cars, vans, trucks, buses; no trailers; not parked, judged by motion rather than by
    first/last frame, since a parked car spans the whole recording); on top, a driver
    must travel at least ``min_path_length`` in total.

    Parameters
    ----------
    recording : Recording
    min_path_length : float
        Minimum distance travelled [m].

    Returns
    -------
    ndarray of shape (n_tracks,), bool
    """
    if recording.n_rows == 0 or recording.n_tracks == 0:
        return np.zeros(recording.n_tracks, dtype=bool)
    from isgmt_data.ingest.tracks import path_length, select_tracks

    sizes = np.diff(np.asarray(recording.track_offsets))
    return select_tracks(recording) & (path_length(recording) >= min_path_length) & (sizes >= 2)


@dataclass
class _Acc:
    r1: list = field(default_factory=list)
    r2: list = field(default_factory=list)
    valid: list = field(default_factory=list)
    vehicle: list = field(default_factory=list)
    residual: list = field(default_factory=list)
    rec: list = field(default_factory=list)
    tid: list = field(default_factory=list)
    cls: list = field(default_factory=list)
    n_veh: int = 0


def recording_decisions(
    recording: Any, config: FeatureConfig, chunk: int = 256
) -> dict[str, np.ndarray]:
    """Decision points of one recording and their candidates' R1/R2.

    Parameters
    ----------
    recording : Recording
    config : FeatureConfig

    Returns
    -------
    dict
        ``r1``, ``r2``, ``valid`` (n_decisions, K) with the chosen candidate (the one
        matching the observed committed stretch) in column 0 and twins marked invalid,
        ``track`` (n_decisions,) position of the vehicle in ``selected``, ``selected``
        (n_selected,) track positions of the selected vehicles, ``n_partners``
        (n_decisions,), ``choice`` (n_decisions,) the chosen candidate's index among the
        generated ones, ``match_error`` (n_decisions,) its distance to the observation
        (largest difference of speed and mean speed over the stretch) [m/s], ``frame`` (n_decisions,) the decision frame,
        ``residual`` (n_decisions, K, 2) each candidate's end speed and mean speed over the
        committed stretch minus the observed ones [m/s], in the order of ``r1``.
    """
    cc, pc = config.candidates, config.partners
    H, M = cc.horizon_steps, cc.commit
    fr = recording.frame_rate
    per_step = fr * DT
    fpc = M * per_step
    if abs(fpc - round(fpc)) > 1e-9:
        raise InputError(
            f"recording {recording.recording_id:02d}: a decision every {M * DT:g} s is not a whole "
            f"number of frames at {fr} Hz; choose commit steps that are"
        )
    fpc = int(round(fpc))
    fph = int(np.ceil(H * per_step))
    v_limit = float(recording.recording_meta.get("speedLimit") or np.nan)
    if not np.isfinite(v_limit) or v_limit <= 0:
        v_limit = DEFAULT_SPEED_LIMIT
    params = RewardParams(v_ref=v_limit)

    sel = np.nonzero(select_vehicles(recording, min_path_length=config.min_path_length))[0]
    empty = {
        "r1": np.zeros((0, cc.n_candidates)), "r2": np.zeros((0, cc.n_candidates)),
        "track": np.zeros(0, np.int64), "selected": sel, "n_partners": np.zeros(0, np.int64),
        "choice": np.zeros(0, np.int64), "match_error": np.zeros(0), "frame": np.zeros(0, np.int64),
        "valid": np.zeros((0, cc.n_candidates), bool), "residual": np.zeros((0, cc.n_candidates, 2)),
    }
    if len(sel) == 0:
        return empty
    cols = _recording_columns(recording)
    off_all = np.asarray(recording.track_offsets)
    start = off_all[sel]
    size = off_all[sel + 1] - start
    rows = np.arange(size.sum()) + np.repeat(start - np.r_[0, np.cumsum(size)[:-1]], size)
    x = cols["x"][rows]
    y = cols["y"][rows]
    spd = np.hypot(cols["vx"][rows], cols["vy"][rows])
    hd = np.deg2rad(cols["heading_deg"][rows])
    off = np.r_[0, np.cumsum(size)]
    arc = _track_arc(x, y, off, hd)
    init = recording.meta_column("initialFrame").astype(np.int64)[sel]
    final = init + size - 1
    length = recording.meta_column("length").astype(np.float64)[sel]
    length = np.where(length > 0, length, 4.5)

    last_frame = int(recording.meta_column("finalFrame").max())
    cut = final >= last_frame
    end_margin_s = 15.0
    ahead = _path_points(arc, size)
    if ahead.all():  # exact tracks
        table = PathTable.from_flat(np.stack([x, y], axis=1), size, config.path_ds)
    else:
        owner = np.repeat(np.arange(len(sel)), size)
        table = PathTable.from_flat(np.stack([x[ahead], y[ahead]], axis=1),
                                    np.bincount(owner[ahead], minlength=len(sel)), config.path_ds)
    curv = path_curvature(table, config.curvature_smoothing)

    # decision points: every M steps from the first frame, where the committed stretch is
    # recorded (the generator's drivers decide on exactly this schedule)
    n_dec = np.maximum((size - 1) // fpc, 0)
    d_track = np.repeat(np.arange(len(sel)), n_dec)
    if len(d_track) == 0:
        return empty
    j = np.arange(len(d_track)) - np.repeat(np.r_[0, np.cumsum(n_dec)[:-1]], n_dec)
    d_local = j * fpc
    d_row = off[d_track] + d_local
    d_frame = init[d_track] + d_local

    # observed end of the committed stretch: M steps = a whole number of frames later
    end_row = d_row + fpc
    obs_v_end = spd[end_row]
    obs_ds_end = arc[end_row] - arc[d_row]
    s0 = arc[d_row]
    v0 = spd[d_row]

    # Road users farther from the subject than it could reach a leader or a partner can
    # be neither (triangle inequality: the conflict point is within reach of both, the
    # leader within leader_range along the path); dropping them up front changes no
    # result and spares their projections (a 1 m slack covers the 2 m resampling)
    t_h = H * DT
    reach_all = cc.max_reach(v0)
    near_subject = np.maximum(pc.clear_dist, reach_all + v0 * pc.claim_time + pc.collision_dist)
    near_leader = pc.leader_range + pc.lane_dist
    slack = 5.0
    cached_keys = np.zeros(0, np.int64)
    cached = (np.zeros(0, bool), np.zeros(0), np.zeros(0))

    out_r1, out_r2, out_tr, out_np, out_ch, out_err, out_fr, out_ok = [], [], [], [], [], [], [], []
    out_res = []
    for c0 in range(0, len(d_track), chunk):
        c = slice(c0, c0 + chunk)
        dt_, df_ = d_track[c], d_frame[c]
        # road users present at each decision frame, among those whose track overlaps the
        # chunk's frames at all (a few dozen of the recording's thousands; same pairs, same order)
        cols = np.flatnonzero((init <= df_.max()) & (final >= df_.min()))
        alive = (init[cols][None, :] <= df_[:, None]) & (final[cols][None, :] >= df_[:, None])
        alive &= cols[None, :] != dt_[:, None]
        ps, po = np.nonzero(alive)
        po = cols[po]
        orow = off[po] + (df_[ps] - init[po])
        srow = d_row[c][ps]
        near_partner = near_subject[c][ps] + pc.conflict_dist + np.maximum(
            pc.clear_dist, np.maximum(spd[orow], pc.u_floor) * t_h + pc.react_margin
        )
        far = np.hypot(x[orow] - x[srow], y[orow] - y[srow]) > np.maximum(near_partner, near_leader) + slack
        ps, po, orow = ps[~far], po[~far], orow[~far]
        # conflicts of the unique (subject, other) path pairs; a subject's decisions are
        # consecutive, so the pairs of the previous chunk are reused, not recomputed
        key = dt_[ps] * len(sel) + po
        ukey, inv = np.unique(key, return_inverse=True)
        pos_c = np.minimum(np.searchsorted(cached_keys, ukey), max(len(cached_keys) - 1, 0))
        known = (cached_keys[pos_c] == ukey) if len(cached_keys) else np.zeros(len(ukey), bool)
        has_u, cs_u, co_u = np.zeros(len(ukey), bool), np.full(len(ukey), np.nan), np.full(len(ukey), np.nan)
        for dst, src in zip((has_u, cs_u, co_u), cached, strict=True):
            dst[known] = src[pos_c[known]]
        new_k = ukey[~known]
        # the chunk's subject paths and their partners' paths, each table cut to the
        # longest of them (the padding of longer paths is never read: same results)
        sub_table = _narrowed(table, dt_)
        if len(new_k):
            fresh = path_conflicts(sub_table, new_k // len(sel), _narrowed(table, new_k % len(sel)), new_k % len(sel),
                                   pc.conflict_dist)
            for dst, src in zip((has_u, cs_u, co_u), fresh, strict=True):
                dst[~known] = src
        cached_keys, cached = ukey, (has_u, cs_u, co_u)
        inputs = decision_inputs(
            sub_table, curv, dt_, s0[c], v0[c], length[dt_], v_limit,
            ps, np.stack([x[orow], y[orow]], axis=1), hd[orow], spd[orow], length[po],
            has_u[inv], cs_u[inv], co_u[inv], arc[orow], config,
        )
        prof = model_profiles(inputs, config)
        # keep only decisions where no candidate could leave the scene (state-based)
        reach = prof.ds[:, :, -1].max(axis=1)
        keep = reach < inputs.remaining - 1e-6
        # a track cut by the end of the recording stops before its real path does: keep
        # a decision only if the path is known beyond any conflict it could claim, and
        # drop the last seconds, where the partners' paths are cut too
        lookahead = v0[c] * pc.claim_time + pc.clear_dist + pc.collision_dist
        keep &= ~cut[dt_] | (reach + lookahead < inputs.remaining)
        keep &= df_ <= last_frame - fph - int(round(end_margin_s * fr))
        if not keep.any():
            continue
        inputs = _subset(inputs, keep)
        prof = Profiles(prof.v[keep], prof.ds[keep])
        ok = distinct_prefixes(prof, M, cc.prefix_tol)
        choice, err = match_prefix(prof, ok, obs_v_end[c][keep], obs_ds_end[c][keep], M)
        # every candidate's miss of the observed stretch (the estimator's observation model)
        obs = np.stack([obs_v_end[c][keep], obs_ds_end[c][keep] / (M * DT)], axis=-1)
        R1, R2 = score_profiles(prof, inputs, params, config)
        res = _committed_end(prof, M) - obs[:, None, :]
        R1, R2, ok, res_v, res_m = chosen_first(choice, R1, R2, ok, res[..., 0], res[..., 1])
        out_res.append(np.stack([res_v, res_m], axis=-1))
        out_r1.append(R1)
        out_r2.append(R2)
        out_ok.append(ok)
        out_tr.append(dt_[keep])
        out_np.append(inputs.partners.n_partners)
        out_ch.append(choice)
        out_err.append(err)
        out_fr.append(df_[keep])
    if not out_r1:
        return empty
    return {
        "r1": np.concatenate(out_r1), "r2": np.concatenate(out_r2),
        "track": np.concatenate(out_tr), "selected": sel,
        "n_partners": np.concatenate(out_np), "choice": np.concatenate(out_ch),
        "match_error": np.concatenate(out_err), "frame": np.concatenate(out_fr),
        "valid": np.concatenate(out_ok), "residual": np.concatenate(out_res),
    }


def _narrowed(table: PathTable, paths: np.ndarray) -> PathTable:
    """``table`` cut to the grid points the paths ``paths`` use, plus two.

    Projections and conflict profiles cost in proportion to the table's width, which the
    recording's longest path sets. Past a path's last real point its row only repeats
    that point (segments of zero length, skipped), so a table two points wider than the
    longest of ``paths`` gives bit-identical lookups on them (the two spare points keep
    :meth:`PathTable.position` on the same segment at a path's very end).
    """
    if len(paths) == 0:
        return table
    w = min(table.xy.shape[1], int(table.n_points[np.asarray(paths)].max()) + 2)
    if w == table.xy.shape[1]:
        return table
    return PathTable(ds=table.ds, xy=table.xy[:, :w], yaw=table.yaw[:, :w], lengths=table.lengths)


def _subset(inputs: DecisionInputs, keep: np.ndarray) -> DecisionInputs:
    p = inputs.partners
    return DecisionInputs(
        v0=inputs.v0[keep], remaining=inputs.remaining[keep], v_max=inputs.v_max[keep],
        leader_gap=inputs.leader_gap[keep], leader_speed=inputs.leader_speed[keep],
        partners=PartnerState(p.valid[keep], p.d_subject[keep], p.d_partner[keep], p.speed[keep], p.pair[keep]),
    )


def _recording_part(rec: Any, cfg: FeatureConfig) -> dict[str, Any]:
    """One recording's decisions with the ids and classes of its selected vehicles."""
    res = recording_decisions(rec, cfg)
    sel = res["selected"]
    return {**res, "recording_id": int(rec.recording_id),
            "track_id": rec.meta_column("trackId").astype(np.int64)[sel],
            "vehicle_class": np.asarray(rec.meta_column("class")).astype(str)[sel].astype(object)}


def _recording_parts(recordings: list[Any], cfg: FeatureConfig, workers: int) -> Iterator[dict[str, Any]]:
    """:func:`_recording_part` of each recording, in order: inline, or over a process pool."""
    from isgmt_data._pool import can_spawn

    if workers == 1 or len(recordings) < 2 or not can_spawn():
        for rec in recordings:
            yield _recording_part(rec, cfg)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    # spawn: a fork would copy whatever threads and locks the caller holds
    with ProcessPoolExecutor(min(workers, len(recordings)), mp_context=mp.get_context("spawn")) as pool:
        yield from pool.map(_recording_part, recordings, [cfg] * len(recordings))


def build_features(
    recordings: Iterable[Any] | Any,
    *,
    horizon_s: float | None = None,
    n_candidates: int | None = None,
    config: FeatureConfig | None = None,
    progress: Callable[[int], None] | None = None,
    workers: int = 1,
) -> DecisionFeatures:
    """Decision features of every selected vehicle of the recordings.

    Parameters
    ----------
    recordings : Recording or iterable of Recording
    horizon_s : float, optional
        Decision horizon [s] (default 2.0: 20 steps of DT; must be a whole number of
        frames).
    n_candidates : int, optional
        Candidates per decision (default 17).
    config : FeatureConfig, optional
        The full model configuration (``horizon_s`` / ``n_candidates`` override it).
    progress : callable, optional
        Called with 1 after each recording (e.g. a progress bar's advance).
    workers : int, default 1
        Processes that compute recordings in parallel (a spawn-started pool; each
        recording's decisions are independent of the others'). The result does not depend
        on it: recordings are put together in their given order.

    Returns
    -------
    DecisionFeatures
        One entry per selected vehicle (``vehicle_class``, ``track_id``,
        ``recording_id``), also vehicles without any decision (they have 0 decisions
        and are not identifiable); candidate 0 of every decision is the candidate the trajectory shows was chosen.
    """
    cfg = (config or FeatureConfig()).with_horizon(horizon_s, n_candidates)
    if hasattr(recordings, "tracks_meta"):
        recordings = [recordings]
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"workers must be an integer >= 1, got {workers!r}")
    acc = _Acc()
    n_rec = 0
    for part in _recording_parts(list(recordings), cfg, workers):
        n_rec += 1
        sel = part["selected"]
        acc.r1.append(part["r1"])
        acc.r2.append(part["r2"])
        acc.valid.append(part["valid"])
        acc.residual.append(part["residual"])
        acc.vehicle.append(part["track"] + acc.n_veh)
        acc.rec.append(np.full(len(sel), part["recording_id"], dtype=np.int64))
        acc.tid.append(part["track_id"])
        acc.cls.append(part["vehicle_class"])
        acc.n_veh += len(sel)
        if progress is not None:
            progress(1)
    if n_rec == 0:
        raise InputError("build_features needs at least one recording")
    K = cfg.candidates.n_candidates
    r1a = np.concatenate(acc.r1) if acc.r1 else np.zeros((0, K))
    r2a = np.concatenate(acc.r2) if acc.r2 else np.zeros((0, K))
    oka = np.concatenate(acc.valid) if acc.valid else np.zeros((0, K), bool)
    res = np.concatenate(acc.residual) if acc.residual else np.zeros((0, K, 2))
    veh = np.concatenate(acc.vehicle).astype(np.int64)
    order = np.argsort(veh, kind="stable")
    return DecisionFeatures(
        r1=r1a[order],
        r2=r2a[order],
        valid=oka[order],
        vehicle=veh[order],
        recording_id=np.concatenate(acc.rec),
        track_id=np.concatenate(acc.tid),
        vehicle_class=np.concatenate(acc.cls) if acc.cls else np.zeros(0, object),
        settings=cfg.settings(),
        residual=res[order],
    )
