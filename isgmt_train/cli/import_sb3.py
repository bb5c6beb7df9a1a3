"""``isgmt-train import-sb3``: convert an SB3 PPO ``.zip`` made elsewhere into ego.pt + ego.json."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from isgmt_train.cli._app import app


@app.command("import-sb3")
def import_sb3_command(
    zip_file: Annotated[Path, typer.Argument(help="The stable-baselines3 PPO .zip.", show_default=False)],
    scenario: Annotated[str, typer.Option(help="Scenario the policy drives (its observation and "
                                          "action spaces): t-intersection | roundabout.",
                                          show_default=False)],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder of the converted ego.pt + ego.json.",
                                      show_default=False)],
    activation: Annotated[str, typer.Option(help="Hidden activation of the policy's MLPs; weights do "
                                            "not record it (SB3's PPO default: tanh).")] = "tanh",
    time_limit: Annotated[float | None, typer.Option(help="Episode time limit [s] to record for "
                                                     "evaluation. Default: the simulator's.")] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing ego.pt in --out.")] = False,
) -> None:
    """Import an SB3 .zip explicitly: only its weights are read (weights_only), never its pickles.

    SB3's own loader unpickles the zip's 'data' member, which can run any code the file's
    author put there; this import does not open it, so it is safe to run on a file of
    unknown origin. It rebuilds the network from the weight shapes, the scenario's spaces
    and --activation, and warns that these are inferred.
    """
    import warnings

    from isgmt_data.cli.common import check_output, claim_output, keep
    from isgmt_data.errors import InputError
    from isgmt_train.evaluation.policy_files import ACTIVATIONS, import_sb3
    from isgmt_train.sim.config import normalise_scenario

    scenario = normalise_scenario(scenario)
    if activation.lower() not in ACTIVATIONS:
        raise InputError(f"--activation must be one of {', '.join(ACTIVATIONS)}, got {activation!r}")
    if not zip_file.is_file():
        raise InputError(f"{zip_file}: no such file; pass the SB3 .zip to import")
    check_output(out, "folder", inputs=[zip_file])
    claim_output(out)
    if (out / "ego.pt").exists() and not overwrite:
        raise InputError(f"--out {out} already holds ego.pt; pass --overwrite or another --out")
    opts = {} if time_limit is None else {"time_limit": float(time_limit)}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        path = import_sb3(zip_file, out, scenario=scenario, activation=activation, sim_options=opts)
    keep(path)
    for w in caught:
        typer.echo(f"warning: {w.message}", err=True)
    typer.echo(f"wrote {path} (+ ego.json): weights of {zip_file.name}; evaluate with --ego {out}")
