"""Kinematics: IDM convergence, free flow, leaders across shared lanes, collisions."""

from __future__ import annotations

import numpy as np
import pytest

from isgmt_data import idm as np_idm
from isgmt_train.sim import core
from isgmt_train.sim.collision import collisions, obb_overlap
from isgmt_train.sim.dynamics import FREE_GAP, idm_acceleration, idm_inverse_desired_speed, leaders
from isgmt_train.sim.social import SocialCommand


def _place(state, slot, route, s, v, v_des):
    """Put a vehicle in ``slot`` of every world (test helper; copies arrays)."""
    new = {n: getattr(state, n).copy() for n in ("valid", "route", "s", "v", "v_des", "beta", "vehicle_id")}
    new["valid"][:, slot] = True
    new["route"][:, slot] = route
    new["s"][:, slot] = s
    new["v"][:, slot] = v
    new["v_des"][:, slot] = v_des
    new["beta"][:, slot] = np.nan if slot == 0 else 1.0
    new["vehicle_id"][:, slot] = slot
    st = state.replace(**new)
    x, y, yaw = core.poses(st.layout, st.route, st.s)
    return st.replace(x=x, y=y, yaw=yaw)


def _free_command(state):
    return SocialCommand(v_des=state.v_des)


def test_free_vehicle_reaches_desired_speed(quiet_config, cross_layout):
    st = core.reset(quiet_config, 0, 1, layout=cross_layout)
    st = _place(st, 0, cross_layout.names.index("B"), 0.0, 0.0, 0.0)
    st = st.replace(valid=np.array([[True, False]]))
    for _ in range(150):  # 15 s
        st, _ = core.physics_step(st, np.array([7.0]), _free_command(st))
    assert abs(st.v[0, 0] - 7.0) < 0.05
    # and it never overshoots
    assert st.v[0, 0] <= 7.0 + 1e-9


def test_idm_follower_converges_to_equilibrium_gap(quiet_config, cross_layout):
    a = cross_layout.names.index("A")
    st = core.reset(quiet_config, 0, 1, layout=cross_layout)
    st = _place(st, 1, a, 60.0, 6.0, 6.0)  # leader: 6 m/s, desired 6 m/s
    # the ego slot follows on the same route (ego on A here: it is just a vehicle)
    st = _place(st, 0, a, 0.0, 12.0, 0.0)
    for _ in range(600):  # 60 s; stop before the leader reaches the route end
        st, _ = core.physics_step(st, np.array([12.0]), _free_command(st))
        if st.s[0, 1] > 190:
            break
    cfg = quiet_config
    v = 6.0
    s_star = cfg.idm_s0 + v * cfg.idm_time_headway
    s_eq = s_star / np.sqrt(1.0 - (v / 12.0) ** cfg.idm_delta)
    gap = st.s[0, 1] - st.s[0, 0] - cfg.vehicle_length
    assert abs(st.v[0, 0] - v) < 0.05
    assert abs(gap - s_eq) < 0.3, (gap, s_eq)


IDM = {"accel": 3.0, "decel": 2.0, "s0": 3.0, "time_headway": 1.5}


def test_idm_acceleration_limits_and_inverse():
    # free road, standing: full acceleration a; at desired speed: zero
    assert np.isclose(idm_acceleration(0.0, 10.0, FREE_GAP, 0.0, **IDM), 3.0, atol=1e-6)
    assert abs(idm_acceleration(10.0, 10.0, FREE_GAP, 10.0, **IDM)) < 1e-6
    # closing in on a standing leader brakes harder than b
    assert idm_acceleration(10.0, 10.0, 10.0, 0.0, **IDM) < -2.0
    v, vd = np.array([3.0, 5.0]), np.array([8.0, 9.0])
    acc = idm_acceleration(v, vd, FREE_GAP, v, **IDM)
    assert np.allclose(idm_inverse_desired_speed(v, acc, accel=IDM["accel"]), vd, rtol=1e-4)


