"""``isgmt-train gep|gis|nep|ceis``: train an ego policy with one of the four schemes."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from isgmt_train.cli._app import app

NaturalOpt = Annotated[
    str,
    typer.Option("--natural", help="Naturalistic β density: a kde.pkl from 'isgmt-data fit-kde' or a "
                 "spec such as normal:1.5,0.5 or uniform:-1,3 (β units).", show_default=False),
]
ScenarioOpt = Annotated[str, typer.Option(help="Scenario: t-intersection | roundabout.")]
SocialOpt = Annotated[
    str,
    typer.Option(help="Social policy: 'scripted' (β-dependent scripted drivers). Trained social "
                 "policies (a PATH) are not built yet and are refused."),
]
TimestepsOpt = Annotated[int, typer.Option(help="PPO env steps (0.1 s of simulated time each, "
                                           "summed over worlds); CEIS: per iteration.")]
SeedOpt = Annotated[int, typer.Option(help="Seed of torch, numpy, the simulator and every β draw.")]
OutOpt = Annotated[Path | None, typer.Option("--out", "-o", help="Output folder (ego.zip + ego.json). "
                                             "Default: runs/<scheme>-<scenario>-s<seed>.")]
EnvsOpt = Annotated[int, typer.Option(help="Simulator worlds stepped together.")]


def _train(scheme: str, natural: str, scenario: str, social: str, timesteps: int, seed: int,
           out: Path | None, n_envs: int, iterations: int = 1, ce_episodes: int = 1000,
           ce_final_episodes: int = 1000, p0: str | None = None) -> None:
    from isgmt_data.cli.common import progress
    from isgmt_data.density import load_density
    from isgmt_train.ego.config import EgoTrainConfig
    from isgmt_train.ego.train import resolve_social
    from isgmt_train.sim.config import normalise_scenario

    # cheap checks first: a bad spec or path fails before torch is imported
    scenario = normalise_scenario(scenario)
    load_density(natural)
    if p0 is not None:
        load_density(p0)
    resolve_social(social)
    cfg = EgoTrainConfig(scheme=scheme, scenario=scenario, natural=natural, social=social,
                         timesteps=timesteps, n_envs=n_envs, seed=seed, iterations=iterations,
                         ce_episodes=ce_episodes, ce_final_episodes=ce_final_episodes)
    out_dir = out if out is not None else Path("runs") / f"{scheme}-{scenario}-s{seed}"
    cfg = EgoTrainConfig(**{**cfg.to_dict(), "out_dir": str(out_dir)})

    total = timesteps * (iterations if scheme == "ceis" else 1)
    with progress() as bar:
        task = bar.add_task(f"{scheme.upper()} training", total=total)

        def prog(done: int, _total: int) -> None:
            bar.update(task, completed=done)

        if scheme == "ceis":
            from isgmt_train.ego.ceis import train_ceis

            def event(stage: str, k: int, K: int) -> None:
                names = {"train": "training", "ce": "CE evaluation", "check": "learnability check"}
                bar.update(task, description=f"CEIS k={k}/{K}: {names[stage]}")

            path = train_ceis(cfg, prog, p0=p0, on_event=event)
        else:
            from isgmt_train.ego.train import train_ego

            path = train_ego(cfg, prog)
    import json

    meta = json.loads(path.with_suffix(".json").read_text(encoding="utf-8"))
    rate = meta.get("steps_per_s")
    typer.echo(f"wrote {path} (+ {path.with_suffix('.json').name}): {meta['steps']} steps, "
               f"{meta['wall_time_s']:.1f} s" + (f", {rate:,.0f} env steps/s training" if rate else ""))
    if scheme == "ceis":
        for h in meta.get("ceis_history", []):
            e = h["estimate"]
            typer.echo(f"  k={h['k']}: trained on {h['trained_on']}; CE mu*={h['mu_star']:.3f}; "
                       f"SR {e['success']:.3f} CR {e['collision']:.3f} TR {e['timeout']:.3f}")


def _single_round_command(scheme: str, doc: str) -> None:
    """Register ``isgmt-train <scheme>``: the schemes without rounds share one signature."""

    def command(natural: NaturalOpt, scenario: ScenarioOpt = "t-intersection",
                social: SocialOpt = "scripted", timesteps: TimestepsOpt = 200_000,
                seed: SeedOpt = 0, out: OutOpt = None, n_envs: EnvsOpt = 64) -> None:
        _train(scheme, natural, scenario, social, timesteps, seed, out, n_envs)

    command.__doc__ = doc
    command.__name__ = scheme
    app.command(scheme)(command)


for _scheme, _doc in (
    ("gep", "GEP: train on β ~ U(-1, 3), no importance weights (p_nat only recorded)."),
    ("gis", "GIS: train on β ~ U(-1, 3) with rewards weighted by p_nat(β)/p_train(β)."),
    ("nep", "NEP: train on β ~ p_nat (every weight 1)."),
):
    _single_round_command(_scheme, _doc)


@app.command("ceis")
def ceis(
    natural: NaturalOpt,
    scenario: ScenarioOpt = "t-intersection",
    social: SocialOpt = "scripted",
    timesteps: TimestepsOpt = 200_000,
    iterations: Annotated[int, typer.Option(help="K: rounds of train → CE evaluation → new mixture.")] = 3,
    seed: SeedOpt = 0,
    out: OutOpt = None,
    n_envs: EnvsOpt = 64,
    ce_episodes: Annotated[int, typer.Option(help="Episodes per CE iteration in each evaluation.")] = 1000,
    ce_final_episodes: Annotated[int, typer.Option(
        help="Episodes from each round's final CE proposal (its estimate and learnability).")] = 1000,
    p0: Annotated[str | None, typer.Option(
        help="p_0, the first training distribution (spec or kde.pkl). Default: --natural.")] = None,
) -> None:
    """CEIS (Algorithm 1): K rounds of weighted training on the mixture of CE proposals."""
    _train("ceis", natural, scenario, social, timesteps, seed, out, n_envs, iterations,
           ce_episodes, ce_final_episodes, p0)
