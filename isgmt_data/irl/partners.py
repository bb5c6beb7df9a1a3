"""Partner behaviour: who interacts with the subject, and how they react to a candidate.

Everything here works on *states on paths* (arc length [m], speed [m/s]) and on the
paths' geometry (:class:`~isgmt_data.scenes.geometry.PathTable`, conflict points from
:func:`~isgmt_data.scenes.conflicts.path_conflicts`); it never needs a map. The IRL uses
each recorded track as its own path, the synthetic generator uses the scene's route
centre lines; both call the same functions, so the partners, conflict points and
reactions the IRL sees are those the synthetic drivers acted on.

- :func:`find_leaders`: the nearest road user ahead on the subject's lane.
- :func:`select_partners`: conflicting road users that can meet the subject within the
  horizon (at most ``max_partners``, most urgent first).
- :func:`partner_reaction`: each partner propagated at constant speed but braking (the
  IDM, :func:`isgmt_data.idm.idm_acceleration`) toward the conflict point while the
  subject's candidate occupies it, and the collision flag (both near the conflict point
  at the same step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from isgmt_data.behaviour import DT
from isgmt_data.scenes.geometry import PathTable


@dataclass(frozen=True)
class PartnerConfig:
    """Partner selection and reaction model (shared by generator and IRL).

    Attributes
    ----------
    conflict_dist : float
        Two paths conflict where they come closer than this [m] (< a lane width, so
        parallel lanes never conflict).
    lane_dist : float
        A road user is on the subject's lane when its centre is within this of the
        subject's path [m] and its heading within ``lane_heading_deg``.
    lane_heading_deg : float
        Heading tolerance for the same lane [deg].
    leader_range : float
        Leaders farther ahead than this are ignored [m].
    max_partners : int
        At most this many partners per decision (most urgent first).
    react_margin : float
        A partner is selected when it can reach the conflict point within the horizon at
        its current speed plus this distance [m].
    idm_accel, idm_decel, idm_s0, idm_time_headway, b_max : float
        Partner's IDM braking toward the conflict point
        (:func:`isgmt_data.idm.idm_acceleration`): max acceleration [m/s²], comfortable
        deceleration [m/s²], jam gap [m], time headway [s], braking limit [m/s²].
    u_floor : float
        Partners slower than this [m/s] (e.g. waiting at a give-way line) are predicted to
        move off toward this speed when nobody claims the conflict point.
    free_accel : float
        Acceleration of a partner driving freely toward its desired speed [m/s²]: the
        candidates' ``a_acc``, so that two drivers waiting at one conflict point agree
        on who gets there first (otherwise both may wait for the other forever).
    claim_time : float
        A candidate claims the conflict point when the subject gets there before the
        partner (partner at constant speed) and within the horizon plus this [s]; the
        partner then brakes for it until the subject is ``clear_dist`` past it.
    claim_margin : float
        The subject must get there at least this much earlier than the partner to claim
        the point [s] (a driver does not cut in a hair's breadth ahead).
    clear_dist : float
        Distance past the conflict point at which the subject has cleared it [m].
    collision_dist : float
        Collision when subject and partner are both within this of the conflict point at
        the same step [m].
    collision_soft : float
        Half-width of the ramp that makes the collision a degree in [0, 1] instead of a
        switch [m]: 1 when the larger of the two distances to the conflict point is below
        ``collision_dist − collision_soft``, 0 above ``collision_dist + collision_soft``,
        linear between (0 gives the hard switch). Rewards then move continuously with the
        state, so the centimetres by which a recording differs from the model's state
        (rounding, resampling) cannot turn a clear pass into a full collision.
    claim_soft : float
        Width of the ramps that make claiming a degree [s]: the weight of the partner's
        braking for the subject goes from 0 to 1 as the subject's lead over the partner
        grows from ``claim_margin − claim_soft/2`` to ``claim_margin + claim_soft/2`` (and
        likewise at the end of the claim window); 0 gives the hard switch.
    caution_time : float
        A partner already driving (speed >= ``u_floor``) is cautious toward a yielding
        candidate too: it brakes for the conflict point with its IDM interaction scaled
        by ``exp(−lag / caution_time)``, ``lag`` [s] being how much later than the partner
        the subject would get there. The partner's loss then grows smoothly as the
        subject presses on, so the best candidate moves continuously with β instead of
        jumping at a single go/yield switch. 0 disables caution.
    """

    conflict_dist: float = 1.5
    lane_dist: float = 1.5
    lane_heading_deg: float = 45.0
    leader_range: float = 80.0
    max_partners: int = 3
    react_margin: float = 15.0
    idm_accel: float = 3.0
    idm_decel: float = 2.0
    idm_s0: float = 3.0
    idm_time_headway: float = 1.5
    b_max: float = 8.0
    u_floor: float = 5.0
    free_accel: float = 2.0
    claim_time: float = 1.0
    claim_margin: float = 0.0
    clear_dist: float = 6.0
    collision_dist: float = 2.5
    collision_soft: float = 1.0
    claim_soft: float = 0.2
    caution_time: float = 1.0


# ----------------------------------------------------------------------------- states


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def find_leaders(
    table: PathTable,
    subj_path: np.ndarray,
    subj_s: np.ndarray,
    subj_length: np.ndarray,
    pair_subject: np.ndarray,
    other_xy: np.ndarray,
    other_heading: np.ndarray,
    other_speed: np.ndarray,
    other_length: np.ndarray,
    config: PartnerConfig | None = None,
    exclude: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest road user ahead on each subject's lane.

    A road user is ahead when it projects ahead of the subject onto the subject's path,
    near it and heading along it, and the subject is behind it along its own heading
    (so that two vehicles side by side on converging lanes never lead each other).

    Parameters
    ----------
    table : PathTable
        Paths of the subjects.
    subj_path, subj_s, subj_length : ndarray of shape (n,)
        Path index, arc length [m] and length [m] of each subject.
    pair_subject : ndarray of shape (p,), int
        Subject of each (subject, other) pair.
    other_xy : ndarray of shape (p, 2)
        Position of the other road user [m].
    other_heading : ndarray of shape (p,)
        Its heading [rad].
    other_speed, other_length : ndarray of shape (p,)
        Its speed [m/s] and length [m].
    exclude : ndarray of shape (p,), bool, optional
        Pairs that cannot be leaders (a merging road user that has not reached the
        merge point yet is a partner, not a leader: otherwise two vehicles side by side
        before a merge would each wait behind the other).

    Returns
    -------
    gap : ndarray of shape (n,)
        Bumper-to-bumper gap to the leader [m], ``inf`` without leader.
    speed : ndarray of shape (n,)
        Leader speed [m/s] (0 without leader).
    is_leader : ndarray of shape (p,), bool
        Which pair is the leader of its subject.
    """
    cfg = config or PartnerConfig()
    n = len(subj_path)
    p = len(pair_subject)
    gap = np.full(n, np.inf)
    speed = np.zeros(n)
    is_leader = np.zeros(p, dtype=bool)
    if p == 0:
        return gap, speed, is_leader
    # Only road users within leader_range + lane_dist of the subject can be its leader
    # (the path between s and s + leader_range stays within leader_range of the subject's
    # point), so only they are projected: the same result for a fraction of the work.
    here = table.position(subj_path[pair_subject], subj_s[pair_subject])
    near = np.hypot(other_xy[:, 0] - here[:, 0], other_xy[:, 1] - here[:, 1]) < cfg.leader_range + cfg.lane_dist + 1e-6
    if exclude is not None:
        near &= ~np.asarray(exclude, dtype=bool)
    idx = np.nonzero(near)[0]
    ok = np.zeros(p, dtype=bool)
    ahead = np.zeros(p)
    if len(idx):
        s, off, hd = table.project(subj_path[pair_subject[idx]], other_xy[idx])
        ahead[idx] = s - subj_s[pair_subject[idx]]
        # ... and the subject is behind it in its own heading: on converging lanes two
        # vehicles side by side each project ahead onto the other's path, and as each
        # other's leaders they would wait for each other for good
        rel = other_xy[idx] - here[idx]
        behind_it = rel[:, 0] * np.cos(other_heading[idx]) + rel[:, 1] * np.sin(other_heading[idx]) > 0.0
        ok[idx] = (
            (np.abs(off) < cfg.lane_dist)
            & (np.abs(_wrap(other_heading[idx] - hd)) < np.deg2rad(cfg.lane_heading_deg))
            & (ahead[idx] > 0.0)
            & (ahead[idx] < cfg.leader_range)
            & behind_it
        )
    g = ahead - 0.5 * (subj_length[pair_subject] + other_length)
    cand = np.nonzero(ok)[0]
    if len(cand):
        order = cand[np.lexsort((g[cand], pair_subject[cand]))]
        first = np.r_[True, pair_subject[order][1:] != pair_subject[order][:-1]]
        lead = order[first]
        gap[pair_subject[lead]] = np.maximum(g[lead], 0.0)
        speed[pair_subject[lead]] = other_speed[lead]
        is_leader[lead] = True
    return gap, speed, is_leader


@dataclass(frozen=True)
class PartnerState:
    """Partners of ``n`` decisions, padded to ``P`` per decision.

    Attributes
    ----------
    valid : ndarray of shape (n, P), bool
    d_subject : ndarray of shape (n, P)
        Distance of the subject to the conflict point along its path at the decision [m].
    d_partner : ndarray of shape (n, P)
        Distance of the partner to the conflict point along its path [m].
    speed : ndarray of shape (n, P)
        Partner speed at the decision [m/s].
    pair : ndarray of shape (n, P), int64
        Index of the (subject, other) pair each partner came from (−1 where invalid).
    """

    valid: np.ndarray
    d_subject: np.ndarray
    d_partner: np.ndarray
    speed: np.ndarray
    pair: np.ndarray

    @property
    def n_partners(self) -> np.ndarray:
        """Number of partners of each decision, shape (n,)."""
        return self.valid.sum(axis=1)


def select_partners(
    n: int,
    pair_subject: np.ndarray,
    has_conflict: np.ndarray,
    d_subject: np.ndarray,
    d_partner: np.ndarray,
    partner_speed: np.ndarray,
    subj_speed: np.ndarray,
    horizon_steps: int,
    max_reach: np.ndarray,
    config: PartnerConfig | None = None,
) -> PartnerState:
    """Conflicting road users that can meet the subject within the horizon.

    A pair is a partner when the paths conflict, neither has cleared the conflict point
    by more than ``clear_dist``, the subject can reach it within the horizon
    (``d_subject < max_reach + v·claim_time + collision_dist``) and so can the partner at
    its current speed (``d_partner < max(u, u_floor)·horizon + react_margin``). At most
    ``max_partners`` per decision, smallest partner time to the conflict first.

    Parameters
    ----------
    n : int
        Number of decisions.
    pair_subject : ndarray of shape (p,), int
        Decision of each (subject, other) pair.
    has_conflict, d_subject, d_partner, partner_speed : ndarray of shape (p,)
        Conflict flag and distances to the conflict point [m] of subject and other,
        other's speed [m/s].
    subj_speed, max_reach : ndarray of shape (n,)
        Subject speed [m/s] and the farthest distance any of its candidates covers [m].
    horizon_steps : int

    Returns
    -------
    PartnerState
    """
    cfg = config or PartnerConfig()
    P = cfg.max_partners
    t_h = horizon_steps * DT
    ps = np.asarray(pair_subject, dtype=np.int64)
    ok = np.asarray(has_conflict, dtype=bool).copy()
    with np.errstate(invalid="ignore"):
        ok &= d_subject > -cfg.clear_dist
        ok &= d_partner > -cfg.clear_dist
        ok &= d_subject < max_reach[ps] + subj_speed[ps] * cfg.claim_time + cfg.collision_dist
        ok &= d_partner < np.maximum(partner_speed, cfg.u_floor) * t_h + cfg.react_margin
    idx = np.nonzero(ok)[0]
    valid = np.zeros((n, P), dtype=bool)
    dsub = np.zeros((n, P))
    dpar = np.zeros((n, P))
    spd = np.zeros((n, P))
    pair = np.full((n, P), -1, dtype=np.int64)
    if len(idx):
        ttc = d_partner[idx] / np.maximum(partner_speed[idx], 0.5)
        order = idx[np.lexsort((ttc, ps[idx]))]
        subj = ps[order]
        first = np.r_[0, np.nonzero(subj[1:] != subj[:-1])[0] + 1]
        rank = np.arange(len(order)) - np.repeat(first, np.diff(np.r_[first, len(order)]))
        keep = rank < P
        order, subj, rank = order[keep], subj[keep], rank[keep]
        valid[subj, rank] = True
        dsub[subj, rank] = d_subject[order]
        dpar[subj, rank] = d_partner[order]
        spd[subj, rank] = partner_speed[order]
        pair[subj, rank] = order
    return PartnerState(valid=valid, d_subject=dsub, d_partner=dpar, speed=spd, pair=pair)


def partner_reaction(
    ds: np.ndarray, v: np.ndarray, partners: PartnerState, config: PartnerConfig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Reactive partner speeds under each candidate and the collision flags.

    Each partner drives IDM with desired speed ``max(u0, u_floor)`` (so a moving partner
    keeps its speed: the free term vanishes at ``u0``), plus a standing obstacle at the
    conflict point when the subject's candidate claims it (gets there first: its arrival
    time, extrapolated at the final speed beyond the horizon, is before the partner's when
    driving freely, and within the horizon plus ``claim_time``), until the subject is
    ``clear_dist`` past it or the partner has reached it. Toward a candidate that yields,
    a moving partner brakes for the same obstacle with the interaction scaled by
    ``exp(−lag / caution_time)`` (``lag``: how much later than the partner the subject
    arrives). A collision is both being within ``collision_dist`` of the conflict point
    at the same step, softened into a degree by ``collision_soft``: per partner the
    closeness ``o_i = clip((collision_dist + soft − max(|d_s|, |d_p|)) / (2·soft), 0, 1)``,
    its running maximum over steps minus its value at the decision time (contact that
    already exists is not the candidate's doing), the largest over partners; the step's
    collision is the increase of that degree, so the steps sum to at most 1.

    Parameters
    ----------
    ds, v : ndarray of shape (n, K, H + 1)
        Subject's candidate profiles (distance since the decision [m], speed [m/s]).
    partners : PartnerState
        ``P`` partners per decision.

    Returns
    -------
    speed : ndarray of shape (n, P, K, H + 1)
        Partner speed [m/s] at each step under each candidate (0 for invalid partners).
    collided : ndarray of shape (n, K, H + 1), float
        Collision degree added at each step (in [0, 1], summing to at most 1 over the
        horizon; with ``collision_soft = 0`` it is 1 at the first step of a collision).
    """
    cfg = config or PartnerConfig()
    ds = np.ascontiguousarray(ds, dtype=np.float64)
    v = np.ascontiguousarray(v, dtype=np.float64)
    n, K, H1 = ds.shape
    P = partners.valid.shape[1]
    speed = np.zeros((n, P, K, H1))
    collided = np.zeros((n, K, H1))
    if n == 0 or K == 0:
        return speed, collided
    from isgmt_data.irl._reaction_kernel import reaction_kernel  # numba: imported on first use

    reaction_kernel(
        ds, v,
        np.ascontiguousarray(partners.valid, dtype=np.bool_),
        np.ascontiguousarray(partners.speed, dtype=np.float64),
        np.ascontiguousarray(partners.d_subject, dtype=np.float64),
        np.ascontiguousarray(partners.d_partner, dtype=np.float64),
        float(DT), float(cfg.idm_accel), float(cfg.idm_decel), float(cfg.idm_s0),
        float(cfg.idm_time_headway), float(cfg.free_accel), float(cfg.b_max), float(cfg.u_floor),
        float(cfg.claim_time), float(cfg.claim_margin), float(cfg.claim_soft), float(cfg.clear_dist),
        float(cfg.collision_dist), float(cfg.collision_soft), float(cfg.caution_time),
        speed, collided,
    )
    return speed, collided
