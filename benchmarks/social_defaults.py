"""Produce the shipped default social policies (one per scenario) with a fixed seed.

Runs ``isgmt_train.social.run.train_social`` (what ``isgmt-train social`` runs) for each
scenario into ``isgmt_train/social/data/<scenario>/`` and prints one line per PPO
rollout. The defaults are the shipped recipe (docs/social.md, "The shipped policies"):
seed 2026, 800,000 world steps, the guides and the meta-policy warm-started by DAgger
cloning of the ``gap-rule-ego`` expert, the guides' PPO regularised by 1·KL to their clone,
the meta-policy's loss eq. 3 alone (c = 1), every world with ``diverge_leaders``. Usage::

    python benchmarks/social_defaults.py [--scenario t-intersection] [--out DIR]
    python benchmarks/social_defaults.py --init random --clone-kl 0 --no-diverge-leaders  # the earlier recipe
    python benchmarks/social_defaults.py --reevaluate   # only recompute the measurements in social.json
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

SEED = 2026
TIMESTEPS = 800_000


def main(argv=None) -> None:
    from isgmt_train.social.train import SHIPPED_RECIPE as R

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", action="append", default=None, help="default: both scenarios")
    p.add_argument("--timesteps", type=int, default=TIMESTEPS)
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--out", default=None, help="default: the package's data folder")
    p.add_argument("--init", default=R["init"], help="random | imitation (SocialTrainConfig.init)")
    p.add_argument("--expert", default=R["imitation_expert"], help="imitation expert: gap-rule | gap-rule-ego | scripted")
    p.add_argument("--clone-kl", type=float, default=R["clone_kl"], help="SocialTrainConfig.clone_kl (needs --init imitation)")
    p.add_argument("--clone-kl-anneal", action="store_true", help="SocialTrainConfig.clone_kl_anneal")
    p.add_argument("--clone-kl-meta", action=argparse.BooleanOptionalAction, default=False,
                   help="SocialTrainConfig.clone_kl_meta (default off: the meta phase's loss is eq. 3 alone)")
    p.add_argument("--distil-guides", action=argparse.BooleanOptionalAction,
                   default=R.get("distil_guides", False), help="SocialTrainConfig.distil_guides")
    p.add_argument("--polish-epochs", type=int, default=R.get("polish_epochs", 0),
                   help="SocialTrainConfig.polish_epochs (eq. 3's KL term alone after the meta PPO; 0: none)")
    p.add_argument("--hidden", default=None, help="hidden widths, e.g. 64,64 (default: DEFAULT_HIDDEN)")
    p.add_argument("--meta-hidden", default=None, help="the meta-policy's hidden widths (default: --hidden)")
    p.add_argument("--c", type=float, default=None, help="guide KL weight c (default: DEFAULT_C)")
    p.add_argument("--epochs", type=int, default=3, help="PPO epochs per rollout")
    p.add_argument("--minibatch", type=int, default=8192, help="PPO samples per gradient step")
    p.add_argument("--block", type=int, default=1, help="PPO sample_block (coherent sampling)")
    p.add_argument("--diverge-leaders", action=argparse.BooleanOptionalAction,
                   default=R["sim_options"]["diverge_leaders"],
                   help="SimConfig.diverge_leaders in every world of the run (sim_options; default on)")
    p.add_argument("--reevaluate", action="store_true",
                   help="keep the trained weights, recompute the behaviour table and checks")
    args = p.parse_args(argv)
    from isgmt_train.sim.learned_social import SHIPPED_DIR
    from isgmt_train.social.ppo import PPOConfig
    from isgmt_train.social.run import reevaluate, train_social
    from isgmt_train.social.train import SocialTrainConfig

    for scen in args.scenario or ["t-intersection", "roundabout"]:
        cfg = SocialTrainConfig(scenario=scen, timesteps=args.timesteps, seed=SEED, init=args.init,
                                imitation_expert=args.expert, clone_kl=args.clone_kl,
                                clone_kl_anneal=args.clone_kl_anneal, clone_kl_meta=args.clone_kl_meta,
                                distil_guides=args.distil_guides, polish_epochs=args.polish_epochs,
                                **({} if args.hidden is None else {"hidden": tuple(map(int, args.hidden.split(",")))}),
                                **({} if args.meta_hidden is None
                                   else {"meta_hidden": tuple(map(int, args.meta_hidden.split(",")))}),
                                **({} if args.c is None else {"c": args.c}),
                                sim_options={"diverge_leaders": args.diverge_leaders},
                                ppo=PPOConfig(epochs=args.epochs, minibatch=args.minibatch, sample_block=args.block))
        out = Path(args.out) / cfg.scenario if args.out else SHIPPED_DIR / cfg.scenario
        t0 = time.perf_counter()
        if args.reevaluate:
            path = reevaluate(out / "social.pt", n_episodes=args.episodes)
            print(f"re-evaluated {path} in {time.perf_counter() - t0:.0f} s", flush=True)
            continue

        def prog(done, total, t0=t0, scen=scen):
            print(f"{scen}: {done}/{total} world steps, {time.perf_counter() - t0:.0f} s", flush=True)

        path = train_social(cfg, out, prog, lambda name, scen=scen: print(f"{scen}: stage {name}", flush=True),
                            n_episodes=args.episodes)
        print(f"wrote {path} ({path.stat().st_size} bytes) in {time.perf_counter() - t0:.0f} s", flush=True)


if __name__ == "__main__":
    sys.exit(main())
