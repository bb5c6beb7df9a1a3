"""The compiled partner reaction against the NumPy implementation it replaced.

``partner_reaction`` is shared by the synthetic drivers and the IRL; its loop-nest kernel
(issue 13: extract of one hour < 60 s) must compute what the array version computed.
The reference below is that version, verbatim (commit 989ec86), run on random states
that exercise claiming, caution, collisions, stopped partners and invalid slots.
"""

from __future__ import annotations

import numpy as np
import pytest

from isgmt_data.behaviour import DT
from isgmt_data.idm import idm_acceleration
from isgmt_data.irl.candidates import CandidateConfig, candidate_profiles
from isgmt_data.irl.partners import PartnerConfig, PartnerState, partner_reaction


def _reference(
    ds: np.ndarray, v: np.ndarray, partners: PartnerState, config: PartnerConfig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``partner_reaction`` as it was before the kernel (its docstring says what it computes)."""
    cfg = config or PartnerConfig()
    n, K, H1 = ds.shape
    P = partners.valid.shape[1]
    valid = partners.valid[:, :, None]  # (n, P, 1)
    u0 = np.broadcast_to(partners.speed[:, :, None], (n, P, K)).copy()
    u_des = np.maximum(u0, cfg.u_floor)
    # free driving at the candidates' acceleration, braking at the IDM's
    idm = dict(
        accel=cfg.idm_accel, decel=cfg.idm_decel, s0=cfg.idm_s0,
        time_headway=cfg.idm_time_headway, free_accel=cfg.free_accel,
    )
    pos = np.zeros((n, P, K))  # partner distance travelled
    speed = np.zeros((n, P, K, H1))
    speed[..., 0] = u0
    coll_any = np.zeros((n, K, H1))
    degree = np.zeros((n, K))
    d_s0 = partners.d_subject[:, :, None]
    d_p0 = partners.d_partner[:, :, None]
    u = u0
    # Who goes first under each candidate: the subject's arrival time at the conflict
    # point (within the horizon, else extrapolated at its final speed) against the
    # partner's at constant speed. A candidate that gets there first claims the point.
    t_h = (H1 - 1) * DT
    reach_step = ds[:, None, :, :] >= d_s0[..., None]  # (n, P, K, H+1)
    reached = reach_step.any(axis=-1)
    # arrival time interpolated inside its step, so that it moves continuously with the state
    i_hit = np.argmax(reach_step, axis=-1)
    ds_p = ds[:, None, :, :]  # take_along_axis broadcasts it over the partners
    d_hi = np.take_along_axis(ds_p, i_hit[..., None], axis=-1)[..., 0]
    d_lo = np.take_along_axis(ds_p, np.maximum(i_hit - 1, 0)[..., None], axis=-1)[..., 0]
    frac = np.where(i_hit > 0, (d_s0 - d_lo) / np.maximum(d_hi - d_lo, 1e-9), 0.0)
    t_reach = (np.maximum(i_hit - 1, 0) + np.clip(frac, 0.0, 1.0)) * DT
    t_extra = t_h + (d_s0 - ds[:, None, :, -1]) / np.maximum(v[:, None, :, -1], 0.5)
    t_sub = np.where(reached, t_reach, t_extra)
    # the partner's own arrival: free IDM toward max(u0, u_floor), no obstacle
    uf = partners.speed.copy()
    uf_des = np.maximum(uf, cfg.u_floor)
    pf = np.zeros_like(uf)
    t_par = np.full(uf.shape, np.inf)
    for i in range(1, H1):
        a = idm_acceleration(uf, uf_des, np.inf, 0.0, interaction_weight=0.0, **idm)
        un = np.maximum(uf + a * DT, 0.0)
        pf = pf + 0.5 * (uf + un) * DT
        uf = un
        t_par = np.where(np.isinf(t_par) & (pf >= partners.d_partner), i * DT, t_par)
    t_par = np.where(
        np.isinf(t_par), t_h + (partners.d_partner - pf) / np.maximum(uf, 0.1), t_par
    )[..., None]
    # Claiming is a degree too (ramps of claim_soft seconds around both time limits), so a
    # hair's breadth in arrival time cannot switch a partner between braking and not.
    if cfg.claim_soft > 0:
        ramp = lambda x: np.clip(x / cfg.claim_soft + 0.5, 0.0, 1.0)  # noqa: E731
        claim_w = ramp(t_par - t_sub - cfg.claim_margin) * ramp(t_h + cfg.claim_time - t_sub)
    else:
        claim_w = ((t_sub + cfg.claim_margin <= t_par) & (t_sub < t_h + cfg.claim_time)) * 1.0
    claim_w = claim_w * ((d_s0 > -cfg.clear_dist) & (d_p0 > 0.0))
    # A yielding candidate still makes the partner cautious: the shorter the time by
    # which the subject would arrive after it, the harder the partner brakes
    # (weight exp(−gap / caution_time)), so the partner's loss grows smoothly as the
    # subject presses on and the optimal candidate moves continuously with β.
    if cfg.caution_time > 0:
        lag = np.maximum(t_sub - t_par, 0.0)
        # Only a partner already driving (at least u_floor) is made cautious: one that
        # waits at the conflict point would otherwise wait for a subject that waits for
        # it (a deadlock of two polite drivers).
        moving = (partners.speed >= cfg.u_floor)[..., None]
        cautious = moving & (d_s0 > -cfg.clear_dist) & (d_p0 > 0.0)
        weight = np.maximum(claim_w, np.exp(-lag / cfg.caution_time) * cautious)
    else:
        weight = claim_w
    claim = weight > 0.0
    for i in range(H1):
        d_s = d_s0 - ds[:, None, :, i]  # (n, P, K)
        d_p = d_p0 - pos
        gap = np.maximum(np.abs(d_s), np.abs(d_p))
        if cfg.collision_soft > 0:
            close = np.clip((cfg.collision_dist + cfg.collision_soft - gap) / (2.0 * cfg.collision_soft), 0.0, 1.0)
        else:
            close = (gap < cfg.collision_dist) * 1.0
        close = close * valid
        if i == 0:
            # already that close at the decision time: not the candidate's doing (and
            # penalising every way out would keep the two stuck on each other)
            close0 = close
            run = close
        else:
            run = np.maximum(run, close)
            new_degree = np.maximum((run - close0).max(axis=1), degree)
            coll_any[:, :, i] = new_degree - degree
            degree = new_degree
        if i == H1 - 1:
            break
        occupied = claim & (d_s > -cfg.clear_dist) & (d_p > 0.0)
        # the claimed conflict point is a standing obstacle, braked for to the degree claimed
        a = idm_acceleration(u, u_des, d_p, 0.0, interaction_weight=np.where(occupied, weight, 0.0), **idm)
        a = np.maximum(a, -cfg.b_max)
        u_new = np.maximum(u + a * DT, 0.0)
        pos = pos + 0.5 * (u + u_new) * DT
        u = u_new
        speed[..., i + 1] = u
    speed *= valid[..., None]
    return speed, coll_any


def _random_state(rng: np.random.Generator, n: int, P: int = 3):
    cc = CandidateConfig()
    v0 = rng.uniform(0.0, 15.0, n)
    v0[: n // 10] = 0.0  # standing subjects
    prof = candidate_profiles(v0, np.full(n, 14.0), np.full(n, np.inf), np.zeros(n), cc)
    valid = rng.random((n, P)) < 0.7
    d_sub = rng.uniform(-8.0, 40.0, (n, P))
    d_par = rng.uniform(-8.0, 40.0, (n, P))
    spd = rng.uniform(0.0, 15.0, (n, P))
    spd[rng.random((n, P)) < 0.2] = 0.0  # waiting partners
    close = rng.random((n, P)) < 0.15  # already in contact at the decision time
    d_sub[close] = rng.uniform(-2.0, 2.0, close.sum())
    d_par[close] = rng.uniform(-2.0, 2.0, close.sum())
    part = PartnerState(valid, d_sub * valid, d_par * valid, spd * valid,
                        np.where(valid, np.arange(n * P).reshape(n, P), -1))
    return prof, part


@pytest.mark.parametrize(
    "config",
    [
        PartnerConfig(),
        PartnerConfig(caution_time=0.0),
        PartnerConfig(claim_soft=0.0, collision_soft=0.0),
        PartnerConfig(u_floor=0.0, claim_margin=0.3),
    ],
    ids=["default", "no-caution", "hard-switches", "no-floor"],
)
def test_kernel_equals_the_array_version(config):
    rng = np.random.default_rng(13)
    prof, part = _random_state(rng, 400)
    speed, coll = partner_reaction(prof.ds, prof.v, part, config)
    ref_speed, ref_coll = _reference(prof.ds, prof.v, part, config)
    assert speed.shape == ref_speed.shape and coll.shape == ref_coll.shape
    np.testing.assert_allclose(speed, ref_speed, rtol=0, atol=1e-9)
    np.testing.assert_allclose(coll, ref_coll, rtol=0, atol=1e-9)
    # the states are not trivial: partners brake, collisions happen
    assert (ref_speed[..., -1] < ref_speed[..., 0] - 1.0).any()
    assert (ref_coll > 0).any()


def test_kernel_handles_no_decisions():
    part = PartnerState(np.zeros((0, 3), bool), np.zeros((0, 3)), np.zeros((0, 3)),
                        np.zeros((0, 3)), np.zeros((0, 3), np.int64))
    speed, coll = partner_reaction(np.zeros((0, 17, 21)), np.zeros((0, 17, 21)), part)
    assert speed.shape == (0, 3, 17, 21) and coll.shape == (0, 17, 21)
