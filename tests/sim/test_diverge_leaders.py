"""``SimConfig.diverge_leaders``: off is the simulator as before, on links a follower to a vehicle just past a split."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from isgmt_data.errors import InputError
from isgmt_train.sim import core
from isgmt_train.sim.collision import obb_overlap
from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.dynamics import FREE_GAP, lane_table, leaders, poses
from isgmt_train.sim.scenarios import layout_for
from isgmt_train.sim.social import SocialCommand

#: sha256 (first 16 hex digits) of :func:`_rollout_hash` at main 818c0b6, before the
#: option existed (``git archive 818c0b6`` run with the same function): the default
#: dynamics must stay bit-identical to these.
BASE_HASHES = {("t-intersection", "scripted"): "086c128f8ee9b578", ("t-intersection", "gap-rule"): "ef3f00151b121cb0",
               ("roundabout", "scripted"): "8df03d7016509bc9", ("roundabout", "gap-rule"): "7beffb6aed673f9c"}


def _rollout_hash(scenario, social, n_worlds=64, steps=400, seed=11, **options) -> str:
    """Hash of every step's arc lengths, speeds, occupancy, routes, rewards and social contacts."""
    cfg = SimConfig.from_kwargs(scenario=scenario, beta="uniform:-1,3", beta_mode="vehicle", **options)
    st = core.reset(cfg, seed=seed, n_worlds=n_worlds)
    rng = np.random.default_rng(seed)
    h = hashlib.sha256()
    for _ in range(steps):
        st, rew, term, trunc, info = core.step(st, rng.integers(0, 3, n_worlds), social)
        for a in (st.s, st.v, st.valid, st.route, rew, info["social_collided"]):
            h.update(np.ascontiguousarray(a).tobytes())
        st = core.reset_worlds(st, term | trunc)
    return h.hexdigest()[:16]


def _social(name):
    if name == "scripted":
        return None
    from isgmt_train.social.imitation import GapRule

    return GapRule()


@pytest.mark.parametrize("social", ["scripted", "gap-rule"])
@pytest.mark.parametrize("scenario", ["t-intersection", "roundabout"])
def test_off_is_bit_identical_to_the_simulator_before_the_option(scenario, social):
    assert SimConfig().diverge_leaders is False
    assert _rollout_hash(scenario, _social(social)) == BASE_HASHES[(scenario, social)]
    assert _rollout_hash(scenario, _social(social), diverge_leaders=False) == BASE_HASHES[(scenario, social)]


def test_on_changes_the_roundabout_rollout():
    """The roundabout's social routes diverge from each other: the option reaches the step."""
    assert _rollout_hash("roundabout", None, diverge_leaders=True) != BASE_HASHES[("roundabout", "scripted")]


def test_clearance_is_where_the_boxes_part():
    cfg = SimConfig(scenario="roundabout")
    lay = layout_for(cfg)
    L, W = cfg.vehicle_length, cfg.vehicle_width
    ext = lay.diverge_clearance(L, W)
    R = lay.n_routes
    n = 0
    for a, b, k in zip(*np.nonzero(ext > 0), strict=True):
        a1, b1 = lay.share_a1[a, b, k], lay.share_b1[a, b, k]
        ds = np.linspace(0.0, 2 * L, 91)
        for e, touching in ((ext[a, b, k] - 0.1, True), (ext[a, b, k] + 0.05, False)):
            xb, yb, tb = poses(lay, b, b1 + e)
            xa, ya, ta = poses(lay, a, a1 + e - ds)
            assert obb_overlap(xa, ya, ta, xb, yb, tb, L, W).any() == touching
        n += 1
    assert n > 50  # the roundabout's routes diverge pairwise at every exit
    # a route with itself and segments ending where a route ends are not extended
    assert (ext[np.arange(R), np.arange(R)] == 0).all()
    assert 6.0 < ext[ext > 0].min() and ext.max() < 9.0
    # the table moves exactly those segment ends
    base, on = lay.kernel_tables.lanes[1], lane_table(SimConfig(scenario="roundabout", diverge_leaders=True), lay)[1]
    d = np.nan_to_num(on - base)
    assert (d[..., [0, 2]] == 0).all()
    for k in range(ext.shape[2]):
        np.testing.assert_allclose(d[k, :, 1], ext[:, :, k].reshape(-1), atol=1e-5)
        np.testing.assert_allclose(d[k, :, 3], ext[:, :, k].reshape(-1), atol=1e-5)


