"""The behaviour table of the meta-policy's clone before PPO (``--init imitation``, meta phase's imitation only).

Clones the expert into the meta-policy exactly as ``train_meta`` does (β ~ U(−1, 3),
DAgger rounds, seed 2026 + 2000), then measures ``behaviour_table`` with sampled actions
(nine β̄, both scripted egos, ``--episodes`` per row, seed 2033). Usage::

    python benchmarks/social_meta_clone.py [--scenario roundabout] [--expert gap-rule-ego] [--episodes 200] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import time

SEED = 2026


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="roundabout")
    p.add_argument("--expert", default="gap-rule-ego")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    import torch

    from isgmt_train.social.behaviour import behaviour_table
    from isgmt_train.social.guides import BETA_BARS
    from isgmt_train.social.meta import MetaPolicy
    from isgmt_train.social.run import as_learned
    from isgmt_train.social.train import SocialTrainConfig, _env, _imitate

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    cfg = SocialTrainConfig(scenario=args.scenario, timesteps=2, seed=SEED, init="imitation",
                            imitation_expert=args.expert)
    torch.manual_seed(cfg.seed + 1)  # as train_meta
    gen = torch.Generator().manual_seed(cfg.seed + 1)
    env = _env(cfg, "uniform:-1,3", cfg.seed + 1)
    meta = MetaPolicy(cfg.hidden, len(env.config.social_speeds))
    bc = _imitate(cfg, meta, "uniform:-1,3", cfg.seed + 2000, gen)
    print(f"imitation accuracy {bc['history'][-1]['accuracy']:.3f} in {bc['wall_time_s']:.0f} s", flush=True)
    tab = behaviour_table(as_learned(meta), args.scenario, BETA_BARS, n_episodes=args.episodes, seed=SEED + 7)
    for e, c in tab["checks"].items():
        rs = [r for r in tab["rows"] if r["ego"] == e]
        print(e, "yield", [round(r["yield_rate"], 3) for r in rs], "ego CR", [round(r["ego_collision_rate"], 3) for r in rs],
              "soc-soc", [round(r["social_collision_rate"], 4) for r in rs], flush=True)
        print(e, c, flush=True)
    out = {"scenario": args.scenario, "expert": args.expert, "episodes": args.episodes,
           "imitation": bc, "tables": {f"meta clone ({args.expert})": tab}, "wall_s": time.perf_counter() - t0}
    if args.json:
        from isgmt_data._atomic import write_text_atomic
        from isgmt_train.social.run import json_safe

        write_text_atomic(args.json, json.dumps(json_safe(out), indent=1, default=float))
    return out


if __name__ == "__main__":
    main()
