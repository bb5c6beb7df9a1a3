"""How faithfully does the ``gap-rule-ego`` clone stop for the ego? (guides' imitation only, no PPO)

Clones ``EgoGapRule`` into the nine guides exactly as ``--init imitation
--imitation-expert gap-rule-ego`` does (``train._imitate``: DAgger 3, seed 2026 + 1000),
then runs traffic driven by the expert itself (every vehicle at β, always-fast ego, 128
worlds × 300 steps, seed 4242) and splits the present social vehicles' states into those
where the expert stops *for the ego only* (GapRule would go), where GapRule stops, and
the rest; per group the clone head's (head of β) mean probability of "stop" and its
argmax agreement with the expert. Usage::

    python benchmarks/social_ego_rule_clone.py [--scenario roundabout] [--betas 0,3] [--json OUT]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

SEED = 2026


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="roundabout")
    p.add_argument("--betas", default="0,3")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    import torch

    from isgmt_train.sim import core
    from isgmt_train.sim.config import SimConfig
    from isgmt_train.sim.multiagent import agent_observations
    from isgmt_train.sim.scenarios import layout_for
    from isgmt_train.sim.scripted_ego import scripted_ego
    from isgmt_train.social.guides import BETA_BARS, DiscreteBetas, GuidePolicies
    from isgmt_train.social.imitation import GapRule, make_expert
    from isgmt_train.social.train import SocialTrainConfig, _env, _imitate

    torch.set_num_threads(1)
    cfg = SocialTrainConfig(scenario=args.scenario, timesteps=2, seed=SEED, init="imitation",
                            imitation_expert="gap-rule-ego")
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    env = _env(cfg, DiscreteBetas(BETA_BARS), cfg.seed)  # as train_guides: same torch state at the imitation
    guides = GuidePolicies(cfg.hidden, len(env.config.social_speeds))
    bc = _imitate(cfg, guides, DiscreteBetas(BETA_BARS), cfg.seed + 1000, gen)
    print(f"imitation accuracy {bc['history'][-1]['accuracy']:.3f}", flush=True)
    expert, base = make_expert("gap-rule-ego"), GapRule()
    out = {"scenario": args.scenario, "imitation_accuracy": bc["history"][-1]["accuracy"], "rows": []}
    for beta in (float(b) for b in args.betas.split(",")):
        sim = SimConfig.from_kwargs(scenario=args.scenario, beta=beta, beta_mode="scenario")
        lay = layout_for(sim)
        drive = scripted_ego("always-fast", sim)
        st = core.reset(sim, 4242, 128, layout=lay)
        k = int(np.argmin(np.abs(BETA_BARS - beta)))
        n = len(sim.social_speeds)
        acc = {g: [0, 0.0, 0] for g in ("ego_stop", "rule_stop", "go")}  # states, sum p(stop), argmax agrees
        for _ in range(300):
            pres = st.valid[:, 1:]
            if pres.any():
                a, a0 = expert.decide(st)[pres], base.decide(st)[pres]
                with torch.no_grad():
                    lg = guides.actor(torch.from_numpy(agent_observations(st)[pres]))[:, k * n:(k + 1) * n]
                pr = torch.softmax(lg, -1).numpy()
                pick = pr.argmax(1)
                for g, m in (("ego_stop", (a == 0) & (a0 != 0)), ("rule_stop", a0 == 0), ("go", a != 0)):
                    acc[g][0] += int(m.sum())
                    acc[g][1] += float(pr[m, 0].sum())
                    acc[g][2] += int((pick[m] == a[m]).sum())
            new, _, term, trunc, _ = core.step(st, drive(core.ego_observation(st)), expert)
            st = core.reset_worlds(new, term | trunc)
        row = {"beta": beta, **{g: {"states": c, "p_stop": s / max(c, 1), "agreement": m / max(c, 1)}
                                for g, (c, s, m) in acc.items()}}
        out["rows"].append(row)
        print(json.dumps(row), flush=True)
    if args.json:
        from isgmt_data._atomic import write_text_atomic

        write_text_atomic(args.json, json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
