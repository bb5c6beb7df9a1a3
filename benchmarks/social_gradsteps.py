"""Roundabout guides under different PPO settings: do they learn to read their conflicts?

One arm per call (one training process at a time on this machine): train the nine
guides (``train_guides``, the guide phase of ``isgmt-train social``) for ``--timesteps``
world steps with the given ``epochs`` / ``minibatch`` / ``sample_block`` (and
``--init``), then measure the guide heads at ``--betas`` (every social vehicle at that
β, ``beta_mode="scenario"``):

- ``social_returns`` of ``benchmarks/social_returns.py`` (scripted-careful ego, 128
  worlds × 300 steps, seed 4242): the social–social contact rate per vehicle, the exit
  rate and the γ = 0.99 discounted return per vehicle, the quantities the
  docs/social.md comparison with ``GapRule`` uses;
- ``behaviour_row`` against both scripted egos (``--episodes`` episodes, seed 2033):
  yield rate, ego contact rate, social–social collision rate;
- the head's action probabilities on states visited by the scripted traffic (same β,
  scripted-careful ego, 128 worlds × 300 steps, seed 4242), split into the states where
  ``GapRule`` brakes and the others: a policy that reads the conflict blocks puts more
  mass on "stop" where the rule brakes.

``--reference`` measures the scripted model, ``GapRule``, the discretised scripted model
that ``--init imitation`` clones (``ScriptedExpert``) and "every vehicle 9 m/s" with the
same functions instead (no training). Usage::

    python benchmarks/social_gradsteps.py --epochs 10 --minibatch 2048 --block 1 \
        --json benchmarks/social_gradsteps/e10_m2048_b1.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from social_returns import GapRule, social_returns  # noqa: E402

SCENARIO = "roundabout"
SEED = 2026
TABLE_SEED = 2033


def guide_head(guides, k: int, block: int):
    """Guide ``k`` of a :class:`GuidePolicies` as the simulator's ``LearnedSocial`` (sampled)."""
    from isgmt_train.sim.learned_social import LearnedSocial, network_spec

    n = guides.n_actions
    layers = [(lin.weight.detach().numpy(), lin.bias.detach().numpy()) for lin in guides.actor.layers]
    w, b = layers[-1]
    layers[-1] = (w[k * n:(k + 1) * n], b[k * n:(k + 1) * n])
    return LearnedSocial(layers, network_spec(guides.actor.hidden, n, guides.actor.activation, block))


def brake_split(policy, beta: float, n_worlds: int = 128, n_steps: int = 300, seed: int = 4242) -> dict:
    """Mean action probabilities of ``policy`` where ``GapRule`` brakes and elsewhere (scripted traffic's states)."""
    from isgmt_train.sim import core
    from isgmt_train.sim.config import SimConfig
    from isgmt_train.sim.multiagent import agent_observations
    from isgmt_train.sim.scenarios import layout_for
    from isgmt_train.sim.scripted_ego import scripted_ego

    cfg = SimConfig.from_kwargs(scenario=SCENARIO, beta=float(beta), beta_mode="scenario")
    lay = layout_for(cfg)
    drive = scripted_ego("scripted-careful", cfg)
    st = core.reset(cfg, seed, n_worlds, layout=lay)
    rule = GapRule()
    sums = {True: np.zeros(policy.n_actions), False: np.zeros(policy.n_actions)}
    counts = {True: 0, False: 0}
    for _ in range(n_steps):
        pres = st.valid[:, 1:]
        if pres.any():
            o = agent_observations(st)[pres]
            lg = policy.logits(o).astype(np.float64)
            p = np.exp(lg - lg.max(1, keepdims=True))
            p /= p.sum(1, keepdims=True)
            brakes = rule.decide(st)[pres] == 0
            for m in (True, False):
                sums[m] += p[brakes == m].sum(0)
                counts[m] += int((brakes == m).sum())
        new, _, term, trunc, _ = core.step(st, drive(core.ego_observation(st)), None)
        st = core.reset_worlds(new, term | trunc)
    return {"states_rule_brakes": counts[True], "states_other": counts[False],
            "p_rule_brakes": (sums[True] / max(counts[True], 1)).tolist(),
            "p_other": (sums[False] / max(counts[False], 1)).tolist()}


def measure(policy, beta: float, episodes: int, with_probs: bool, rows_only: bool = False) -> dict:
    """The arm's numbers at one β (see the module docstring); ``rows_only``: the behaviour rows only."""
    from isgmt_train.social.behaviour import behaviour_row

    row: dict = {"beta": beta}
    if not rows_only:
        ret = social_returns(policy, SCENARIO, beta, "scripted-careful", 128, 300)
        row["returns"] = {k: ret[k] for k in ("vehicles", "exit", "collide_ego", "collide_social", "cut",
                                              "return_g0.99", "return_g0.99_finished")}
    for ego in ("always-fast", "scripted-careful"):
        b = behaviour_row(policy, SCENARIO, beta, ego, episodes, TABLE_SEED)
        row[ego] = {k: b.get(k) for k in ("social_mean_speed", "yield_rate", "ego_collision_rate",
                                          "ego_deadlock_rate", "social_collision_rate")}
    if with_probs and not rows_only:
        row["probs"] = brake_split(policy, beta)
    return row


