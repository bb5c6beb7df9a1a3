"""The path-conflict closeness on the T-intersection's routes, against hand-computed times."""

from __future__ import annotations

import numpy as np
import pytest

from isgmt_data.errors import InputError
from isgmt_train.evaluation.conflicts import conflict_time
from isgmt_train.evaluation.rollout import criticality, episode_runner, run_episode_records
from isgmt_train.sim import core
from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.outcomes import COLLISION
from isgmt_train.sim.scenarios import layout_for

H = 2.25  # half the default vehicle length [m]


def _layout():
    cfg = SimConfig.from_kwargs(scenario="t-intersection", beta=0.0, beta_mode="scenario")
    return cfg, layout_for(cfg)


def _state(ego, others):
    """One world: the ego and the given social vehicles as (route name, s [m], v [m/s])."""
    cfg, lay = _layout()
    st = core.reset(cfg, 0, 1, layout=lay)
    V = st.valid.shape[1]
    idx = {n: i for i, n in enumerate(lay.names)}
    valid = np.zeros((1, V), bool)
    route, s, v = st.route.copy(), np.zeros((1, V)), np.zeros((1, V))
    for k, (name, arc, speed) in enumerate([ego, *others]):
        valid[0, k], route[0, k], s[0, k], v[0, k] = True, idx[name], arc, speed
    return st.replace(valid=valid, route=route, s=s, v=v), lay


def _point(lay, a, b):
    """The crossing point of routes a and b: arc on a, arc on b [m]."""
    for c in lay.scene.conflicts:
        if {c.route_a, c.route_b} == {a, b} and c.kind == "cross":
            return (c.point_a, c.point_b) if c.route_a == a else (c.point_b, c.point_a)
    raise AssertionError("no crossing")


def test_crossing_time_gap_is_the_difference_of_arrival_times():
    _, lay = _layout()
    pe, po = _point(lay, "S-W", "W-E")  # the ego's left turn crosses the near (eastbound) lane
    # ego arrives in 10 m / 5 m/s = 2 s; one vehicle in 30 m / 10 m/s = 3 s, one in 2 s
    st, _ = _state(("S-W", pe - H - 10.0, 5.0),
                   [("W-E", po - H - 30.0, 10.0), ("W-E", po - H - 20.0, 10.0)])
    t = conflict_time(st, H)
    assert t[0, 0] == pytest.approx(1.0) and t[0, 1] == pytest.approx(0.0, abs=1e-12)
    assert np.isinf(t[0, 2:]).all()  # empty slots


def test_no_conflict_when_the_ego_stands_or_either_has_passed():
    _, lay = _layout()
    pe, po = _point(lay, "S-W", "W-E")
    approaching = ("W-E", po - H - 20.0, 10.0)
    waiting = conflict_time(_state(("S-W", pe - H - 10.0, 0.0), [approaching])[0], H)
    ego_past = conflict_time(_state(("S-W", pe + H + 0.5, 5.0), [approaching])[0], H)
    other_past = conflict_time(_state(("S-W", pe - H - 10.0, 5.0), [("W-E", po + H + 0.5, 10.0)])[0], H)
    assert np.isinf(waiting[0, 0]) and np.isinf(ego_past[0, 0]) and np.isinf(other_past[0, 0])
    # a standing ego on the point is hit by whatever arrives: the other's arrival time
    on_point = conflict_time(_state(("S-W", pe, 0.0), [approaching])[0], H)
    assert on_point[0, 0] == pytest.approx(2.0)


def test_shared_lane_is_car_following_time_to_collision():
    _, lay = _layout()
    R, idx = lay.n_routes, {n: i for i, n in enumerate(lay.names)}
    a0, a1, b0, b1 = (float(x) for x in lay.stacked["share"][0, idx["S-W"] * R + idx["E-W"]])
    # both on the westbound lane after the merge, past the merge point; the ego 20 m
    # behind (bumper gap 20 − 4.5 m) and 3 m/s faster: TTC 15.5 / 3 s
    st, _ = _state(("S-W", a0 + 5.0, 12.0), [("E-W", b0 + 25.0, 9.0)])
    assert conflict_time(st, H)[0, 0] == pytest.approx(15.5 / 3.0)
    # the other one is the faster follower now: 2 m/s
    st, _ = _state(("S-W", a0 + 25.0, 9.0), [("E-W", b0 + 5.0, 11.0)])
    assert conflict_time(st, H)[0, 0] == pytest.approx(15.5 / 2.0)
    st, _ = _state(("S-W", a0 + 5.0, 9.0), [("E-W", b0 + 25.0, 12.0)])  # pulling away
    assert np.isinf(conflict_time(st, H)[0, 0])
    assert a1 >= a0 + 25 and b1 >= b0 + 25  # every position above was on the segment


def _fast(obs):
    return np.full(len(obs), 2)


def test_conflict_ttc_is_recorded_on_request_and_scores_collisions():
    betas = np.linspace(-1.0, 3.0, 300)
    kw = dict(sim_options={"time_limit": 20.0})
    plain = run_episode_records(_fast, "t-intersection", betas, seed=7, **kw)
    rec = run_episode_records(_fast, "t-intersection", betas, seed=7, conflicts=True, **kw)
    assert plain.min_conflict_ttc is None
    np.testing.assert_array_equal(rec.outcome, plain.outcome)  # the same episodes
    np.testing.assert_array_equal(rec.min_ttc, plain.min_ttc)
    # a subset of the vehicles: never smaller than the plain minimum
    assert (rec.min_conflict_ttc >= rec.min_ttc).all()
    col = rec.outcome == COLLISION
    assert col.any() and np.isfinite(rec.min_conflict_ttc[col]).all()
    # next-lane traffic no longer sets it: successes' median well above the plain one
    ok = ~col
    assert np.median(rec.min_conflict_ttc[ok]) > 2 * np.median(rec.min_ttc[ok])
    score = criticality(rec, "collision", collision_measure="conflict-ttc")
    np.testing.assert_array_equal(score[col], 1.0)
    np.testing.assert_allclose(score[ok], np.exp(-rec.min_conflict_ttc[ok] / 1.5))
    with pytest.raises(InputError, match="conflicts=True"):
        criticality(plain, collision_measure="conflict-ttc")
    with pytest.raises(InputError, match="collision_measure"):
        criticality(rec, collision_measure="gap")
    with pytest.raises(InputError, match="collision_measure"):
        episode_runner(_fast, "t-intersection", 0, collision_measure="gap")
    run = episode_runner(_fast, "t-intersection", 7, collision_measure="conflict-ttc", **kw)
    c, o, _ = run(betas)
    np.testing.assert_array_equal(o, rec.outcome)
    np.testing.assert_allclose(c, criticality(rec, "failure", collision_measure="conflict-ttc"))
