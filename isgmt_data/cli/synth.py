"""``isgmt-data synth``: synthetic recordings with known β in the published levelX layout."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from isgmt_data.cli._app import app


@app.command("synth")
def synth(
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            "-o",
            help="Dataset folder to write (or a parent folder: then <dataset>-dataset-v1.1 is created in it).",
        ),
    ],
    dataset: Annotated[str, typer.Option(help="Dataset: inD or rounD (case-insensitive).")] = "inD",
    location: Annotated[
        str,
        typer.Option(
            help="Location name or id, e.g. heckstrasse, Heckstraße, 3, aseag, neuweiler."
        ),
    ] = "heckstrasse",
    recordings: Annotated[
        int, typer.Option(help="Number of recordings (ids from the location's real range).")
    ] = 1,
    duration: Annotated[float, typer.Option(help="Length of each recording, in seconds.")] = 900.0,
    seed: Annotated[
        int, typer.Option(help="Random seed; the same seed writes the same bytes.")
    ] = 0,
    lam: Annotated[
        float | None,
        typer.Option(
            "--lambda", help="Rationality scale λ of the drivers (1 / reward units). Default: 100."
        ),
    ] = None,
    density: Annotated[
        str,
        typer.Option(
            help="β density of the drivers: standin (the site's) | bimodal | skewed (test shapes)."
        ),
    ] = "standin",
    measured: Annotated[
        bool,
        typer.Option(
            "--measured",
            help="Make the tracks look measured: ~6 cm position noise, RTS smoothing, start "
            "mid-traffic, tracks cut at the image border (off by default: the IRL does not cope with it yet, docs/synthetic-data.md).",
        ),
    ] = False,
    right_of_way: Annotated[
        bool,
        typer.Option(
            "--right-of-way/--no-right-of-way",
            help="Stop lines, right of way from the scene, the deadlock breaker and the "
            "no-overlap hold (off by default: the earlier model, whose boxes overlap and "
            "whose roundabouts can lock, docs/synthetic-data.md).",
        ),
    ] = False,
    arrival_rate: Annotated[
        float | None,
        typer.Option(
            "--arrival-rate",
            help="Mean arrivals per second on each entry arm [1/s]. Default by scene kind: "
            "0.2 at intersections and 0.06 at roundabouts without right of way (faster "
            "roundabouts can lock), 0.1 / 0.05 / 0.08 (T / 4-way / roundabout) with it.",
        ),
    ] = None,
) -> None:
    """Write synthetic drone recordings whose drivers have known aggressiveness β.

    Drivers pick speed profiles with probability ∝ exp(λ·(R1 + β·R2)) under the IRL's own decision model; their β's come from a stand-in density (NOT the real data). Writes ROOT/data/XX_tracks.csv, XX_tracksMeta.csv, XX_recordingMeta.csv, XX_background.png and the ground truth in ROOT/groundtruth/ (never read by extract).
    """
    import sys

    from isgmt_data.cli.common import check_output, claim_output, progress, watch_folder
    from isgmt_data.synth import check_request, dataset_root, generate_dataset
    from isgmt_data.synth.measurement import MeasurementConfig
    from isgmt_data.synth.right_of_way import RightOfWayConfig
    from isgmt_data.synth.standins import density_for
    from isgmt_data.synth.traffic import TrafficConfig

    ds, _loc, _lam = check_request(dataset, location, recordings, duration, lam)
    if arrival_rate is not None and not 0.0 < arrival_rate < float("inf"):
        from isgmt_data.errors import InputError

        raise InputError(f"--arrival-rate must be a positive number of arrivals per second, got {arrival_rate:g}")
    density_for(density, _loc.slug)  # an unknown name fails before anything is written
    check_output(dataset_root(out, ds), "folder")
    # two runs would interleave their recordings: one at a time, by --out as given (the same
    # for both, whatever either has created yet) and by the dataset folder it resolves to
    claim_output(out)
    if dataset_root(out, ds) != out:
        claim_output(dataset_root(out, ds))
    watch_folder(dataset_root(out, ds))  # recordings are written one by one
    with progress() as bar:
        # the generator reports fractions of a recording: the bar moves within one
        task = bar.add_task("simulating recordings", total=recordings)
        root = generate_dataset(
            out,
            dataset=dataset,
            location=location,
            n_recordings=recordings,
            duration_s=duration,
            seed=seed,
            lam=lam,
            progress=lambda k: bar.advance(task, k),
            density=density,
            measurement=MeasurementConfig() if measured else None,
            traffic=TrafficConfig(arrival_rate=arrival_rate, right_of_way=RightOfWayConfig(enabled=right_of_way)),
        )
    print(
        f"wrote {recordings} synthetic recording(s) to {root / 'data'} "
        f"(ground truth: {root / 'groundtruth'}; β from a stand-in density, not real data)"
    )
    sys.stdout.flush()