@pytest.mark.parametrize("delta", [4.0, 2.0, 3.5])
def test_simulator_idm_is_bit_identical_to_the_numpy_idm(delta):
    """The compiled kernel the step uses against ``isgmt_data.idm`` (the project's one IDM)."""
    rng = np.random.default_rng(11)
    n = 200_000
    v = rng.uniform(0.0, 20.0, n)
    v[rng.random(n) < 0.05] = 0.0
    v_des = rng.choice([0.0, 4.5, 9.0, 13.9], n) * rng.uniform(0.9, 1.1, n)
    v_des[rng.random(n) < 0.1] = 0.0  # stop law
    v_des[rng.random(n) < 0.02] = 1e-4  # below the 1e-3 floor of the ratio
    gap = np.exp(rng.uniform(np.log(1e-4), np.log(200.0), n))  # tiny gaps: below the floor
    gap[rng.random(n) < 0.1] = FREE_GAP
    gap[rng.random(n) < 0.02] = 0.0
    v_lead = np.where(rng.random(n) < 0.3, 0.0, rng.uniform(0.0, 20.0, n))
    params = {"accel": rng.uniform(0.5, 4.0, n), "decel": rng.uniform(0.5, 4.0, n),
              "s0": rng.uniform(0.0, 5.0, n), "time_headway": rng.uniform(0.3, 3.0, n)}
    kernel = idm_acceleration(v, v_des, gap, v_lead, delta=delta, **params)
    numpy = np_idm.idm_acceleration(v, v_des, gap, v_lead, delta=delta, **params)
    np.testing.assert_array_equal(kernel, numpy)
    assert np.isfinite(kernel).all() and (kernel[v_des == 0.0] <= 0.0).all()


def test_leader_across_shared_lane(cross_layout, quiet_config):
    a = cross_layout.names.index("A")
    st = core.reset(quiet_config, 0, 1, layout=cross_layout)
    st = _place(st, 1, a, 50.0, 5.0, 5.0)
    st = _place(st, 0, a, 20.0, 5.0, 5.0)
    gap, v_lead = leaders(st, quiet_config.vehicle_length)
    assert np.isclose(gap[0, 0], 50.0 - 20.0 - quiet_config.vehicle_length)
    assert gap[0, 1] == FREE_GAP  # nobody ahead of the front vehicle
    assert v_lead[0, 0] == 5.0


def test_obb_overlap_sat_vs_near_miss():
    L, W = 4.5, 1.8
    # corner contact of a 45° box: bounding circles overlap in both cases
    assert obb_overlap(0.0, 0.0, 0.0, 3.0, 1.5, np.pi / 4, L, W)
    # two parallel boxes side by side, 0.2 m apart: near miss, no contact
    assert not obb_overlap(0.0, 0.0, 0.0, 0.0, W + 0.2, 0.0, L, W)
    # end to end 0.1 m apart
    assert not obb_overlap(0.0, 0.0, 0.0, L + 0.1, 0.0, 0.0, L, W)
    # rotated 90°: the T-bone at 0.2 m clearance is a miss, 0.2 m overlap a hit
    assert not obb_overlap(0.0, 0.0, 0.0, L / 2 + W / 2 + 0.2, 0.0, np.pi / 2, L, W)
    assert obb_overlap(0.0, 0.0, 0.0, L / 2 + W / 2 - 0.2, 0.0, np.pi / 2, L, W)
    # rotated 30°, the circles overlap, SAT separates them along a box axis
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    ext = L / 2 * abs(s) + W / 2 * abs(c)  # half-extent of box b along a's lateral axis
    assert not obb_overlap(0.0, 0.0, 0.0, 0.0, W / 2 + ext + 0.05, np.pi / 6, L, W)
    assert obb_overlap(0.0, 0.0, 0.0, 0.0, W / 2 + ext - 0.05, np.pi / 6, L, W)


def test_collisions_vectorised_over_worlds():
    valid = np.ones((3, 3), bool)
    x = np.array([[0, 3.0, 50], [0, 0, 50], [0, 4.6, 50]])
    y = np.array([[0, 0.0, 0], [0, 2.0, 0], [0, 0.0, 0]])
    yaw = np.zeros((3, 3))
    hit, hit_ego = collisions(valid, x, y, yaw, 4.5, 1.8)
    assert hit.tolist() == [[True, True, False], [False, False, False], [False, False, False]]
    assert hit_ego[0, 1] and not hit_ego[1:].any()
    # an empty slot never collides
    valid[0, 1] = False
    assert not collisions(valid, x, y, yaw, 4.5, 1.8)[0].any()


