"""Leaders and partners, their reaction, the rewards, and the IRL features of recordings.

The central check: from the *written and re-read* CSV files of a synthetic recording, the
IRL recomputes the very R1/R2 the synthetic drivers chose from (same model, same state
at the decision time), so recovering β on synthetic data is a fair test.
"""

from __future__ import annotations

import numpy as np
import pytest

from isgmt_data.behaviour import DT, RewardParams, r1
from isgmt_data.irl.candidates import CandidateConfig, candidate_profiles
from isgmt_data.irl.features import (
    DecisionInputs,
    FeatureConfig,
    build_features,
    recording_decisions,
    score_profiles,
    select_vehicles,
)
from isgmt_data.irl.partners import PartnerConfig, PartnerState, find_leaders, partner_reaction
from isgmt_data.irl.types import chosen_first
from isgmt_data.scenes.geometry import PathTable

EAST = np.array([[0.0, 0.0], [100.0, 0.0]])


def test_leaders_are_ahead_on_the_lane_and_not_merging_partners():
    table = PathTable.from_polylines([EAST], ds=1.0)
    subj_path = np.array([0, 0])
    subj_s = np.array([20.0, 20.0])
    # subject 0 sees: a car 15 m ahead, one behind, one oncoming; subject 1 the excluded one
    pair_subject = np.array([0, 0, 0, 1])
    xy = np.array([[35.0, 0.2], [10.0, 0.0], [30.0, 0.0], [35.0, 0.2]])
    heading = np.array([0.0, 0.0, np.pi, 0.0])
    gap, speed, is_leader = find_leaders(
        table, subj_path, subj_s, np.array([4.0, 4.0]), pair_subject, xy, heading,
        np.array([7.0, 9.0, 9.0, 7.0]), np.array([5.0, 5.0, 5.0, 5.0]),
        exclude=np.array([False, False, False, True]),
    )
    np.testing.assert_allclose(gap, [15.0 - 4.5, np.inf])
    np.testing.assert_allclose(speed, [7.0, 0.0])
    np.testing.assert_array_equal(is_leader, [True, False, False, False])


def test_two_vehicles_side_by_side_on_converging_lanes_are_not_each_others_leader():
    # Two lanes meet at (50, 0) at ±20°: vehicles side by side, 1 m before the merge
    # point, each project ahead onto the other's path. As each other's leaders (bumper
    # gap 0) they stood for good (Heckstraße, skewed density, seed 1:
    # docs/synthetic-data.md); one ahead of the other by 3 m still leads it.
    a = np.deg2rad(20.0)
    upper = np.array([[50.0 - 50 * np.cos(a), 50 * np.sin(a)], [50.0, 0.0], [100.0, 0.0]])
    lower = np.array([[50.0 - 50 * np.cos(a), -50 * np.sin(a)], [50.0, 0.0], [100.0, 0.0]])
    table = PathTable.from_polylines([upper, lower], ds=0.1)
    cfg = PartnerConfig(lane_dist=2.0, lane_heading_deg=45.0)
    heading = np.array([-a, a])  # each along its own lane, toward the merge point

    def leaders(s0, s1):
        s = np.array([s0, s1])
        here = table.position(np.array([0, 1]), s)
        gap, _, is_leader = find_leaders(
            table, np.array([0, 1]), s, np.array([4.0, 4.0]), np.array([0, 1]), here[::-1], heading[::-1],
            np.array([0.0, 0.0]), np.array([4.0, 4.0]), config=cfg,
        )
        return gap, is_leader

    gap, is_leader = leaders(49.0, 48.8)
    assert is_leader.sum() <= 1, gap
    gap, is_leader = leaders(52.0, 49.0)  # 0 is on the merged lane 3 m ahead
    np.testing.assert_array_equal(is_leader, [False, True])
    assert np.isinf(gap[0])


def _one_partner(d_s, d_p, u):
    return PartnerState(
        valid=np.array([[True]]), d_subject=np.array([[d_s]]), d_partner=np.array([[d_p]]),
        speed=np.array([[u]]), pair=np.array([[0]]),
    )


