"""The behaviour table of :class:`~isgmt_train.social.imitation.EgoGapRule` (no training) beside the scripted model's.

The candidate β-dependent expert of ``--init imitation`` (docs/social.md, "A β-dependent
expert that sees the ego"): GapRule plus the ego as a conflict block with the accepted
margin ``margin0 + margin_slope·(β + 1)`` [s]. Rows of ``behaviour_table`` over the nine
β̄, both scripted egos, ``--episodes`` worlds per row, seed 2033 (the tables' seed); the
scripted model's table (``--reference``) and plain GapRule's (``--gap-rule``) are run
with the same episodes and seed in the same call; ``--diverge-leaders`` runs every table
with ``SimConfig.diverge_leaders`` (recorded as ``sim_options``). Usage::

    python benchmarks/social_ego_rule.py --scenario roundabout [--margin0 0.5 --margin-slope 0.75]
        [--horizon 15] [--ego-speed-floor 0.1] [--priority-relief 0] [--episodes 200] [--reference] [--gap-rule]
        [--diverge-leaders] [--json OUT]
    python benchmarks/social_ego_rule.py --table benchmarks/social_ego_rule/*.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

SEED = 2026 + 7


def summary(name: str, table: dict) -> None:
    """Print the rows' key columns and the checks of one table."""
    for e, c in table["checks"].items():
        rs = [r for r in table["rows"] if r["ego"] == e]
        col = lambda k, nd=3, rs=rs: " ".join(f"{r[k]:.{nd}f}" for r in rs)  # noqa: E731
        print(f"{name} / {e}: yield {col('yield_rate')} | ego CR {col('ego_collision_rate')} | "
              f"ego DL {col('ego_deadlock_rate')} | soc-soc {col('social_collision_rate', 4)} | "
              f"speed {col('social_mean_speed', 2)}")
        print(f"{name} / {e}: yield rho {c['yield_spearman']:+.2f}, ego CR rho {c['collision_spearman']:+.2f}, "
              f"ego DL rho {c['deadlock_spearman']:+.2f}, mean soc-soc {c['mean_social_collision_rate']:.4f}, "
              f"mean soc DL {c['mean_social_deadlock_rate']:.4f}", flush=True)


def table(paths) -> str:
    """Markdown rows (one per table and ego) of the JSON files this script wrote."""
    lines = ["| scenario | policy | ego | yield β = −1 → 3 (ρ) | ego contact rate β = −1 → 3 (ρ) | ego deadlock rate "
             "(mean) | soc–soc CR mean | social speed [m/s] |", "|" + "---|" * 8]
    for path in paths:
        d = json.loads(Path(path).read_text(encoding="utf-8"))
        for name, tab in d["tables"].items():
            for e, c in tab["checks"].items():
                rs = [r for r in tab["rows"] if r["ego"] == e]
                f = lambda x: "nan" if x is None else f"{x:+.2f}"  # noqa: E731
                y = [r["yield_rate"] for r in rs]
                cr = [r["ego_collision_rate"] for r in rs]
                opt = " (diverge_leaders)" if (d.get("sim_options") or {}).get("diverge_leaders") else ""
                lines.append(
                    f"| {d['scenario']} | {name}{opt} | {e} | {_n(y[0])} → {_n(y[-1])} ({f(c['yield_spearman'])}) | "
                    f"{cr[0]:.3f} → {cr[-1]:.3f} ({f(c['collision_spearman'])}) | "
                    f"{sum(r['ego_deadlock_rate'] for r in rs) / len(rs):.3f} | {c['mean_social_collision_rate']:.4f} | "
                    f"{rs[0]['social_mean_speed']:.2f} → {rs[-1]['social_mean_speed']:.2f} |")
    return "\n".join(lines)


def _n(x) -> str:
    return "nan" if x is None else f"{x:.3f}"


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="roundabout")
    p.add_argument("--margin0", type=float, default=0.5)
    p.add_argument("--margin-slope", type=float, default=0.75)
    p.add_argument("--horizon", type=float, default=15.0)
    p.add_argument("--ego-speed-floor", type=float, default=0.1)
    p.add_argument("--priority-relief", type=float, default=0.0)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--reference", action="store_true", help="also the scripted model's table")
    p.add_argument("--gap-rule", action="store_true", help="also plain GapRule's table")
    p.add_argument("--diverge-leaders", action="store_true", help="SimConfig.diverge_leaders=True in every table")
    p.add_argument("--json", default=None)
    p.add_argument("--table", nargs="+", default=None, help="print the markdown rows of these JSON files and stop")
    args = p.parse_args(argv)
    if args.table:
        print(table(args.table))
        return {}
    from isgmt_train.social.behaviour import behaviour_table
    from isgmt_train.social.guides import BETA_BARS
    from isgmt_train.social.imitation import EgoGapRule, GapRule

    pols = {f"ego-rule m0={args.margin0} k={args.margin_slope} h={args.horizon} floor={args.ego_speed_floor} relief={args.priority_relief}":
            EgoGapRule(args.horizon, args.margin0, args.margin_slope, args.ego_speed_floor, args.priority_relief)}
    if args.gap_rule:
        pols["gap-rule"] = GapRule(args.horizon)
    if args.reference:
        pols["scripted"] = "scripted"
    opts = {"diverge_leaders": True} if args.diverge_leaders else None
    out = {"scenario": args.scenario, "episodes": args.episodes, "seed": SEED, "sim_options": opts or {}, "tables": {}}
    for name, pol in pols.items():
        t0 = time.perf_counter()
        out["tables"][name] = tab = behaviour_table(pol, args.scenario, BETA_BARS, n_episodes=args.episodes, seed=SEED,
                                                    sim_options=opts)
        tab["wall_time_s"] = time.perf_counter() - t0
        summary(name, tab)
    if args.json:
        from isgmt_data._atomic import write_text_atomic
        from isgmt_train.social.run import json_safe

        write_text_atomic(args.json, json.dumps(json_safe(out), indent=2))
    return out


if __name__ == "__main__":
    main()