def _traced_case(diverge_leaders: bool):
    """docs/social.md's typical contact: N-S standing 7.2 m past its split with N-W, N-W coming at 8.2 m/s.

    The ego (slot 0) is parked at the start of its own route, away from both.
    """
    cfg = SimConfig(scenario="roundabout", n_social=2, spawn_rate=0.0, initial_gap_mean=0.0, speed_jitter=0.0,
                    diverge_leaders=diverge_leaders)
    lay = layout_for(cfg)
    st = core.reset(cfg, 0, 1, layout=lay)
    ns, nw = lay.names.index("N-S"), lay.names.index("N-W")
    assert lay.share_ok[nw, ns, 0] and abs(lay.share_a1[nw, ns, 0] - 39.4) < 0.1
    new = {n: getattr(st, n).copy() for n in ("valid", "route", "s", "v", "v_des", "beta", "vehicle_id")}
    for slot, route, s, v in ((0, lay.ego_route, 0.0, 0.0), (1, ns, 46.6, 0.0), (2, nw, 20.0, 8.2)):
        new["valid"][0, slot], new["route"][0, slot], new["s"][0, slot], new["v"][0, slot] = True, route, s, v
        new["beta"][0, slot] = np.nan if slot == 0 else 1.0
        new["vehicle_id"][0, slot] = slot
    new["v_des"][0] = (0.0, 0.0, 8.2)
    st = st.replace(**new)
    x, y, yaw = core.poses(lay, st.route, st.s)
    return st.replace(x=x, y=y, yaw=yaw)


@pytest.mark.parametrize("on", [False, True])
def test_the_traced_diverge_contact(on):
    """Off: N-W never sees the standing N-S (its centre is past the split) and runs into it; on: it stops behind."""
    st = _traced_case(on)
    gap, _ = leaders(st, st.config.vehicle_length)
    if on:
        assert gap[0, 2] == pytest.approx(46.6 - 20.0 - st.config.vehicle_length, abs=1e-4)
    else:
        assert gap[0, 2] == FREE_GAP
    command = SocialCommand(v_des=st.v_des)
    hit = False
    for _ in range(150):  # 15 s
        st, ev = core.physics_step(st, np.zeros(1), command)
        hit |= bool(ev["social_collided"][0].all())  # both social vehicles in contact
        if hit:
            break
    assert hit != on
    if on:
        assert st.v[0, 2] < 0.1 and st.valid[0, 2] and st.valid[0, 1]


def test_bad_value_is_refused():
    with pytest.raises(InputError, match="diverge_leaders"):
        SimConfig(diverge_leaders="yes")


def test_the_option_travels_as_a_sim_option():
    """Envs take it as a keyword, and a sidecar's JSON ``sim_options`` rebuild it."""
    import json

    from isgmt_train.sim import make_vector_env
    from isgmt_train.sim.sb3 import make_sb3_env

    assert make_vector_env("roundabout", 2, seed=0, diverge_leaders=True).config.diverge_leaders is True
    assert make_sb3_env("roundabout", num_envs=2, seed=0, diverge_leaders=True).config.diverge_leaders is True
    opts = json.loads(json.dumps({"diverge_leaders": True, "time_limit": 50.0}))
    assert SimConfig.from_kwargs(scenario="roundabout", **opts).diverge_leaders is True


def test_a_learned_social_policy_brings_the_dynamics_it_was_trained_in():
    """Its sidecar's ``sim_options`` reach every world it drives in; options passed explicitly win."""
    from isgmt_train.evaluation.rollout import _sim_config
    from isgmt_train.sim import make_vector_env
    from isgmt_train.sim.learned_social import LearnedSocial, network_spec
    from isgmt_train.sim.sb3 import make_sb3_env
    from isgmt_train.sim.vector_env import social_sim_options

    spec = network_spec((4,), 3)
    rng = np.random.default_rng(0)
    layers = [(rng.normal(size=(4, spec["obs_dim"])), np.zeros(4)), (rng.normal(size=(3, 4)), np.zeros(3))]
    trained_on = LearnedSocial(layers, spec, meta={"sim_options": {"diverge_leaders": True}})
    plain = LearnedSocial(layers, spec)
    assert social_sim_options(trained_on) == {"diverge_leaders": True}
    assert social_sim_options(plain) == social_sim_options("scripted") == social_sim_options(None) == {}
    assert make_vector_env("roundabout", 2, seed=0, social=trained_on).config.diverge_leaders is True
    assert make_sb3_env("roundabout", num_envs=2, seed=0, social=trained_on).config.diverge_leaders is True
    assert _sim_config("roundabout", {"time_limit": 20.0}, trained_on).diverge_leaders is True
    assert make_vector_env("roundabout", 2, seed=0, social=plain).config.diverge_leaders is False
    assert make_vector_env("roundabout", 2, seed=0, social=trained_on,
                           diverge_leaders=False).config.diverge_leaders is False
    assert _sim_config("roundabout", {"diverge_leaders": False}, trained_on).diverge_leaders is False