def test_partner_brakes_only_for_candidates_that_get_there_first():
    prof = candidate_profiles(np.array([8.0]), 13.9, config=CandidateConfig(n_candidates=9))
    no_caution = PartnerConfig(caution_time=0.0)
    speed, collided = partner_reaction(prof.ds, prof.v, _one_partner(15.0, 18.0, 8.0), no_caution)
    mean_u = speed[0, 0, :, 1:].mean(axis=1)
    # the slowest candidates let the partner pass at its speed, the fastest make it brake
    np.testing.assert_allclose(mean_u[0], 8.0)
    assert mean_u[-1] < 6.0
    assert np.all(np.diff(mean_u) <= 1e-9)
    # a candidate arriving about when the partner does collides with it, fully when
    # both are at the point together; the others pass clear of it (degree 0)
    _, col = partner_reaction(prof.ds, prof.v, _one_partner(15.0, 15.0, 8.0), no_caution)
    degree = col[0].sum(axis=-1)
    assert degree.max() == pytest.approx(1.0) and (degree == 0.0).sum() >= 7
    # degrees in [0, 1] that never add up beyond one collision
    assert (col >= 0).all() and (degree <= 1.0 + 1e-12).all()
    _, col14 = partner_reaction(prof.ds, prof.v, _one_partner(15.0, 14.0, 8.0), no_caution)
    assert 0.0 < col14[0].sum(axis=-1).max() < 1.0  # a near miss is a partial degree


def test_cautious_partner_loses_more_the_closer_the_subject_follows_it():
    prof = candidate_profiles(np.array([8.0]), 13.9)
    part = _one_partner(15.0, 18.0, 8.0)
    speed, _ = partner_reaction(prof.ds, prof.v, part)
    loss = 8.0 - speed[0, 0, :, 1:].mean(axis=1)
    hard, _ = partner_reaction(prof.ds, prof.v, part, PartnerConfig(caution_time=0.0))
    hard_loss = 8.0 - hard[0, 0, :, 1:].mean(axis=1)
    # yielding candidates (no loss without caution) that get near the point: a loss that
    # grows the harder the subject presses on, so the trade-off between own and partner
    # progress is graded, not a single switch
    yield_loss = loss[(hard_loss < 1e-9) & (loss > 0.0)]
    assert len(yield_loss) >= 3
    assert np.all(np.diff(yield_loss) > 0.0)
    assert np.all(loss >= hard_loss - 1e-9)
    # a candidate that fully claims the point costs the partner what it did without caution
    full = hard_loss > hard_loss.max() - 1e-9
    assert full.sum() >= 3
    np.testing.assert_allclose(speed[0, 0, full], hard[0, 0, full])


def test_a_waiting_partner_is_not_made_cautious():
    # both waiting at one conflict point: caution would make each wait for the other
    prof = candidate_profiles(np.array([1.0]), 13.9)
    part = _one_partner(8.0, 6.0, 1.0)
    speed, _ = partner_reaction(prof.ds, prof.v, part)
    hard, _ = partner_reaction(prof.ds, prof.v, part, PartnerConfig(caution_time=0.0))
    np.testing.assert_allclose(speed, hard)


def test_rewards_come_from_the_behaviour_model():
    cfg = FeatureConfig()
    prof = candidate_profiles(np.array([8.0]), 13.9)
    params = RewardParams(v_ref=13.9)
    none = PartnerState(np.zeros((1, 1), bool), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), -np.ones((1, 1), np.int64))
    inp = DecisionInputs(
        v0=np.array([8.0]), remaining=np.array([500.0]), v_max=np.array([13.9]),
        leader_gap=np.array([np.inf]), leader_speed=np.array([0.0]), partners=none,
    )
    R1, R2 = score_profiles(prof, inp, params, cfg)
    np.testing.assert_allclose(R1[0], r1(prof.v[0, :, 1:], False, False, params).sum(axis=1))
    np.testing.assert_array_equal(R2, 0.0)  # no partner: R2 the same for every candidate
    inp2 = DecisionInputs(
        v0=np.array([8.0]), remaining=np.array([500.0]), v_max=np.array([13.9]),
        leader_gap=np.array([np.inf]), leader_speed=np.array([0.0]),
        partners=_one_partner(15.0, 18.0, 8.0),
    )
    _, R2b = score_profiles(prof, inp2, params, cfg)
    assert np.ptp(R2b[0]) > 0.1  # with a reacting partner, R2 depends on the choice
    # an exit within the horizon earns the bonus once
    inp3 = DecisionInputs(
        v0=np.array([8.0]), remaining=np.array([10.0]), v_max=np.array([13.9]),
        leader_gap=np.array([np.inf]), leader_speed=np.array([0.0]), partners=none,
    )
    R1c, _ = score_profiles(prof, inp3, params, cfg)
    reaches = prof.ds[0, :, -1] >= 10.0
    assert reaches.any() and not reaches.all()
    np.testing.assert_allclose(R1c[0] - R1[0], np.where(reaches, params.c_exit, 0.0))


