"""Probe (no training): GapRule plus a β-dependent yield to the ego, over the behaviour table's nine β.

A candidate β-dependent expert for ``--init imitation`` (docs/social.md, "Left"): GapRule
(which ignores the ego: its conflict blocks hold social vehicles only) and, in addition,
a stop when the vehicle is within ``ego_horizon`` m of its next zone, the ego is within
40 m and reaches its own next zone less than ``m0 + k·(β + 1)`` s after the vehicle
would reach its one (a larger margin, more yielding, with β). Prints the rows of
``behaviour_row`` (roundabout, 200 episodes, seed 2033) and their Spearman ρ. Usage::

    python benchmarks/social_beta_rule_probe.py ['{"m0": 0.5, "k": 0.75}']
"""

import json
import sys

import numpy as np

from isgmt_train.social.behaviour import behaviour_row, spearman
from isgmt_train.social.imitation import GapRule


class BetaGapRule(GapRule):
    """GapRule + the β-dependent yield to the ego of the module docstring (distances in m, times in s)."""

    def __init__(self, horizon=15.0, ego_horizon=20.0, m0=0.5, k=0.75):
        super().__init__(horizon)
        self.eh, self.m0, self.k = ego_horizon, m0, k

    def decide(self, state):
        """Speed actions (n_worlds, n_social)."""
        from isgmt_train.sim.multiagent import agent_observations

        a = super().decide(state)
        R, vref = state.config.obs_range, state.layout.v_ref
        o = agent_observations(state)
        beta = o[..., 1]
        v_own = o[..., 2] * vref
        d_own = o[..., 4] * R
        vx, vy = o[..., 9] * vref + v_own, o[..., 10] * vref  # the ego's velocity in the own frame
        v_e = np.hypot(vx, vy)
        d_e = o[..., 11] * R
        t_own = d_own / np.maximum(v_own, 1.0)
        t_e = d_e / np.maximum(v_e, 1.0)
        margin = self.m0 + self.k * (beta + 1.0)
        ego_near = np.hypot(o[..., 7], o[..., 8]) * R < 40.0
        wait = (o[..., 0] > 0) & (d_own > 0) & (d_own < self.eh) & (d_e > 0) & ego_near & (t_e < t_own + margin)
        return np.where(wait, 0, a)


def main() -> None:
    pol = BetaGapRule(**(json.loads(sys.argv[1]) if len(sys.argv) > 1 else {}))
    betas = [-1, -0.5, 0, 0.5, 1, 1.5, 2, 2.5, 3]
    rows = {e: [behaviour_row(pol, "roundabout", b, e, 200, 2033) for b in betas] for e in ("always-fast", "scripted-careful")}
    for e, rs in rows.items():
        print(e, "yield", [round(r["yield_rate"], 3) for r in rs], "egoCR", [round(r["ego_collision_rate"], 3) for r in rs],
              "socsoc", [round(r["social_collision_rate"], 4) for r in rs])
        print(e, "yield rho", spearman(betas, [r["yield_rate"] for r in rs]), "egoCR rho", spearman(betas, [r["ego_collision_rate"] for r in rs]),
              "mean socsoc", np.mean([r["social_collision_rate"] for r in rs]), "deadlock", [round(r.get("ego_deadlock_rate", 0), 3) for r in rs])


if __name__ == "__main__":
    main()
