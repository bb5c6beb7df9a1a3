"""``isgmt-train social``: train the guiding policies and the meta-social policy (issue 11)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from isgmt_train.cli._app import app


@app.command("social")
def social(
    scenario: Annotated[str, typer.Option(help="Scenario: t-intersection | roundabout.")] = "t-intersection",
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Output folder (social.pt + social.json, "
                                             "guides.pt + guides.json). Default: runs/social-<scenario>-s<seed>.")] = None,
    timesteps: Annotated[int, typer.Option(help="World steps (0.1 s each, summed over worlds) of both phases: "
                                           "half train the nine guides, half the meta-policy.")] = 2_000_000,
    seed: Annotated[int, typer.Option(help="Seed of torch, the simulator and every β draw.")] = 0,
    c: Annotated[float | None, typer.Option("--c", help="Weight c of the guide KL in the meta-policy's loss (eq. 3).")] = None,
    n_envs: Annotated[int, typer.Option(help="Simulator worlds stepped together.")] = 128,
    episodes: Annotated[int, typer.Option(help="Episodes per row of the behaviour table.")] = 500,
    resume: Annotated[bool, typer.Option(
        "--resume", help="Continue the interrupted run of --out (kept in OUT.partial) from its last "
        "checkpoint, to the same social.pt / guides.pt as an uninterrupted run; start it if there is "
        "none. Give the same options as the first time.")] = False,
    overwrite: Annotated[bool, typer.Option(
        help="Replace a finished --out (and drop an interrupted run's OUT.partial). The old --out "
             "stays whole until the new run is complete.")] = False,
    init: Annotated[str | None, typer.Option(
        "--init", help="Starting weights of the guides and the meta-policy: random, or imitation "
        "(behaviour cloning of --imitation-expert with DAgger rounds before PPO; the objective "
        "is unchanged). Default: imitation (the shipped recipe).")] = None,
    imitation_expert: Annotated[str | None, typer.Option(
        help="Expert that --init imitation clones: gap-rule (brake before a conflict with priority "
             "or an earlier arrival, else top speed), gap-rule-ego (gap-rule that also yields to "
             "the ego within a margin rising with β) or scripted (the β-model's gap acceptance, "
             "discretised). Default: gap-rule-ego (the shipped recipe).")] = None,
    clone_kl: Annotated[float | None, typer.Option(
        help="With --init imitation: add C·KL(clone ‖ π) over the visited states to each phase's "
             "PPO loss, the clone frozen after the imitation (0: none). Default: 1 with --init "
             "imitation, else 0.")] = None,
    clone_kl_anneal: Annotated[bool, typer.Option(
        help="Lower the --clone-kl weight linearly to 0 over each phase.")] = False,
    clone_kl_meta: Annotated[bool, typer.Option(
        "--clone-kl-meta/--no-clone-kl-meta",
        help="Whether the meta phase carries --clone-kl too; --no-clone-kl-meta (default): its loss "
             "is eq. 3 alone, the guides (trained with it) its regulariser.")] = False,
    polish_epochs: Annotated[int | None, typer.Option(
        help="After the meta phase's PPO, fit the meta-policy to the guides by eq. 3's KL term "
             "alone for this many epochs over states it visits (0: none, the paper's recipe). "
             "Default: the shipped recipe's.")] = None,
    checkpoint_every: Annotated[int, typer.Option(
        help="Checkpoint every this many PPO rollouts (0: only at the end of each phase). The "
             "checkpoints do not change the result.")] = 20,
    diverge_leaders: Annotated[bool, typer.Option(
        "--diverge-leaders/--no-diverge-leaders",
        help="Simulator option: keep a leader past a split until the boxes part (docs/simulator.md). "
             "Recorded in social.json, and the worlds the policy drives in later use it too.")] = True,
) -> None:
    """Train the nine guides π*_β̄ and the meta-policy π(a|s,β), measure them, write social.pt."""
    from isgmt_data.cli.common import (
        commit_folder,
        interrupt_hint,
        progress,
        watch_folder,
    )
    from isgmt_data.errors import InputError
    from isgmt_train.cli._run_folders import check_run_folder, start_run_folder
    from isgmt_train.sim.config import normalise_scenario
    from isgmt_train.social.ppo import PPOConfig
    from isgmt_train.social.train import DEFAULT_C, SHIPPED_RECIPE, SocialTrainConfig

    scenario = normalise_scenario(scenario)
    if n_envs < 1:
        raise InputError(f"--n-envs must be >= 1, got {n_envs}")
    if episodes < 1:
        raise InputError(f"--episodes must be >= 1, got {episodes}")
    # the shipped recipe unless told otherwise (SocialTrainConfig.shipped); with --init
    # random the imitation settings keep the dataclass defaults (they are not used)
    init = "imitation" if init is None else init
    given: dict = {"init": init, "clone_kl_anneal": clone_kl_anneal, "clone_kl_meta": clone_kl_meta,
                   # off is the simulator's default: nothing to record
                   "sim_options": {"diverge_leaders": True} if diverge_leaders else {}}
    if imitation_expert is not None or init == "imitation":
        given["imitation_expert"] = imitation_expert or SHIPPED_RECIPE["imitation_expert"]
    given["polish_epochs"] = SHIPPED_RECIPE.get("polish_epochs", 0) if polish_epochs is None else polish_epochs
    if clone_kl is not None or init == "imitation":
        given["clone_kl"] = SHIPPED_RECIPE["clone_kl"] if clone_kl is None else clone_kl
    cfg = SocialTrainConfig(scenario=scenario, timesteps=timesteps, seed=seed, c=DEFAULT_C if c is None else c,
                            ppo=PPOConfig(n_envs=n_envs), **given)
    if checkpoint_every < 0:
        raise InputError(f"--checkpoint-every must be >= 0, got {checkpoint_every}")
    out_dir = out if out is not None else Path("runs") / f"social-{scenario}-s{seed}"
    check_run_folder(out_dir, resume, overwrite)
    work = start_run_folder(out_dir, resume, overwrite)
    if work is None:
        return
    from isgmt_train.social.checkpoint import SocialCheckpoint
    from isgmt_train.social.run import train_social

    watch_folder(work)
    interrupt_hint(f"--out {out_dir} is unchanged; continue with the same command and --resume")
    with progress() as bar:
        task = bar.add_task("social: guides", total=cfg.timesteps)
        names = {"guides": "social: nine guides", "meta": "social: meta-policy",
                 "behaviour table": "social: behaviour table (training done)"}
        train_social(cfg, work, lambda done, total: bar.update(task, completed=done),
                     lambda name: bar.update(task, description=names[name]), n_episodes=episodes,
                     checkpoint_every=checkpoint_every or None, resume=resume)
    SocialCheckpoint(work).remove()
    for stale in work.rglob(".*.tmp"):
        stale.unlink()
    commit_folder(work, out_dir)
    path = out_dir / "social.pt"
    import json

    meta = json.loads(path.with_suffix(".json").read_text(encoding="utf-8"))
    cost = meta["training_cost"]
    typer.echo(f"wrote {path} (+ social.json, guides.pt): {cost['world_steps']} world steps, "
               f"{cost['wall_time_s']:.0f} s, {cost['world_steps_per_s']:,.0f} env steps/s, "
               f"{cost['agent_steps_per_s']:,.0f} agent steps/s")
    def num(x, spec: str) -> str:
        return "n/a" if x is None else format(x, spec)

    for ego, ch in meta["behaviour_table"]["checks"].items():
        typer.echo(f"  vs {ego}: yielding Spearman {num(ch['yield_spearman'], '+.2f')}, ego collision "
                   f"Spearman {num(ch['collision_spearman'], '+.2f')}, ego deadlock Spearman "
                   f"{num(ch.get('deadlock_spearman'), '+.2f')}, social-social collision rate "
                   f"{num(ch['mean_social_collision_rate'], '.4f')}, social deadlock rate "
                   f"{num(ch.get('mean_social_deadlock_rate'), '.4f')}")