def _line(name: str, r: dict) -> str:
    fast = r["always-fast"]
    if "returns" not in r:
        return (f"{name} β={r['beta']:+.1f}: fast ego: yield {fast['yield_rate']:.3f} soc-soc "
                f"{fast['social_collision_rate']:.4f} ego CR {fast['ego_collision_rate']:.3f} | careful ego: yield "
                f"{r['scripted-careful']['yield_rate']:.3f} soc-soc {r['scripted-careful']['social_collision_rate']:.4f}")
    ret = r["returns"]
    s = (f"{name} β={r['beta']:+.1f}: contacts {ret['collide_social']:.3f} exit {ret['exit']:.3f} "
         f"G.99 {ret['return_g0.99']:+.3f} | fast ego: yield {fast['yield_rate']:.3f} "
         f"soc-soc {fast['social_collision_rate']:.4f} ego CR {fast['ego_collision_rate']:.3f} | careful ego: "
         f"soc-soc {r['scripted-careful']['social_collision_rate']:.4f}")
    if "probs" in r:
        pb, po = r["probs"]["p_rule_brakes"], r["probs"]["p_other"]
        s += f" | p(stop,4.5,9) rule brakes {np.round(pb, 3).tolist()} other {np.round(po, 3).tolist()}"
    return s


