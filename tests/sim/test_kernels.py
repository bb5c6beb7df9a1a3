"""The compiled step kernels against direct per-pair references."""

from __future__ import annotations

import numpy as np
import pytest

from isgmt_data.behaviour import BETA_MIN
from isgmt_train.sim import core, social
from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.dynamics import FREE_GAP, leaders

f32 = np.float32


def _states(scenario, n_worlds=16, steps=120, every=20, seed=8, **options):
    """Mid-episode states of a short rollout (both β modes mixed: per-vehicle βs)."""
    cfg = SimConfig.from_kwargs(scenario=scenario, beta="uniform:-1,3", beta_mode="vehicle", **options)
    st = core.reset(cfg, seed=seed, n_worlds=n_worlds)
    rng = np.random.default_rng(seed)
    for k in range(1, steps + 1):
        st, _, term, trunc, _ = core.step(st, rng.integers(0, 3, n_worlds))
        st = core.reset_worlds(st, term | trunc)
        if k % every == 0:
            yield st


def _leaders_reference(st, length):
    """The leader rule pair by pair, in the tables' float32 (ties: last (segment, slot) wins).

    With ``diverge_leaders`` a segment's ends run on by the pair's clearance (0 elsewhere).
    """
    lay = st.layout
    cfg = st.config
    ext = (lay.diverge_clearance(cfg.vehicle_length, cfg.vehicle_width) if cfg.diverge_leaders
           else np.zeros(lay.share_ok.shape))
    gap = np.full(st.s.shape, FREE_GAP)
    v_lead = st.v.copy()
    for w, i in zip(*np.nonzero(st.valid), strict=True):
        best, vl = f32(FREE_GAP), st.v[w, i]
        si = f32(st.s[w, i])
        for k in range(lay.share_ok.shape[2]):
            for j in np.flatnonzero(st.valid[w]):
                a, b = st.route[w, i], st.route[w, j]
                if j == i or not lay.share_ok[a, b, k]:
                    continue
                sj = f32(st.s[w, j])
                a0, a1, b0, b1 = (f32(getattr(lay, f"share_{c}")[a, b, k]) for c in ("a0", "a1", "b0", "b1"))
                e = f32(ext[a, b, k])
                proj = sj - b0 + a0
                if b0 <= sj <= b1 + e and si <= a1 + e and proj > si:
                    g = min(proj - si - f32(length), f32(FREE_GAP))
                    if g <= best:
                        best, vl = g, st.v[w, j]
        if best < FREE_GAP:
            gap[w, i], v_lead[w, i] = float(best), vl
    return gap, v_lead


def _time_to_cover(d, v, v_des, a):
    v_top = max(max(v_des, v), f32(0.5))
    t_acc = (v_top - v) / a
    d_acc = f32(0.5) * (v + v_top) * t_acc
    if d <= d_acc:
        return (np.sqrt(v * v + f32(2.0) * a * max(d, f32(0.0))) - v) / a
    return t_acc + (d - d_acc) / v_top


def _stop_gaps_reference(st):
    """Gap acceptance pair by pair (the rule of ``social``'s docstring), float32 like the tables."""
    cfg, lay = st.config, st.layout
    half = f32(0.5 * cfg.vehicle_length)
    last_lo, last_hi = lay.flat["last_zone_lo"], lay.flat["last_zone_hi"]
    out = np.full(st.s.shape, np.inf)
    for w in range(st.n_worlds):
        for i in range(1, st.n_vehicles):
            ri = st.route[w, i]
            if not (st.valid[w, i] and st.s[w, i] + 0.5 * cfg.vehicle_length < last_lo[ri]):
                continue
            beta = 0.0 if np.isnan(st.beta[w, i]) else st.beta[w, i]
            brake = min(max(cfg.commit_decel_min + cfg.commit_decel_slope * (beta - BETA_MIN),
                            cfg.commit_decel_min), cfg.max_brake)
            tau = f32(cfg.gap_base + cfg.gap_slope * (beta - BETA_MIN))
            stop_i = f32(st.v[w, i] ** 2 / (2.0 * brake))
            si, vi, vd, ai = (f32(q[w, i]) for q in (st.s, st.v, st.v_des, st.idm_accel))
            for j in range(st.n_vehicles):
                rj = st.route[w, j]
                if j == i or not st.valid[w, j] or not st.s[w, j] - 0.5 * cfg.vehicle_length < last_hi[rj]:
                    continue
                sj, vq = f32(st.s[w, j]), f32(max(st.v[w, j], 0.1))
                stop_j = f32(st.v[w, j] ** 2 / (2.0 * cfg.commit_decel))
                for k in range(lay.conf_ok.shape[2]):
                    if not lay.conf_ok[ri, rj, k]:
                        continue
                    alo, ahi, blo, bhi = (f32(getattr(lay, f"conf_{c}")[ri, rj, k]) for c in ("alo", "ahi", "blo", "bhi"))
                    d_in_i, d_out_j = alo - half - si, bhi + half - sj
                    if not (d_in_i > 0 and d_out_j > 0 and stop_i <= d_in_i):
                        continue
                    dj_in = blo - half - sj
                    commit_j = dj_in <= 0 or stop_j > dj_in
                    a_i, c_i = _time_to_cover(d_in_i, vi, vd, ai), _time_to_cover(ahi + half - si, vi, vd, ai)
                    a_j, c_j = max(dj_in, f32(0.0)) / vq, d_out_j / vq
                    yields = lay.conf_a_yields[ri, rj, k]
                    margin = tau if yields else tau - f32(cfg.priority_relief)
                    if a_j < c_i + margin and a_i < c_j + margin and (yields or commit_j or a_j <= a_i):
                        out[w, i] = min(out[w, i], float(d_in_i - f32(cfg.stop_margin)))
    return np.maximum(out, 0.0)