def test_staged_crossing_collision_and_near_miss(cross_layout, quiet_config):
    a, b = cross_layout.names.index("A"), cross_layout.names.index("B")
    L, W = quiet_config.vehicle_length, quiet_config.vehicle_width
    # ego on B and a social car on A, both at 6 m/s towards the crossing at s = 100.
    # Axis-aligned boxes overlap iff the arc-length offset δ between them is < L/2 + W/2
    # on both sides, i.e. |δ| < L + W (= 6.3 m): δ = 6.0 hits, δ = 6.6 passes 0.3 m clear.
    st = core.reset(quiet_config, 0, 2, layout=cross_layout)
    st = _place(st, 0, b, 70.0, 6.0, 6.0)
    st = _place(st, 1, a, 70.0, 6.0, 6.0)
    s1 = st.s.copy()
    s1[0, 1] = 70.0 + (L + W) - 0.3
    s1[1, 1] = 70.0 + (L + W) + 0.3
    st = st.replace(s=s1)
    hit_any = np.zeros(2, bool)
    for _ in range(100):
        st, ev = core.physics_step(st, np.array([6.0, 6.0]), _free_command(st))
        hit_any |= ev["ego_collision"]
    assert hit_any[0]
    assert not hit_any[1]


def test_memoised_headings_stay_exact():
    """The cos / sin carried from step to step (spawn, autoreset) equal a fresh computation."""
    from isgmt_train.sim import dynamics
    from isgmt_train.sim.config import SimConfig

    for scenario, repeat in (("roundabout", 1), ("t-intersection", 3)):
        cfg = SimConfig.from_kwargs(scenario=scenario, beta="uniform:-1,3", action_repeat=repeat)
        st = core.reset(cfg, seed=3, n_worlds=32)
        rng = np.random.default_rng(4)
        for _ in range(60):
            st, _, term, trunc, _ = core.step(st, rng.integers(0, 3, 32))
            st = core.reset_worlds(st, term | trunc)
            assert "_trig" in st.__dict__  # carried, not recomputed
            c, s = dynamics.heading_trig(st)
            np.testing.assert_allclose(c, np.cos(st.yaw), rtol=0, atol=1e-15)
            np.testing.assert_allclose(s, np.sin(st.yaw), rtol=0, atol=1e-15)


def test_ego_zone_distance_and_deadlock_zone_match_a_plain_gather():
    """Observation entry 2 and the deadlock rule's zone test against the zone table rows."""
    from isgmt_train.sim.config import SimConfig

    rng = np.random.default_rng(0)
    for scenario in ("roundabout", "t-intersection"):
        cfg = SimConfig.from_kwargs(scenario=scenario, n_social=1, spawn_rate=0.0)
        st = core.reset(cfg, seed=0, n_worlds=500)
        lay, half = st.layout, 0.5 * cfg.vehicle_length
        r = np.full(500, lay.ego_route)
        s = rng.uniform(-5.0, lay.lengths[lay.ego_route] + 5.0, 500)
        s[:20] = lay.zone_lo[lay.ego_route, 0] - half  # exactly on a zone edge
        s = np.clip(s, 0.0, lay.lengths[lay.ego_route] - 0.5)
        valid = st.valid.copy()
        valid[:, 1:] = False
        s_all = st.s.copy()
        s_all[:, 0] = s
        st = st.replace(valid=valid, s=s_all, v=np.zeros_like(st.v), standing=np.zeros(500))
        lo, hi = lay.zone_lo[r], lay.zone_hi[r]
        with np.errstate(invalid="ignore"):
            ahead = np.where(hi + half > s[:, None], lo - half - s[:, None], np.inf).min(axis=1)
            inside = ((s[:, None] + half >= lo) & (s[:, None] - half <= hi)).any(axis=1)
        obs = core.ego_observation(st)
        np.testing.assert_array_equal(obs[:, 2], np.clip(np.maximum(ahead, 0.0) / cfg.obs_range, -1, 1).astype(np.float32))
        # standing still (v = v_des = 0 keeps s): the standing timer runs exactly inside a zone
        new, _ = core.physics_step(st, np.zeros(500), SocialCommand(v_des=np.zeros_like(st.v)))
        np.testing.assert_array_equal(new.s[:, 0], s)
        np.testing.assert_array_equal(new.standing > 0, inside)
        assert inside.any() and (~inside).any() and np.isfinite(ahead).any() and np.isinf(ahead).any()