def table(paths) -> str:
    """Markdown rows of the arms' JSON files (one row per arm and β)."""
    lines = ["| arm | β | contacts / vehicle | exit | G(γ=0.99) / vehicle | yield (fast ego) | soc–soc CR (fast / careful ego) "
             "| fast ego CR | p(stop, 4.5, 9) where GapRule brakes | elsewhere |", "|" + "---|" * 10]
    for path in paths:
        d = json.loads(Path(path).read_text(encoding="utf-8"))
        for r in d["rows"]:
            if "epochs" in d:
                name = f"e{d['epochs']}/m{d['minibatch']}/b{d['sample_block']}"
                if d.get("gae_lambda", 0.95) != 0.95:
                    name += f"/λ{d['gae_lambda']:g}"
                if d.get("clone_kl"):
                    name += f"/KL-to-clone {d['clone_kl']:g}" + (" annealed" if d.get("clone_kl_anneal") else "")
                if d.get("ent_coef", 0.005) != 0.005:
                    name += f"/ent{d['ent_coef']:g}"
                if d.get("init", "random") != "random":
                    name += f", {d['init']}:{d['expert']}" + (f"+DAgger{d['rounds']}" if d.get("rounds") else "")
                if not d.get("history"):
                    name += ", before PPO"
            else:
                name = r["behaviour"]
            ret = r["returns"]
            cells = [name, f"{r['beta']:g}", f"{ret['collide_social']:.3f}", f"{ret['exit']:.3f}",
                     f"{ret['return_g0.99']:.2f}"]
            if "always-fast" in r:
                f, c = r["always-fast"], r["scripted-careful"]
                cells += [f"{f['yield_rate']:.3f}", f"{f['social_collision_rate']:.4f} / {c['social_collision_rate']:.4f}",
                          f"{f['ego_collision_rate']:.3f}"]
            else:
                cells += ["", "", ""]
            if "probs" in r:
                cells += [" ".join(f"{x:.3f}" for x in r["probs"]["p_rule_brakes"]),
                          " ".join(f"{x:.3f}" for x in r["probs"]["p_other"])]
            else:
                cells += ["", ""]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> dict:
    global SCENARIO
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="roundabout", help="roundabout (the arms of docs/social.md) | t-intersection")
    p.add_argument("--epochs", type=int, default=3)
    p.add_argument("--minibatch", type=int, default=8192)
    p.add_argument("--block", type=int, default=1)
    p.add_argument("--gae-lambda", type=float, default=0.95)
    p.add_argument("--ent-coef", type=float, default=0.005)
    p.add_argument("--init", default="random", help="random | imitation (0 --timesteps: the cloned start)")
    p.add_argument("--expert", default="scripted", help="imitation expert: scripted | gap-rule | gap-rule-ego")
    p.add_argument("--rounds", type=int, default=3, help="DAgger rounds of the imitation")
    p.add_argument("--imitation-epochs", type=int, default=4, help="behaviour-cloning epochs per round")
    p.add_argument("--timesteps", type=int, default=240_000, help="world steps of the guide phase")
    p.add_argument("--betas", default="0,3")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--clone-kl", type=float, default=0.0,
                   help="with --init imitation: add C·KL(clone ‖ π) on the visited states to the PPO loss "
                        "(SocialTrainConfig.clone_kl; AlphaStar's regulariser towards the supervised policy)")
    p.add_argument("--clone-kl-anneal", action="store_true", help="the clone KL's weight linearly to 0 over the phase")
    p.add_argument("--rows-only", action="store_true", help="only the behaviour rows (and their Spearman ρ)")
    p.add_argument("--reference", action="store_true", help="scripted, GapRule and all-9 m/s instead of training")
    p.add_argument("--json", default=None)
    p.add_argument("--table", nargs="+", default=None, help="print the markdown table of these JSON files and stop")
    args = p.parse_args(argv)
    SCENARIO = args.scenario
    if args.table:
        print(table(args.table))
        return {}
    import torch

    from isgmt_train.social.guides import BETA_BARS
    from isgmt_train.social.ppo import PPOConfig
    from isgmt_train.social.train import SocialTrainConfig, train_guides

    torch.set_num_threads(1)
    betas = [float(b) for b in args.betas.split(",")]
    t0 = time.perf_counter()
    out: dict = {"scenario": SCENARIO, "seed": SEED, "betas": betas, "episodes": args.episodes}
    rows = []
    if args.reference:
        for beta in betas:
            from isgmt_train.social.imitation import ScriptedExpert

            for name, pol in (("scripted", "scripted"), ("rule", GapRule()), ("expert", ScriptedExpert()),
                              ("fast", None)):
                if name == "fast":
                    r = {"beta": beta, "returns": social_returns("fast", SCENARIO, beta, "scripted-careful",
                                                                 128, 300)}
                    rows.append({"behaviour": name, **r})
                    print(f"{name} β={beta:+.1f}: contacts {r['returns']['collide_social']:.3f} "
                          f"G.99 {r['returns']['return_g0.99']:+.3f}", flush=True)
                    continue
                r = measure(pol, beta, args.episodes, with_probs=False)
                rows.append({"behaviour": name, **r})
                print(_line(name, r), flush=True)
        out["rows"] = rows
    else:
        ppo = PPOConfig(epochs=args.epochs, minibatch=args.minibatch, sample_block=args.block,
                        gae_lambda=args.gae_lambda, ent_coef=args.ent_coef)
        kw = ({"init": args.init, "imitation_expert": args.expert, "imitation_rounds": args.rounds,
               "imitation_epochs": args.imitation_epochs, "clone_kl": args.clone_kl,
               "clone_kl_anneal": args.clone_kl_anneal} if args.init != "random" else {})
        cfg = SocialTrainConfig(scenario=SCENARIO, timesteps=max(2 * args.timesteps, 2), seed=SEED, ppo=ppo, **kw)
        prog = lambda d, t: print(f"{d}/{t} world steps, {time.perf_counter() - t0:.0f} s", flush=True)  # noqa: E731
        guides, hist, cost = train_guides(cfg, args.timesteps, prog)
        out.update({"epochs": args.epochs, "minibatch": args.minibatch, "sample_block": args.block,
                    "gae_lambda": args.gae_lambda, "ent_coef": args.ent_coef, "clone_kl": args.clone_kl,
                    "clone_kl_anneal": args.clone_kl_anneal,
                    "init": args.init, "expert": args.expert if args.init != "random" else None,
                    "rounds": args.rounds if args.init != "random" else None,
                    "imitation_epochs": args.imitation_epochs if args.init != "random" else None,
                    "timesteps": args.timesteps, "training_cost": cost,
                    "history": hist})
        if "imitation" in cost:
            bc = cost["imitation"]["history"]
            print(f"imitation: loss {bc[0]['imitation_loss']:.3f} -> {bc[-1]['imitation_loss']:.3f}, accuracy "
                  f"{bc[0]['accuracy']:.3f} -> {bc[-1]['accuracy']:.3f}", flush=True)
        if hist:
            print(f"trained in {cost['wall_time_s']:.0f} s; reward/agent step first {hist[0]['mean_reward']:.4f} "
                  f"last 3 {np.mean([h['mean_reward'] for h in hist[-3:]]):.4f}", flush=True)
        for beta in betas:
            k = int(np.argmin(np.abs(BETA_BARS - beta)))
            r = measure(guide_head(guides, k, args.block), beta, args.episodes, with_probs=True,
                        rows_only=args.rows_only)
            rows.append(r)
            tag = args.init if args.init == "random" else f"{args.init}:{args.expert}:dagger{args.rounds}"
            print(_line(f"e{args.epochs}/m{args.minibatch}/b{args.block}/λ{args.gae_lambda:g}/{tag}", r), flush=True)
        out["rows"] = rows
        if len(rows) > 2:
            from isgmt_train.social.behaviour import spearman

            out["spearman"] = {ego: {c: spearman(betas, [r[ego][c] for r in rows])
                                     for c in ("yield_rate", "ego_collision_rate")}
                               for ego in ("always-fast", "scripted-careful")}
            out["mean_social_collision_rate"] = {ego: float(np.mean([r[ego]["social_collision_rate"] for r in rows]))
                                                 for ego in ("always-fast", "scripted-careful")}
            print("Spearman", out["spearman"], "mean soc-soc", out["mean_social_collision_rate"], flush=True)
    out["wall_s"] = time.perf_counter() - t0
    if args.json:
        from isgmt_data._atomic import write_text_atomic

        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(args.json, json.dumps(out, indent=1, default=float))
    return out


if __name__ == "__main__":
    main()