# ------------------------------------------------------------------ recordings


@pytest.fixture(scope="module")
def synthetic_recording(tmp_path_factory):
    """A short synthetic Heckstraße recording written and read back, with its traffic."""
    from isgmt_data.ingest import Recording, read_recording, write_recording
    from isgmt_data.scenes import get_scene
    from isgmt_data.synth.recording import build_columns
    from isgmt_data.synth.traffic import simulate_traffic

    scene = get_scene("heckstrasse")
    dur = 150.0
    traffic = simulate_traffic(scene, duration_s=dur, seed=11)
    tm, tr, tid = build_columns(traffic, scene, np.random.default_rng(2), int(dur * 25), 30)
    meta = {
        "recordingId": 30, "locationId": 3, "frameRate": 25.0, "speedLimit": scene.speed_limit,
        "weekday": "monday", "startTime": 8.0, "latLocation": 50.0, "lonLocation": 6.0,
        "xUtmOrigin": 0.0, "yUtmOrigin": 0.0, "orthoPxToMeter": 0.0081464,
    }
    out = tmp_path_factory.mktemp("rec")
    write_recording(out, Recording.from_columns(meta, tm, tr))
    return read_recording(out, 30, cache=False), traffic, tid


def test_select_vehicles_drops_vrus_and_parked_cars(synthetic_recording):
    rec, traffic, tid = synthetic_recording
    mask = select_vehicles(rec)
    cls = rec.meta_column("class").astype(str)
    assert not mask[np.isin(cls, ["pedestrian", "bicycle"])].any()
    parked = (cls == "car") & (rec.meta_column("numFrames") == rec.meta_column("numFrames").max())
    parked &= rec.meta_column("initialFrame") == 0
    assert parked.sum() >= 1 and not mask[parked].any()
    # every simulated driver that moved is selected
    moved = np.array([traffic.s[b - 1] - traffic.s[a] for a, b in zip(traffic.offsets[:-1], traffic.offsets[1:], strict=True)])
    sel_ids = set(rec.meta_column("trackId")[mask].tolist())
    assert all(int(t) in sel_ids for t in tid[moved >= 10.0])


def test_irl_recomputes_the_generators_rewards(synthetic_recording):
    rec, traffic, tid = synthetic_recording
    res = recording_decisions(rec, FeatureConfig())
    d = traffic.decisions
    sel_tid = rec.meta_column("trackId")[res["selected"]]
    irl_key = sel_tid[res["track"]].astype(np.int64) * 10**7 + res["frame"]
    gen_key = tid[d["vehicle"]].astype(np.int64) * 10**7 + np.round(d["step"] * 25 * DT).astype(np.int64)
    _, ia, ib = np.intersect1d(irl_key, gen_key, return_indices=True)
    # every IRL decision is one the generator made, and most of the generator's are kept
    assert len(ia) == len(irl_key)
    assert len(ia) >= 0.6 * len(gen_key)
    n = len(ia)
    rows = np.arange(n)
    # the IRL finds the generator's choice from the observed first 0.2 s (4-decimal CSV
    # at 25 Hz), and the same twins
    ch = d["choice"][ib]
    assert np.mean(res["choice"][ia] == ch) >= 0.99
    assert np.median(res["match_error"][ia]) < 1e-3
    # undo the swap of the chosen candidate into column 0 (the swap is its own inverse)
    r1i, r2i, oki = chosen_first(res["choice"][ia], res["r1"][ia], res["r2"][ia], res["valid"][ia])
    assert np.mean((oki == d["valid"][ib]).all(axis=1)) >= 0.99
    both = oki & d["valid"][ib]
    # what the likelihood sees: each candidate's rewards relative to the chosen one's (a
    # constant per decision, e.g. a partner whose speed no choice changes, cancels out)
    rel = lambda a, ref: a - ref[rows, ch][:, None]  # noqa: E731
    err = np.where(both, np.maximum(np.abs(rel(r1i, r1i) - rel(d["r1"][ib], d["r1"][ib])),
                                    np.abs(rel(r2i, r2i) - rel(d["r2"][ib], d["r2"][ib]))), 0.0).max(axis=1)
    # the rewards move continuously with the state (soft collision and claim), so the
    # centimetres between a trajectory and its route give small differences, never a
    # switch between a clear pass and a collision (a difference of c_col = 3)
    assert np.median(err) < 1e-4
    assert np.mean(err < 2e-2) >= 0.99
    assert err.max() < 0.5
    # and the interactions are there: R2 varies at a good share of decisions
    assert np.mean(np.ptp(r2i, axis=1) > 1e-6) > 0.05


