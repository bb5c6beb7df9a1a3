"""``isgmt-data extract``: per-vehicle β by MaxEnt IRL → ``betas.parquet``."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from isgmt_data.cli._app import app


def _parse_recordings(text: str | None) -> list[int] | None:
    """``"30,31"`` or ``"30-32"`` → ids; None when not given."""
    from isgmt_data.errors import InputError

    if text is None:
        return None
    ids: list[int] = []
    try:
        for part in (p.strip() for p in text.split(",")):
            if not part:
                continue
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                if b < a:
                    raise ValueError
                ids.extend(range(a, b + 1))
            else:
                ids.append(int(part))
    except ValueError:
        raise InputError(
            f"--recordings must be comma-separated recording ids or ranges (e.g. 30,31 or 30-32), got {text!r}"
        ) from None
    if not ids:
        raise InputError("--recordings is empty; pass ids such as 30,31 or leave it out for all")
    return ids


@app.command("extract")
def extract(
    dataset: Annotated[str, typer.Option(help="Dataset: inD, rounD, uniD, exiD (case-insensitive).")] = "inD",
    location: Annotated[
        str, typer.Option(help="Location name or id, e.g. heckstrasse, Heckstraße, 3, neuweiler.")
    ] = "heckstrasse",
    root: Annotated[
        Path | None,
        typer.Option(
            help="Dataset folder (e.g. inD-dataset-v1.1/). Default: $ISGMT_DATA_ROOT; if unset, "
            "a synthetic sample dataset generated once into the user cache folder."
        ),
    ] = None,
    recordings: Annotated[
        str | None,
        typer.Option(help="Recording ids to use, e.g. 30,31 or 30-32. Default: all of the location."),
    ] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output β table (Parquet).")] = Path("betas.parquet"),
    lam: Annotated[
        float | None,
        typer.Option(
            "--lambda",
            help="Rationality scale λ > 0 (1 / reward units). Default: pooled maximum-likelihood estimate.",
        ),
    ] = None,
    horizon: Annotated[
        float | None,
        typer.Option(help="Decision horizon of the candidate speed profiles, in seconds. Default: the features' own."),
    ] = None,
    candidates: Annotated[
        int | None, typer.Option(help="Candidate speed profiles per decision. Default: the features' own.")
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(help="Processes computing the recordings' features in parallel (the result does "
                     "not depend on it). Default: one per core, at most one per recording."),
    ] = None,
) -> None:
    """Infer each vehicle's aggressiveness β (reward r1 + β·r2) by maximum-entropy IRL.

    Reads the location's recordings, builds candidate speed profiles at decision points along every moving car/truck/bus, estimates the shared rationality scale λ (unless --lambda) and β̂ of all vehicles at once, and writes one row per vehicle: dataset, location, recordingId, trackId, class, beta, beta_se, n_decisions, identifiable, converged (plus finite_root, at_bound).
    """
    import sys

    from isgmt_data.cli.common import check_output, claim_output, keep, progress
    from isgmt_data.errors import InputError
    from isgmt_data.irl.pipeline import extract_betas
    from isgmt_data.irl.types import write_betas
    from isgmt_data.synth.sample import sample_root

    if lam is not None and not lam > 0:
        raise InputError(f"--lambda must be > 0, got {lam}")
    ids = _parse_recordings(recordings)
    if root is None and os.environ.get("ISGMT_DATA_ROOT"):
        root = Path(os.environ["ISGMT_DATA_ROOT"])
    if workers is not None and workers < 1:
        raise InputError(f"--workers must be >= 1, got {workers}")
    check_output(out, "file", inputs=[root] if root is not None else [])
    claim_output(out)  # one run at a time writes --out
    if root is None:

        def _announce(target: Path) -> None:
            print(
                "isgmt-data: no --root and no $ISGMT_DATA_ROOT: generating the synthetic sample "
                f"dataset once into {target} (stand-in β's, not real data)",
                file=sys.stderr,
                flush=True,
            )

        with progress() as bar:
            task = bar.add_task("generating the sample dataset (recordings)", total=None)
            root, made = sample_root(
                dataset, location, announce=_announce,
                progress=lambda done, total: bar.update(task, completed=done, total=total),
            )
        if not made:
            print(
                f"isgmt-data: no --root and no $ISGMT_DATA_ROOT: using the synthetic sample dataset in {root}",
                file=sys.stderr,
            )

    feature_params = {}
    if horizon is not None:
        feature_params["horizon_s"] = horizon
    if candidates is not None:
        feature_params["n_candidates"] = candidates

    with progress() as bar:
        tasks: dict[str, int] = {}
        labels = {"read": "reading recordings", "features": "building features", "estimate": "estimating λ, β"}

        def report(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(labels.get(stage, stage), total=total)
            bar.update(tasks[stage], completed=done, total=total)

        table, prov = extract_betas(
            root, dataset, location, recordings=ids, lam=lam, progress=report, feature_params=feature_params,
            workers=workers or os.cpu_count() or 1,
        )
    path = write_betas(table, out, prov)
    keep(path)
    lam_txt = f"λ = {prov['lambda']:.4g} (given)" if prov["lambda_given"] else (
        f"λ̂ = {prov['lambda']:.4g}" + (f" ± {prov['lambda_se']:.2g}" if prov["lambda_se"] else "")
    )
    beta_txt = (
        f"β̂ mean {prov['beta_mean']:.3f}, std {prov['beta_std']:.3f} (identifiable)"
        if prov["beta_mean"] is not None
        else "no identifiable β"
    )
    print(
        f"{prov['dataset']}/{prov['location']} recordings {', '.join(f'{r:02d}' for r in prov['recordings'])}: "
        f"{prov['n_vehicles']} vehicles, {prov['n_identifiable']} identifiable, "
        f"{prov['n_converged']} converged; {lam_txt}; {beta_txt}"
    )
    print(f"wrote {path}")
