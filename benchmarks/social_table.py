"""Print the must-show tables of a social policy's sidecar (``social.json``) as Markdown.

Usage::

    python benchmarks/social_table.py isgmt_train/social/data/t-intersection/social.json
"""

from __future__ import annotations

import json
import sys


def _f(x, spec=".3f") -> str:
    return "n/a" if x is None else format(x, spec)


def tables(meta: dict) -> str:
    """The behaviour table, the checks, the guide KLs, the interpolation and the cost."""
    out = [f"**{meta['scenario']}** (c = {meta['c']}, d = {meta['d']}, {meta['steps']:,} world steps, "
           f"seed {meta['seed']}; actions {meta['behaviour_table'].get('actions', 'deterministic')}, "
           f"{meta['behaviour_table']['n_episodes']} episodes per row)", "",
           "| ego | β | social speed [m/s] | yield rate (meetings) | ego collision | ego deadlock | "
           "ego success | ego time to goal [s] | social–social collision | social deadlock |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in meta["behaviour_table"]["rows"]:
        out.append(f"| {r['ego']} | {r['beta']:g} | {_f(r['social_mean_speed'], '.2f')} | "
                   f"{_f(r['yield_rate'])} ({r['meetings']}) | {_f(r['ego_collision_rate'])} | "
                   f"{_f(r.get('ego_deadlock_rate'))} | {_f(r.get('ego_success_rate'))} | "
                   f"{_f(r['ego_time_to_goal_s'], '.1f')} | "
                   f"{_f(r['social_collision_rate'], '.4f')} | {_f(r.get('social_deadlock_rate'), '.4f')} |")
    out += ["", "| ego | Spearman(yield rate, β) | Spearman(ego collision, β) | Spearman(ego deadlock, β) | "
            "mean social–social collision | mean social deadlock |", "|---|---|---|---|---|---|"]
    for e, c in meta["behaviour_table"]["checks"].items():
        out.append(f"| {e} | {_f(c['yield_spearman'], '+.2f')} | {_f(c['collision_spearman'], '+.2f')} | "
                   f"{_f(c.get('deadlock_spearman'), '+.2f')} | {_f(c['mean_social_collision_rate'], '.4f')} | "
                   f"{_f(c.get('mean_social_deadlock_rate'), '.4f')} |")
    rep = meta["guide_reproduction"]
    out += ["", "| β̄ | " + " | ".join(f"{r['beta_bar']:g}" for r in rep) + " |", "|---" * (len(rep) + 1) + "|",
            "| KL(π*_β̄ ‖ π(·,β̄)) | " + " | ".join(_f(r["kl_meta"], ".4f") for r in rep) + " |",
            "| KL to neighbouring guides | " + " | ".join(_f(r["kl_neighbours"], ".4f") for r in rep) + " |"]
    it = meta["interpolation"]
    out += ["", "| β (always-fast ego) | social speed | yield rate | ego collision |", "|---|---|---|---|"]
    for r in it["rows"]:
        out.append(f"| {r['beta']:g} | {_f(r['social_mean_speed'], '.2f')} | {_f(r['yield_rate'])} | "
                   f"{_f(r['ego_collision_rate'])} |")
    out.append(f"\nβ = 0.25 between β = 0 and 0.5: {it['between']}")
    c = meta["training_cost"]
    out.append(f"\nTraining: {c['wall_time_s']:.0f} s wall, {c['world_steps_per_s']:,.0f} env (world) steps/s, "
               f"{c['agent_steps_per_s']:,.0f} agent steps/s, {c['agent_steps'] / (c['guides']['slot_steps'] + c['meta']['slot_steps']):.2f} "
               f"of the slots present; {c['vs_authors']:.1f}× the authors' 245 env steps/s.")
    return "\n".join(out)


if __name__ == "__main__":
    for p in sys.argv[1:]:
        print(tables(json.loads(open(p, encoding="utf-8").read())))
        print()
