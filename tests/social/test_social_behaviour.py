"""The behaviour table's yielding rate on policies whose answer is known."""

from __future__ import annotations

import numpy as np

from isgmt_train.social.behaviour import behaviour_row, spearman


class ConstantSpeed:
    """Every social slot asks for the same speed action."""

    def __init__(self, action: int) -> None:
        self.action = action

    def decide(self, state):
        return np.full((state.n_worlds, state.n_vehicles - 1), self.action, np.int64)


def test_a_social_policy_that_stands_still_always_yields():
    row = behaviour_row(ConstantSpeed(0), "t-intersection", 1.0, "always-fast", n_episodes=40, seed=1)
    assert row["meetings"] > 5
    assert row["yield_rate"] == 1.0
    assert row["social_mean_speed"] < 1.0


def test_a_fast_social_policy_yields_less_than_a_slow_one():
    fast = behaviour_row(ConstantSpeed(2), "t-intersection", 1.0, "always-fast", n_episodes=60, seed=1)
    slow = behaviour_row(ConstantSpeed(1), "t-intersection", 1.0, "always-fast", n_episodes=60, seed=1)
    assert fast["meetings"] > 5 and slow["meetings"] > 5
    assert fast["yield_rate"] < slow["yield_rate"]
    assert fast["social_mean_speed"] > slow["social_mean_speed"]
    assert 0 <= fast["ego_collision_rate"] <= 1 and fast["episodes"] == 60


def test_spearman_of_a_monotone_sequence():
    assert spearman([1, 2, 3, 4], [0.1, 0.2, 0.25, 0.9]) == 1.0
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == -1.0


def _recount(social, scenario, beta, ego, n_episodes, seed):
    """The ego's contacts / deadlocks and the social deadlocks counted per world in plain Python."""
    from isgmt_data.behaviour import DT
    from isgmt_train.sim import core
    from isgmt_train.sim.config import SimConfig
    from isgmt_train.sim.outcomes import COLLISION
    from isgmt_train.sim.scenarios import layout_for
    from isgmt_train.sim.scripted_ego import scripted_ego

    cfg = SimConfig.from_kwargs(scenario=scenario, beta=beta, beta_mode="scenario")
    lay = layout_for(cfg)
    drive = scripted_ego(ego, cfg)
    st = core.reset(cfg, seed, n_episodes, layout=lay)
    half = 0.5 * cfg.vehicle_length
    running = [True] * n_episodes
    contact = dead = 0
    stood: dict[tuple[int, int], float] = {}  # (world, vehicle id) -> time standing in a zone [s]
    stuck: set[tuple[int, int]] = set()
    for _ in range(cfg.max_steps + 1):
        if not any(running):
            break
        st, _, term, trunc, info = core.step(st, drive(core.ego_observation(st)), social)
        for w in range(n_episodes):
            if not running[w]:
                continue
            for i in range(1, st.n_vehicles):
                if not st.valid[w, i]:
                    continue
                key = (w, int(st.vehicle_id[w, i]))
                lo, hi = lay.zone_lo[st.route[w, i]], lay.zone_hi[st.route[w, i]]
                front, rear = st.s[w, i] + half, st.s[w, i] - half
                inside = any(front >= a and rear <= b for a, b in zip(lo, hi, strict=True) if a == a)
                stood[key] = stood.get(key, 0.0) + DT if inside and st.v[w, i] < 0.1 else 0.0
                if stood[key] >= cfg.deadlock_time - 1e-9:
                    stuck.add(key)
            if term[w] or trunc[w]:
                running[w] = False
                if info["outcome"][w] == COLLISION:
                    dead += bool(info["deadlock"][w])
                    contact += not info["deadlock"][w]
    return contact / n_episodes, dead / n_episodes, len(stuck)


def test_contacts_and_deadlocks_are_separate_columns_counted_as_defined():
    # social vehicles that never move: the always-fast ego runs into them or stands behind
    # them in a zone; the ones standing inside a zone at the start are social deadlocks
    for scen in ("roundabout", "t-intersection"):
        row = behaviour_row(ConstantSpeed(0), scen, 1.0, "always-fast", n_episodes=30, seed=3)
        contact, dead, stuck = _recount(ConstantSpeed(0), scen, 1.0, "always-fast", 30, 3)
        assert row["ego_collision_rate"] == contact
        assert row["ego_deadlock_rate"] == dead
        assert row["social_deadlock_rate"] * row["social_vehicles"] == stuck
        assert row["social_collision_rate"] == 0.0  # standing vehicles never touch each other
    assert row["ego_collision_rate"] + row["ego_deadlock_rate"] > 0


def test_sim_options_reach_the_rows_and_are_recorded():
    """The careful ego's roundabout contacts are rear-end contacts just past a split (docs/social.md):
    ``diverge_leaders`` removes them, so the option must reach the simulator of every row."""
    from isgmt_train.social.behaviour import behaviour_table

    kw = {"egos": ("scripted-careful",), "n_episodes": 100, "seed": 2033}
    off = behaviour_table("scripted", "roundabout", [1.0], **kw)
    on = behaviour_table("scripted", "roundabout", [1.0], sim_options={"diverge_leaders": True}, **kw)
    assert off["rows"][0]["ego_collision_rate"] > 0.03
    assert on["rows"][0]["ego_collision_rate"] == 0.0
    assert on["sim_options"] == {"diverge_leaders": True} and "sim_options" not in off