#: Scripted-model constants other than the defaults: the kernel must read them from the config.
_OTHER_SOCIAL = {"stop_margin": 2.5, "commit_decel": 3.0, "commit_decel_min": 1.0,
                 "commit_decel_slope": 2.5, "gap_base": 0.8, "gap_slope": 0.5, "priority_relief": 1.0}


@pytest.mark.parametrize("options", [{}, _OTHER_SOCIAL, {"diverge_leaders": True}],
                         ids=["defaults", "other-constants", "diverge-leaders"])
@pytest.mark.parametrize("scenario", ["roundabout", "t-intersection"])
def test_leader_and_gap_acceptance_kernels_match_pairwise_references(scenario, options):
    n_follow = n_wait = 0
    for st in _states(scenario, **options):
        gap, v_lead = leaders(st, st.config.vehicle_length)
        ref_gap, ref_v = _leaders_reference(st, st.config.vehicle_length)
        np.testing.assert_array_equal(gap, ref_gap)
        np.testing.assert_array_equal(v_lead, ref_v)
        stop = social.ScriptedSocial.stop_gaps(st)
        np.testing.assert_array_equal(stop, _stop_gaps_reference(st))
        n_follow += int((gap < FREE_GAP).sum())
        n_wait += int(np.isfinite(stop).sum())
    assert n_follow > 20 and n_wait > 0  # the states have followers and waiting vehicles


@pytest.mark.parametrize("repeat", [1, 3])
def test_observation_from_the_step_equals_a_fresh_one(repeat):
    """The observation the step's last kernel computes (and autoreset patches) is exact."""
    cfg = SimConfig.from_kwargs(scenario="roundabout", beta="uniform:-1,3", action_repeat=repeat)
    st = core.reset(cfg, seed=4, n_worlds=64)
    rng = np.random.default_rng(1)
    handed_out = 0
    for _ in range(150 // repeat):
        st, _, term, trunc, _ = core.step(st, rng.integers(0, 3, 64))
        st = core.reset_worlds(st, term | trunc)
        handed_out += "_ego_obs" in st.__dict__
        fresh = core.ego_observation(st.replace())  # replace() drops the memo
        np.testing.assert_array_equal(core.ego_observation(st), fresh)
        np.testing.assert_array_equal(core.ego_observation(st), fresh)  # handed out once, then recomputed
    assert handed_out > 0


def test_reset_worlds_leaves_its_input_alone_unless_consumed():
    cfg = SimConfig.from_kwargs(scenario="t-intersection", beta="uniform:-1,3", beta_mode="vehicle")
    st = core.reset(cfg, seed=6, n_worlds=16)
    rng = np.random.default_rng(2)
    for _ in range(30):
        st, *_ = core.step(st, rng.integers(0, 3, 16))
    mask = np.zeros(16, bool)
    mask[[2, 9]] = True
    before = {n: getattr(st, n).copy() for n in st.array_fields()}
    kept = core.reset_worlds(st, mask)
    for n in st.array_fields():  # the input state is untouched
        np.testing.assert_array_equal(getattr(st, n), before[n])
    consumed = core.reset_worlds(st, mask, consume=True)
    for n in st.array_fields():  # same result either way; untouched rows stay as they were
        np.testing.assert_array_equal(getattr(consumed, n), getattr(kept, n))
        np.testing.assert_array_equal(getattr(consumed, n)[~mask], before[n][~mask])
    assert kept.episode[2] == before["episode"][2] + 1 and (kept.t[mask] == 0).all()


@pytest.mark.parametrize("scenario", ["t-intersection", "roundabout"])
def test_social_rewards_of_the_step_follow_the_reward_model(scenario):
    """The step's social rewards and contacts against ``behaviour.step_reward`` on its own arrays.

    The step takes the social slots' β (NaN read as 0) from ``advance`` and reports the
    contacts without masking them by occupancy; both must give what the reward model
    computes from the state before the step and the vehicles' speeds after it.
    """
    from isgmt_data.behaviour import RewardParams, step_reward

    n_exits = 0
    for st in _states(scenario, n_worlds=32, steps=200, every=25):
        cmd = social.ScriptedSocial()(st)
        new, ev = core.physics_step(st, np.full(st.n_worlds, 5.0), cmd)
        soc_valid = st.valid[:, 1:]
        # contacts only among vehicles present before the step (and the ego)
        assert not (ev["social_collided"] & ~soc_valid).any()
        b = np.nan_to_num(st.beta[:, 1:], nan=0.0)
        # the new state's speeds are the step's except in slots an arrival filled (removed
        # vehicles keep theirs): compare every vehicle present before the step but those
        arrived = new.valid[:, 1:] & (new.vehicle_id[:, 1:] != st.vehicle_id[:, 1:])
        kept = soc_valid & ~arrived
        ref = step_reward(new.v[:, 1:], ev["ego_speed"][:, None], ev["social_exited"], ev["social_collided"],
                          b, RewardParams(v_ref=st.layout.v_ref))
        np.testing.assert_array_equal(ev["social_reward"][kept], ref[kept])
        np.testing.assert_array_equal(ev["social_reward"][~soc_valid], 0.0)
        n_exits += int((ev["social_exited"] & kept).sum())
    assert n_exits > 0  # the exit term was exercised
