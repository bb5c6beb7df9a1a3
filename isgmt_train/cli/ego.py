"""``isgmt-train gep|gis|nep|ceis``: train an ego policy with one of the four schemes."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from isgmt_train.cli._app import app
from isgmt_train.cli._run_folders import check_run_folder, start_run_folder

NaturalOpt = Annotated[
    str,
    typer.Option("--natural", help="Naturalistic β density: a kde.pkl from 'isgmt-data fit-kde' or a "
                 "spec such as normal:1.5,0.5 or uniform:-1,3 (β units).", show_default=False),
]
ScenarioOpt = Annotated[str, typer.Option(help="Scenario: t-intersection | roundabout.")]
SocialOpt = Annotated[
    str,
    typer.Option(help="Social policy: 'default' (the learned meta-policy shipped for the "
                 "scenario), 'scripted' (β-dependent scripted drivers), or a trained one from "
                 "'isgmt-train social' (PATH: its social.pt with social.json, or their folder; "
                 "read weights-only). A learned policy's actions are sampled from seeded "
                 "per-world streams; PATH:argmax takes the most likely one."),
]
TimestepsOpt = Annotated[int, typer.Option(help="PPO env steps (0.1 s of simulated time each, "
                                           "summed over worlds), the paper's 1e7 per policy; "
                                           "CEIS: per round.")]
SeedOpt = Annotated[int, typer.Option(help="Seed of torch, numpy, the simulator and every β draw.")]
OutOpt = Annotated[Path | None, typer.Option("--out", "-o", help="Output folder (ego.pt + ego.json). "
                                             "Default: runs/<scheme>-<scenario>-s<seed>.")]
# the default follows EgoTrainConfig.n_envs (measured fastest at equal outcomes, docs/training.md)
EnvsOpt = Annotated[int, typer.Option(help="Simulator worlds stepped together.")]
TimeLimitOpt = Annotated[float, typer.Option(help="Episode time limit [s] of training and of "
                                             "CEIS's CE searches (recorded for evaluate).")]
ResumeOpt = Annotated[bool, typer.Option(
    "--resume", help="Continue the interrupted run of --out (kept in OUT.partial) from its last "
    "checkpoint, to the same result as an uninterrupted run; start it if there is none. "
    "Give the same options as the first time.")]
OverwriteOpt = Annotated[bool, typer.Option(
    "--overwrite", help="Replace a finished --out (and drop an interrupted run's OUT.partial). "
    "The old --out stays whole until the new run is complete.")]
CheckpointOpt = Annotated[int, typer.Option(
    help="Checkpoint every this many PPO rollouts (0: only between CEIS stages). Part of the "
         "run: each chunk starts from a seeded state, so --resume gives the same policy.")]


def _train(scheme: str, natural: str, scenario: str, social: str, timesteps: int, seed: int,
           out: Path | None, n_envs: int, resume: bool = False, overwrite: bool = False,
           checkpoint_every: int = 50, time_limit: float = 50.0, **ceis: object) -> None:
    from isgmt_data.cli.common import (
        commit_folder,
        interrupt_hint,
        progress,
        watch_folder,
    )
    from isgmt_data.density import load_density
    from isgmt_data.errors import InputError
    from isgmt_train.ego.checkpoint import Checkpoint
    from isgmt_train.ego.config import EgoTrainConfig
    from isgmt_train.evaluation.policy_files import resolve_social
    from isgmt_train.sim.config import normalise_scenario

    # cheap checks first: a bad spec or path fails before torch is imported
    scenario = normalise_scenario(scenario)
    p0 = ceis.pop("p0", None)
    family = ceis.pop("family", "gaussian")
    components = ceis.pop("components", 2)
    from isgmt_train.evaluation.cross_entropy import FAMILIES

    if family not in FAMILIES:
        raise InputError(f"--family must be one of {', '.join(FAMILIES)}, got {family!r}")
    if isinstance(components, int) and components < 1:
        raise InputError(f"--components must be >= 1, got {components}")
    for spec in (natural, p0, ceis.get("natural_train"), ceis.get("natural_eval")):
        if spec is not None:
            load_density(spec)
    resolve_social(social, scenario)
    out_dir = out if out is not None else Path("runs") / f"{scheme}-{scenario}-s{seed}"
    density_files = [s for s in (natural, p0, ceis.get("natural_train"), ceis.get("natural_eval"))
                     if isinstance(s, str) and Path(s).exists()]
    check_run_folder(out_dir, resume, overwrite, inputs=density_files)
    if checkpoint_every < 0:
        raise InputError(f"--checkpoint-every must be >= 0, got {checkpoint_every}")
    cfg = EgoTrainConfig(scheme=scheme, scenario=scenario, natural=natural, social=social,
                         timesteps=timesteps, n_envs=n_envs, seed=seed, out_dir=str(out_dir),
                         time_limit=time_limit,
                         **ceis)
    work = start_run_folder(out_dir, resume, overwrite)
    if work is None:
        return
    every = checkpoint_every or None

    watch_folder(work)  # the checkpoint and CEIS's rounds, file by file
    interrupt_hint(f"--out {out_dir} is unchanged; continue with the same command and --resume",
                   until_committed=out_dir)
    total = timesteps * (cfg.iterations if scheme == "ceis" else 1)
    with progress() as bar:
        task = bar.add_task(f"{scheme.upper()} training", total=total)

        def prog(done: int, _total: int) -> None:
            bar.update(task, completed=done)

        if scheme == "ceis":
            from isgmt_train.ego.ceis import train_ceis

            def event(stage: str, k: int, K: int) -> None:
                names = {"pretrain": "NEP pre-training (initial policy for p_0)",
                         "train": "training", "ce": "CE evaluation", "check": "learnability check"}
                bar.update(task, description=f"CEIS k={k}/{K}: {names[stage]}")

            train_ceis(cfg, prog, p0=p0, on_event=event, checkpoint_every=every, resume=resume,
                       work_dir=work, family=family, components=components)
        else:
            from isgmt_train.ego.train import train_ego

            train_ego(cfg, prog, checkpoint_every=every, resume=resume, work_dir=work)
    # every output is complete: drop the checkpoint (and temporaries of writes that a kill
    # cut short in earlier attempts) and put the folder in place in one step
    Checkpoint(work).remove()
    for stale in work.rglob(".*.tmp"):
        stale.unlink()
    commit_folder(work, out_dir)  # also names out_dir as kept, should a signal come now
    path = out_dir / "ego.pt"
    import json

    meta = json.loads(path.with_suffix(".json").read_text(encoding="utf-8"))
    rate = meta.get("steps_per_s")
    typer.echo(f"wrote {path} (+ {path.with_suffix('.json').name}, training.png): {meta['steps']} "
               f"steps, {meta['wall_time_s']:.1f} s"
               + (f", {rate:,.0f} env steps/s training" if rate else ""))
    if scheme == "ceis":
        doc = json.loads((path.parent / "ceis.json").read_text(encoding="utf-8"))
        dens = doc["densities"]
        typer.echo(f"  densities: train {dens['train']}, eval {dens['eval']}, test {dens['test']}"
                   + (" (--natural drives all three)" if dens["shared"] else ""))
        p0d = doc["p0"]
        typer.echo(f"  p_0 = {p0d['spec']} ({p0d['source']}"
                   + (f", {p0d['pretrain_steps']} steps of round 1" if p0d["pretrain_steps"] else "")
                   + ")")
        cs = doc["ce_sigma"]
        typer.echo(f"  CE sigma = {cs['value']:.4g} ({cs['source']})")
        for h in doc["iterations"]:
            r, tw = h["estimate"]["rates"], h["train_weights"]
            ci = "; ".join(f"{n} {r[n]['p']:.3f} [{r[n]['ci90'][0]:.3f}, {r[n]['ci90'][1]:.3f}]"
                           for n in ("SR", "CR", "TR"))
            w = (f"weights {tw['min']:.3g}–{tw['max']:.3g}, ESS/n {tw['ess_fraction']:.2f}"
                 if tw["n"] else "no episode ended")
            dropped = [c["proposal"] for c in h["learnability"] if not c["kept"]]
            comps = h.get("proposal_components") or []
            mix = (" = " + " + ".join(f"{c['weight']:.2f}·N({c['mu']:.2f}, {c['sigma']:g}²)" for c in comps)
                   if len(comps) > 1 else "")
            typer.echo(f"  k={h['k']}: trained on {h['trained_on']['p_train']} ({w}); "
                       f"CE mu*={h['mu_star'] if isinstance(h['mu_star'], list) else round(h['mu_star'], 3)}"
                       f"{mix} ({h['ce']['stop_reason']}); {ci} (90% CI, test density)"
                       + (f"; dropped q_{dropped}" if dropped else ""))
        typer.echo(f"  figures: {path.parent / 'ceis.png'}, {path.parent / 'training.png'}")


def _single_round_command(scheme: str, doc: str) -> None:
    """Register ``isgmt-train <scheme>``: the schemes without rounds share one signature."""

    def command(natural: NaturalOpt, scenario: ScenarioOpt = "t-intersection",
                social: SocialOpt = "default", timesteps: TimestepsOpt = 10_000_000,
                seed: SeedOpt = 0, out: OutOpt = None, n_envs: EnvsOpt = 1024, resume: ResumeOpt = False,
                overwrite: OverwriteOpt = False, checkpoint_every: CheckpointOpt = 50,
                time_limit: TimeLimitOpt = 50.0) -> None:
        _train(scheme, natural, scenario, social, timesteps, seed, out, n_envs, resume=resume,
               overwrite=overwrite, checkpoint_every=checkpoint_every, time_limit=time_limit)

    command.__doc__ = doc
    command.__name__ = scheme
    app.command(scheme)(command)


for _scheme, _doc in (
    ("gep", "GEP: train on β ~ U(-1, 3), no importance weights (p_nat only recorded)."),
    ("gis", "GIS: train on β ~ U(-1, 3) with rewards weighted by p_nat(β)/p_train(β)."),
    ("nep", "NEP: train on β ~ p_nat (every weight 1)."),
):
    _single_round_command(_scheme, _doc)


def _ce_sigma(text: str) -> float | str:
    """``--ce-sigma``: ``"natural"`` as it is, anything else as a number (checked by the config)."""
    from isgmt_data.errors import InputError

    if text.strip().lower() == "natural":
        return "natural"
    try:
        return float(text)
    except ValueError:
        raise InputError(f"--ce-sigma must be a positive number or 'natural', got {text!r}") from None


@app.command("ceis")
def ceis(
    natural: NaturalOpt,
    scenario: ScenarioOpt = "t-intersection",
    social: SocialOpt = "default",
    timesteps: TimestepsOpt = 10_000_000,
    iterations: Annotated[int, typer.Option(help="K: rounds of train → CE evaluation → new mixture.")] = 3,
    seed: SeedOpt = 0,
    out: OutOpt = None,
    n_envs: EnvsOpt = 1024,
    natural_train: Annotated[str | None, typer.Option(
        help="Density of the training weights p_nat/p_train and of the NEP pre-training (the "
             "KDE of the training recordings, 'isgmt-data fit-kde --split'). Default: "
             "--natural.")] = None,
    natural_eval: Annotated[str | None, typer.Option(
        help="Density of the CE searches that build the training mixture (the KDE of the "
             "evaluation recordings). Default: --natural. --natural itself is the test "
             "density of every reported estimate.")] = None,
    ce_episodes: Annotated[int, typer.Option(help="Episodes per CE iteration in each evaluation.")] = 1000,
    ce_final_episodes: Annotated[int, typer.Option(
        help="N_s: episodes from each round's final CE proposal (its estimate).")] = 5000,
    ce_max_iter: Annotated[int, typer.Option(help="Iteration cap of each CE search.")] = 10,
    ce_sigma: Annotated[str, typer.Option(
        help="σ of every CE Gaussian (β units): a number (the paper's 0.5) or 'natural', the "
             "sd of --natural-eval (else --natural), as 'evaluate --sigma natural'; ceis.json "
             "records the value.")] = "0.5",
    p0: Annotated[str | None, typer.Option(
        help="p_0, the first training distribution (spec or kde.pkl). Default: N(μ*_0, σ²), the "
             "CE proposal of a short NEP pre-training (--pretrain-timesteps, part of round 1).")] = None,
    pretrain_timesteps: Annotated[int | None, typer.Option(
        help="Env steps of the NEP pre-training that gives p_0, taken from round 1's "
             "--timesteps. Default: a tenth of --timesteps.")] = None,
    defensive: Annotated[float, typer.Option(
        help="α: weight of the defensive p_nat component in every training mixture and CE "
             "proposal; every training weight is then ≤ 1/α.")] = 0.1,
    drop_after: Annotated[int, typer.Option(
        help="m: a proposal leaves the mixture after m unlearnable rounds in a row.")] = 2,
    min_success: Annotated[float, typer.Option(
        help="A proposal is unlearnable in a round when the policy's raw success on it is "
             "below this.")] = 0.05,
    check_episodes: Annotated[int, typer.Option(
        help="Episodes per earlier proposal in the learnability check.")] = 200,
    resume: ResumeOpt = False,
    overwrite: OverwriteOpt = False,
    checkpoint_every: CheckpointOpt = 50,
    time_limit: TimeLimitOpt = 50.0,
    family: Annotated[str, typer.Option(help="Proposal family of every CE search: 'gaussian' "
                                        "(N(μ, σ²), the paper's) or 'mixture' (Gaussians of the "
                                        "same σ fitted by weighted EM, one per failure mode); "
                                        "ceis.json records the components and weights.")] = "gaussian",
    components: Annotated[int, typer.Option(help="Components of the mixture family.")] = 2,
) -> None:
    """CEIS (Algorithm 1): K rounds of weighted training on the mixture of CE proposals."""
    _train("ceis", natural, scenario, social, timesteps, seed, out, n_envs, resume=resume,
           overwrite=overwrite, checkpoint_every=checkpoint_every, time_limit=time_limit,
           family=family, components=components, iterations=iterations,
           ce_episodes=ce_episodes, ce_final_episodes=ce_final_episodes, ce_max_iter=ce_max_iter,
           ce_sigma=_ce_sigma(ce_sigma), p0=p0, pretrain_timesteps=pretrain_timesteps, defensive=defensive,
           drop_after=drop_after, min_success=min_success, check_episodes=check_episodes,
           natural_train=natural_train, natural_eval=natural_eval)
