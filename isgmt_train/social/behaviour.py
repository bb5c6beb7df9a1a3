"""The behaviour table: what a social policy does at each β, against fixed egos.

For one social policy (the learned meta-policy or the scripted model), one β (shared by
every social vehicle of the episode: ``beta_mode="scenario"``) and one scripted ego,
``n_episodes`` worlds are run in one batch until each has finished its first episode.
Columns:

- ``social_mean_speed`` [m/s]: mean speed of the present social vehicles over all steps;
- ``yield_rate``: the rate of yielding to the ego at the conflict zone. A *meeting* is a
  social vehicle and the ego both approaching a conflict zone their two routes share
  (front bumper before the zone's entry, at most ``MEET_DISTANCE`` m from it) at the
  same step. It resolves when the first of the two enters the zone; the social vehicle
  *yielded* when the ego entered first. ``yield_rate`` = yielded / resolved meetings;
- ``ego_collision_rate``: episodes that ended in a *contact* of the ego with a social
  vehicle / episodes;
- ``ego_deadlock_rate``: episodes that ended by the simulator's deadlock rule (the ego
  stood, below 0.1 m/s, inside a conflict zone for ``deadlock_time`` = 5 s) / episodes.
  The simulator reports both as the outcome "collision" (and the ego's reward treats
  them alike); they are separate columns here because they mean opposite things about
  the traffic: a contact is traffic that did not yield, a deadlock is traffic (or an ego)
  that yielded until nothing moved;
- ``ego_time_to_goal_s`` [s]: mean episode duration of the successful episodes;
- ``social_collision_rate``: social vehicles in a contact during a step without an ego
  contact (a social–social contact) / social vehicles that took part;
- ``social_deadlock_rate``: social vehicles that stood (below 0.1 m/s) inside one of
  their conflict zones for ``deadlock_time`` without interruption — the ego's deadlock
  rule applied to them; they are not removed — / social vehicles that took part.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from isgmt_data.behaviour import DT
from isgmt_train.sim import core
from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.outcomes import COLLISION, SUCCESS
from isgmt_train.sim.scenarios import layout_for
from isgmt_train.sim.scripted_ego import scripted_ego

__all__ = ["MEET_DISTANCE", "behaviour_row", "behaviour_table", "spearman"]

#: A meeting starts when both vehicles are at most this far before the zone entry [m].
MEET_DISTANCE = 20.0
_COLUMNS = ("social_mean_speed", "yield_rate", "ego_collision_rate", "ego_deadlock_rate", "ego_time_to_goal_s",
            "social_collision_rate", "social_deadlock_rate")


def behaviour_row(social: Any, scenario: str, beta: float, ego: str, n_episodes: int = 500,
                  seed: int = 0, sim_options: dict[str, Any] | None = None) -> dict[str, float]:
    """One row of the table (see the module docstring for the columns).

    Parameters
    ----------
    social : "scripted" or LearnedSocial
    scenario : str
    beta : float
        β of every social vehicle.
    ego : {"scripted-careful", "always-fast"}
    n_episodes : int
        Worlds (one episode each).
    seed : int
    sim_options : dict, optional
        Further ``SimConfig`` keywords (e.g. ``{"diverge_leaders": True}``); not
        ``scenario``, ``beta`` or ``beta_mode``.
    """
    cfg = SimConfig.from_kwargs(scenario=scenario, beta=float(beta), beta_mode="scenario", **(sim_options or {}))
    lay = layout_for(cfg)
    drive = scripted_ego(ego, cfg)
    soc = None if isinstance(social, str) and social == "scripted" else social
    st = core.reset(cfg, seed, n_episodes, layout=lay)
    W, S = n_episodes, cfg.n_social
    half = 0.5 * cfg.vehicle_length
    e_route = lay.ego_route
    K = lay.conf_ok.shape[2]
    running = np.ones(W, bool)
    outcome = np.zeros(W, np.int8)
    length = np.zeros(W, np.int64)
    speed_sum = speed_n = 0.0
    met = np.zeros((W, S, K), bool)
    done_meet = np.zeros((W, S, K), bool)
    vid = st.vehicle_id[:, 1:].copy()
    yielded = resolved = 0
    n_vehicles = 0
    soc_col = soc_dead = 0
    ego_dead = np.zeros(W, bool)
    stand = np.zeros((W, S))  # time each slot's vehicle has stood inside a zone [s]
    stuck = np.zeros((W, S), bool)  # that vehicle reached deadlock_time (counted once)
    step_s = DT * cfg.action_repeat
    for _ in range(cfg.max_steps + 1):
        if not running.any():
            break
        # meetings: ego and slot both approaching a conflict zone of their two routes
        r = st.route[:, 1:]
        ok = lay.conf_ok[e_route][r] & st.valid[:, 1:, None]  # (W, S, K)
        lo_e = lay.conf_alo[e_route][r]
        lo_s = lay.conf_blo[e_route][r]
        to_e = lo_e - (st.s[:, :1, None] + half)
        to_s = lo_s - (st.s[:, 1:, None] + half)
        new_vid = st.vehicle_id[:, 1:]
        fresh = new_vid != vid  # a slot refilled: its meetings start over
        met[fresh] = False
        done_meet[fresh] = False
        vid = new_vid.copy()
        live = ok & running[:, None, None]
        met |= live & (to_e > 0) & (to_e <= MEET_DISTANCE) & (to_s > 0) & (to_s <= MEET_DISTANCE)
        open_ = met & ~done_meet & live
        e_in, s_in = to_e <= 0, to_s <= 0
        res = open_ & (e_in | s_in)
        yielded += int((res & e_in & ~s_in).sum())
        resolved += int(res.sum())
        done_meet |= res
        pres = st.valid[:, 1:] & running[:, None]
        speed_sum += float(st.v[:, 1:][pres].sum())
        speed_n += int(pres.sum())
        st, _, term, trunc, info = core.step(st, drive(core.ego_observation(st)), soc)
        ego_hit = (info["outcome"] == COLLISION) & ~info["deadlock"]  # a contact, not the deadlock rule
        soc_col += int((info["social_collided"] & running[:, None] & ~ego_hit[:, None]).sum())
        same = st.valid[:, 1:] & (st.vehicle_id[:, 1:] == vid)  # slots still holding their vehicle
        inside = core._next_zone(lay, st.route[:, 1:], st.s[:, 1:], half) <= 0.0
        standing = same & inside & (st.v[:, 1:] < core.STANDING_SPEED)
        stand = np.where(standing, stand + step_s, 0.0)
        stuck &= same
        now_stuck = (stand >= cfg.deadlock_time - 1e-9) & ~stuck & running[:, None]
        soc_dead += int(now_stuck.sum())
        stuck |= now_stuck
        end = (term | trunc) & running
        outcome[end] = info["outcome"][end]
        ego_dead[end] = info["deadlock"][end]
        n_vehicles += int(st.n_spawned[end].sum())  # ids 1..n_spawned took part
        length[running] += 1
        running &= ~end
    n = W
    succ = outcome == SUCCESS
    return {
        "beta": float(beta), "ego": ego, "episodes": n,
        "social_mean_speed": speed_sum / max(speed_n, 1),
        "yield_rate": yielded / resolved if resolved else float("nan"),
        "meetings": resolved,
        "ego_collision_rate": float(((outcome == COLLISION) & ~ego_dead).mean()),
        "ego_deadlock_rate": float(((outcome == COLLISION) & ego_dead).mean()),
        "ego_time_to_goal_s": float(length[succ].mean() * DT * cfg.action_repeat) if succ.any() else float("nan"),
        "ego_success_rate": float(succ.mean()),
        "social_collision_rate": soc_col / max(n_vehicles, 1),
        "social_deadlock_rate": soc_dead / max(n_vehicles, 1),
        "social_vehicles": n_vehicles,
    }


def spearman(x, y) -> float:
    """Spearman rank correlation of two 1-d sequences (average ranks for ties)."""
    from scipy.stats import spearmanr

    return float(spearmanr(x, y).statistic)


def behaviour_table(social: Any, scenario: str, betas, egos=("scripted-careful", "always-fast"),
                    n_episodes: int = 500, seed: int = 0,
                    sim_options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Rows at every β for every ego, and the checks of issue 11.

    ``sim_options``: further ``SimConfig`` keywords of every row (:func:`behaviour_row`);
    recorded in the result when given.

    Returns
    -------
    dict
        ``rows`` (list of :func:`behaviour_row` dicts) and ``checks`` per ego:
        ``yield_spearman`` (yield rate vs β), ``collision_spearman`` (the ego's contact
        rate vs β; negative when it falls), ``deadlock_spearman`` (the ego's deadlock
        rate vs β), ``mean_social_collision_rate``, ``mean_social_deadlock_rate``.
    """
    rows = [behaviour_row(social, scenario, b, e, n_episodes, seed, sim_options) for e in egos for b in betas]
    checks = {}
    for e in egos:
        rs = [r for r in rows if r["ego"] == e]
        b = [r["beta"] for r in rs]
        checks[e] = {"yield_spearman": spearman(b, [r["yield_rate"] for r in rs]),
                     "collision_spearman": spearman(b, [r["ego_collision_rate"] for r in rs]),
                     "deadlock_spearman": spearman(b, [r["ego_deadlock_rate"] for r in rs]),
                     "mean_social_collision_rate": float(np.mean([r["social_collision_rate"] for r in rs])),
                     "mean_social_deadlock_rate": float(np.mean([r["social_deadlock_rate"] for r in rs]))}
    out = {"rows": rows, "checks": checks, "columns": list(_COLUMNS), "n_episodes": n_episodes}
    if sim_options:
        out["sim_options"] = dict(sim_options)
    return out
