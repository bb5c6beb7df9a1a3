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


def measure(policy, beta: float, episodes: int, with_probs: bool) -> dict:
    """The arm's numbers at one β (see the module docstring)."""
    from isgmt_train.social.behaviour import behaviour_row

    ret = social_returns(policy, SCENARIO, beta, "scripted-careful", 128, 300)
    row = {"beta": beta, "returns": {k: ret[k] for k in ("vehicles", "exit", "collide_ego", "collide_social",
                                                         "cut", "return_g0.99", "return_g0.99_finished")}}
    for ego in ("always-fast", "scripted-careful"):
        b = behaviour_row(policy, SCENARIO, beta, ego, episodes, TABLE_SEED)
        row[ego] = {k: b.get(k) for k in ("social_mean_speed", "yield_rate", "ego_collision_rate",
                                          "ego_deadlock_rate", "social_collision_rate")}
    if with_probs:
        row["probs"] = brake_split(policy, beta)
    return row


def _line(name: str, r: dict) -> str:
    ret, fast = r["returns"], r["always-fast"]
    s = (f"{name} β={r['beta']:+.1f}: contacts {ret['collide_social']:.3f} exit {ret['exit']:.3f} "
         f"G.99 {ret['return_g0.99']:+.3f} | fast ego: yield {fast['yield_rate']:.3f} "
         f"soc-soc {fast['social_collision_rate']:.4f} ego CR {fast['ego_collision_rate']:.3f} | careful ego: "
         f"soc-soc {r['scripted-careful']['social_collision_rate']:.4f}")
    if "probs" in r:
        pb, po = r["probs"]["p_rule_brakes"], r["probs"]["p_other"]
        s += f" | p(stop,4.5,9) rule brakes {np.round(pb, 3).tolist()} other {np.round(po, 3).tolist()}"
    return s


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--epochs", type=int, default=3)
    p.add_argument("--minibatch", type=int, default=8192)
    p.add_argument("--block", type=int, default=1)
    p.add_argument("--init", default="random")
    p.add_argument("--timesteps", type=int, default=240_000, help="world steps of the guide phase")
    p.add_argument("--betas", default="0,3")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--reference", action="store_true", help="scripted, GapRule and all-9 m/s instead of training")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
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
        ppo = PPOConfig(epochs=args.epochs, minibatch=args.minibatch, sample_block=args.block)
        kw = {"init": args.init} if args.init != "random" else {}
        cfg = SocialTrainConfig(scenario=SCENARIO, timesteps=2 * args.timesteps, seed=SEED, ppo=ppo, **kw)
        guides, hist, cost = train_guides(cfg, args.timesteps,
                                          lambda d, t: print(f"{d}/{t} world steps, "
                                                             f"{time.perf_counter() - t0:.0f} s", flush=True))
        out.update({"epochs": args.epochs, "minibatch": args.minibatch, "sample_block": args.block,
                    "init": args.init, "timesteps": args.timesteps, "training_cost": cost,
                    "history": hist})
        print(f"trained in {cost['wall_time_s']:.0f} s; reward/agent step first {hist[0]['mean_reward']:.4f} "
              f"last 3 {np.mean([h['mean_reward'] for h in hist[-3:]]):.4f}", flush=True)
        for beta in betas:
            k = int(np.argmin(np.abs(BETA_BARS - beta)))
            r = measure(guide_head(guides, k, args.block), beta, args.episodes, with_probs=True)
            rows.append(r)
            print(_line(f"e{args.epochs}/m{args.minibatch}/b{args.block}/{args.init}", r), flush=True)
        out["rows"] = rows
    out["wall_s"] = time.perf_counter() - t0
    if args.json:
        from isgmt_data._atomic import write_text_atomic

        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(args.json, json.dumps(out, indent=1, default=float))
    return out


if __name__ == "__main__":
    main()