def test_build_features_makes_decision_features(synthetic_recording):
    rec, _, _ = synthetic_recording
    f = build_features([rec])
    assert f.n_vehicles == select_vehicles(rec).sum()
    assert f.n_decisions > 100
    assert np.all(np.diff(f.vehicle) >= 0)
    assert np.all(np.isfinite(f.r1)) and np.all(np.isfinite(f.r2))
    assert set(f.vehicle_class.tolist()) <= {"car", "truck_bus"}
    assert f.settings["horizon_s"] == pytest.approx(2.0)
    assert np.all(f.recording_id == 30)
    # options: another horizon changes the decisions; a bad one is refused
    f3 = build_features(rec, horizon_s=3.0, n_candidates=7)
    assert f3.r1.shape[1] == 7 and f3.n_decisions < f.n_decisions
    from isgmt_data.errors import InputError

    with pytest.raises(InputError):
        build_features(rec, horizon_s=0.15)
    with pytest.raises(InputError):
        build_features([])


def _n_distinct_prefixes(p, steps: int = 2) -> list[int]:
    """Distinct candidate speed prefixes over the first ``steps`` steps, per decision."""
    return [len(np.unique(np.round(p.v[i, :, 1:steps + 1], 6), axis=0)) for i in range(p.v.shape[0])]


def test_relax_time_separates_the_target_laws_prefixes():
    v0 = np.array([0.0, 4.0, 9.0])
    base = candidate_profiles(v0, 14.0, config=CandidateConfig(law="target"))
    same = candidate_profiles(v0, 14.0, config=CandidateConfig(law="target", relax_time=None))
    np.testing.assert_array_equal(base.v, same.v)
    # the target law saturates at a_acc: candidates toward targets above v0 + 0.2 m/s share
    # their first 0.2 s; with a relaxation time they differ from the first step on
    slow = candidate_profiles(v0, 14.0, config=CandidateConfig(law="target", relax_time=3.0))
    assert min(_n_distinct_prefixes(base)) < 8
    assert _n_distinct_prefixes(slow) == [CandidateConfig().n_candidates] * 3
    # still clipped to the acceleration limits and the targets are approached, not passed
    acc = np.diff(slow.v, axis=2) / 0.1
    assert acc.max() <= 2.0 + 1e-9 and acc.min() >= -5.0 - 1e-9
    tgt = CandidateConfig().targets(v0, np.full(3, 14.0))
    up = tgt > v0[:, None]
    assert (slow.v[..., -1][up] <= tgt[up] + 1e-9).all()
    with pytest.raises(ValueError, match="relax_time"):
        CandidateConfig(relax_time=0.0)


def test_chosen_first_swaps_the_choice_into_column_0_and_back():
    a = np.arange(12.0).reshape(3, 4)
    ok = np.array([[1, 0, 1, 1], [1, 1, 0, 1], [0, 1, 1, 1]], bool)
    choice = np.array([2, 0, 3])
    b, okb = chosen_first(choice, a, ok)
    np.testing.assert_array_equal(b[:, 0], a[np.arange(3), choice])
    np.testing.assert_array_equal(b[[0, 2], [2, 3]], a[[0, 2], 0])
    np.testing.assert_array_equal(b[1], a[1])  # choice 0: unchanged
    assert okb[:, 0].all()
    back, okback = chosen_first(choice, b, okb)
    np.testing.assert_array_equal(back, a)
    np.testing.assert_array_equal(okback, ok)
    assert a[0, 0] == 0.0  # the inputs are left alone

