"""``isgmt-data fit-kde``: β tables → the naturalistic density artifact ``kde.pkl``."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from isgmt_data.behaviour import BETA_MAX, BETA_MIN
from isgmt_data.cli._app import app


def _derived(path: Path, suffix: str) -> Path:
    """``kde.pkl`` → ``kde-test.pkl`` (same folder, same extension)."""
    return path.with_name(f"{path.stem}{suffix}{path.suffix}")


#: The file that marks a folder as a finished ``fit-kde --split`` (written last, committed
#: with the parts).
SPLIT_MANIFEST = "split.json"


def _check_split_outputs(folder: Path, inputs: list[Path], files: list[tuple[str, Path | None]]) -> None:
    """--split: ``folder`` can be written, and the other outputs lie in it (one commit)."""
    from isgmt_data.cli.common import check_output
    from isgmt_data.errors import InputError

    if folder.suffix == ".pkl":
        raise InputError(f"with --split, --out names the folder of the parts (kde-train.pkl, …), "
                         f"got {folder}; give a folder such as {folder.with_suffix('')}")
    check_output(folder, "folder", inputs=inputs)
    for option, path in files:
        if path is not None and path.resolve().parent != folder.resolve():
            raise InputError(f"with --split every output goes into the folder --out {folder}, "
                             f"written as a whole; give {option} {folder / path.name}")


def _finished_split(folder: Path) -> bool:
    return (folder / SPLIT_MANIFEST).is_file()


def _check_split_folder(folder: Path, overwrite: bool) -> None:
    """Refuse to replace a finished split without --overwrite, and any other folder at all."""
    from isgmt_data.errors import InputError

    if not folder.is_dir() or not any(folder.iterdir()):
        return
    if not _finished_split(folder):
        raise InputError(f"--out {folder} holds files that are not a fit-kde --split (no "
                         f"{SPLIT_MANIFEST}); choose a new or empty folder")
    if not overwrite:
        raise InputError(f"--out {folder} holds a finished split; pass --overwrite to replace "
                         "it, or choose another --out")


def _write_manifest(staging: Path, fitted: dict, split: dict, seed: int) -> None:
    """``split.json``: the parts, their files (by content hash) and recordings; no times, no hosts."""
    import json

    from isgmt_data._atomic import write_text_atomic
    from isgmt_data.density.artifact import read_artifact

    doc = {
        "command": "isgmt-data fit-kde --split",
        "seed": seed,
        "split": split,
        "parts": {
            part: {
                "file": target.name,
                # the density's content hash: the same data give the same hash (creation
                # time, stored in the file, is outside it)
                "content_sha256": read_artifact(staging / target.name)["content_sha256"],
                "recordings": prov["recordings"],
                "n_vehicles": prov.get("n_vehicles"),
            }
            for part, (_kde, target, _rows, prov) in fitted.items()
        },
    }
    write_text_atomic(staging / SPLIT_MANIFEST, json.dumps(doc, indent=2, default=str) + "\n")


def _parse_ids(text: str) -> list[int]:
    from isgmt_data.errors import InputError

    try:
        return [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise InputError(
            f"--holdout-recordings must be comma-separated recording ids (e.g. 31,32), got {text!r}"
        ) from None


@app.command("fit-kde")
def fit_kde(
    betas: Annotated[
        list[Path] | None,
        typer.Argument(
            help="β tables (parquet from 'extract'); several are pooled. Default: ./betas.parquet."
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", "-o", help="Output density artifact (the held-out one gets '-test' added). "
            "With --split: the folder of the parts, written as a whole. Default: kde.pkl; "
            "with --split, kde/.", show_default=False,
        ),
    ] = None,
    bandwidth: Annotated[
        str,
        typer.Option(
            help="scott | silverman | cv (leave-one-out likelihood) | a number: kernel std in β units."
        ),
    ] = "scott",
    plot: Annotated[
        Path | None,
        typer.Option(help="Write a PNG: histogram of β̂, the KDE, support, ground truth."),
    ] = None,
    support: Annotated[
        str, typer.Option(help="LO,HI support of β (β units), or 'none' for the real line.")
    ] = f"{BETA_MIN:g},{BETA_MAX:g}",
    boundary: Annotated[
        str, typer.Option(help="Boundary correction at the support ends: reflect | truncate.")
    ] = "reflect",
    keep_all: Annotated[
        bool,
        typer.Option(
            "--keep-all",
            help="Keep non-identifiable and non-converged β (NaN β are always dropped).",
        ),
    ] = False,
    weights: Annotated[
        str,
        typer.Option(
            help="none | se: weight each β̂ by 1/(se² + h²), h = the unweighted bandwidth."
        ),
    ] = "none",
    holdout_recordings: Annotated[
        str | None,
        typer.Option(
            help="Comma-separated recording ids kept apart as the test density (e.g. 31,32)."
        ),
    ] = None,
    holdout_fraction: Annotated[
        float | None,
        typer.Option(
            help="Fraction of whole recordings (0..1, seeded) kept apart as the test density."
        ),
    ] = None,
    split_parts: Annotated[
        str | None,
        typer.Option(
            "--split",
            help="Parts to split the recordings into, e.g. train,eval,test: one KDE each on "
            "disjoint recordings, written as OUT/kde-train.pkl, kde-eval.pkl, kde-test.pkl "
            "(for isgmt-train ceis --natural-train / --natural-eval / --natural). The folder "
            "--out is committed as a whole (with --plot / --grid-json, which must lie in it): "
            "a reader sees the previous split or this one, never a mix.",
        ),
    ] = None,
    overwrite: Annotated[
        bool,
        typer.Option(
            "--overwrite",
            help="With --split: replace a finished split in --out (it stays whole until the "
            "new one is complete).",
        ),
    ] = False,
    split_fractions: Annotated[
        str | None,
        typer.Option(
            help="Share of the recordings per --split part, e.g. 0.6,0.2,0.2 (default: equal)."
        ),
    ] = None,
    split_by: Annotated[
        str,
        typer.Option(
            "--split-by",
            help="recording: each --split part gets whole recordings (the paper's split) | "
            "time: each recording is cut into one contiguous time block per part, for a site "
            "with fewer recordings than parts (rounD's Thiergarten has one).",
        ),
    ] = "recording",
    seed: Annotated[
        int, typer.Option(help="Seed of the --holdout-fraction and --split draws.")
    ] = 0,
    truth: Annotated[
        Path | None,
        typer.Option(
            help="Ground-truth density.json (x, density). Default: <isgmt.root>/groundtruth/density.json if it exists."
        ),
    ] = None,
    grid_json: Annotated[
        Path | None,
        typer.Option(
            "--grid-json", help="Also write the density on a 512-point grid as JSON (x, density)."
        ),
    ] = None,
    method: Annotated[
        str,
        typer.Option(
            help="deconvolve: the population density from every vehicle's likelihood curve "
            "(empirical Bayes, with a bootstrap band) | kde: KDE of the identifiable β̂ | "
            "paper: KDE of every β̂ (the paper's)."
        ),
    ] = "deconvolve",
    bootstrap: Annotated[
        int,
        typer.Option(
            help="--method deconvolve: bootstrap replicates (recordings, then vehicles) for "
            "the 90 % band and intervals; 0 for none."
        ),
    ] = 200,
    posteriors: Annotated[
        Path | None,
        typer.Option(
            help="--method deconvolve: write each vehicle's posterior mean and 90 % interval of "
            "β (Parquet)."
        ),
    ] = None,
) -> None:
    """Fit the naturalistic density of β and write it as kde.pkl.

    By default (--method deconvolve) the population density is deconvolved from every
    vehicle's likelihood curve (identifiable or not), with a bootstrap band. With --method
    kde, non-identifiable and non-converged β̂ are left out unless --keep-all (the counts
    are printed); --method paper keeps every finite β̂. With a holdout option, the held-out recordings get their own density
    (kde-test.pkl), as the paper keeps the ego's test data apart; --split train,eval,test
    writes one density per part on disjoint recordings into the folder --out
    (kde-train/-eval/-test.pkl), committed as a whole.
    """
    from isgmt_data.cli.common import (
        check_output,
        claim_output,
        commit_folder,
        discard_folder,
        keep,
        staging_folder,
    )
    from isgmt_data.density import artifact
    from isgmt_data.density import fit as fitlib
    from isgmt_data.density.distributions import tv_distance
    from isgmt_data.errors import InputError

    paths = list(betas) if betas else [Path("betas.parquet")]
    bw = fitlib.parse_bandwidth(bandwidth)
    sup = fitlib.parse_support(support)
    if boundary not in ("reflect", "truncate"):
        raise InputError(f"--boundary must be reflect or truncate, got {boundary!r}")
    if weights not in ("none", "se"):
        raise InputError(f"--weights must be none or se, got {weights!r}")
    if method not in fitlib.FIT_METHODS:
        raise InputError(f"--method must be one of {', '.join(fitlib.FIT_METHODS)}, got {method!r}")
    deconvolve = method == "deconvolve"
    if deconvolve and sup is None:
        raise InputError("--method deconvolve needs a finite --support (e.g. -1,3)")
    if bootstrap < 0:
        raise InputError(f"--bootstrap must be >= 0, got {bootstrap}")
    if posteriors is not None and not deconvolve:
        raise InputError("--posteriors needs --method deconvolve")
    if posteriors is not None and (split_parts is not None or holdout_recordings is not None
                                   or holdout_fraction is not None):
        raise InputError("--posteriors is for one density of all recordings; leave out --split/--holdout-*")
    if holdout_recordings is not None and holdout_fraction is not None:
        raise InputError("give either --holdout-recordings or --holdout-fraction, not both")
    if split_parts is not None and (holdout_recordings is not None or holdout_fraction is not None):
        raise InputError("give either --split or a --holdout option, not both")
    if split_fractions is not None and split_parts is None:
        raise InputError("--split-fractions needs --split")
    # its value is checked by split_into_parts, the one home of the split kinds
    if split_by.strip().lower() != "recording" and split_parts is None:
        raise InputError("--split-by needs --split")
    fractions = None
    if split_fractions is not None:
        try:
            fractions = [float(t) for t in split_fractions.split(",")]
        except ValueError:
            raise InputError(
                f"--split-fractions must be comma-separated numbers, got {split_fractions!r}"
            ) from None

    if overwrite and split_parts is None:
        raise InputError("--overwrite goes with --split (a single kde.pkl is replaced atomically "
                         "without it)")
    # every output is checked before any work: the names of the split parts are known now
    if split_parts is not None:
        folder = out if out is not None else Path("kde")
        _check_split_outputs(folder, paths, [("--plot", plot), ("--grid-json", grid_json)])
        claim_output(folder)
        _check_split_folder(folder, overwrite)  # under the lock: a run that just ended counts
    else:
        out = out if out is not None else Path("kde.pkl")
        folder = None
        if holdout_recordings is not None or holdout_fraction is not None:
            targets = [out, _derived(out, "-test")]
            grids = [grid_json, _derived(grid_json, "-test")] if grid_json else []
        else:
            targets, grids = [out], [grid_json] if grid_json else []
        outputs = [("--out", targets), ("--grid-json", grids), ("--plot", [plot] if plot else []),
                   ("--posteriors", [posteriors] if posteriors else [])]
        for option, files in outputs:
            for target in files:
                check_output(target, "file", option=option, inputs=paths)
        for option, files in outputs:
            for target in files:
                claim_output(target, option=option)

    table, inputs = fitlib.read_betas(paths)
    if deconvolve:
        # every vehicle enters through its likelihood curve: no filter (a vehicle whose
        # decisions say nothing on β has a flat curve and changes nothing)
        selection = fitlib.Selection(table=table.reset_index(drop=True), n_rows=int(len(table)))
        if selection.n_rows == 0:
            raise InputError("the β table is empty (0 rows); nothing to fit")
        settings = {"method": method, "support": list(sup), "n_bootstrap": bootstrap, "seed": seed}
    else:
        selection = fitlib.select_betas(table, keep_all=keep_all or method == "paper", support=sup)
        settings = {
            "method": method,
            "bandwidth": bw,
            "support": None if sup is None else list(sup),
            "boundary": boundary,
            "weights": weights,
            "keep_all": keep_all or method == "paper",
        }

    parts: list[tuple[str, Path, object]] = []
    split = None
    if split_parts is not None:
        rows_by_part, split = fitlib.split_into_parts(
            selection.table, split_parts.split(","), fractions, seed, by=split_by
        )
        parts = [(part, folder / f"kde-{part}.pkl", rows) for part, rows in rows_by_part.items()]
    elif holdout_recordings is not None or holdout_fraction is not None:
        ids = _parse_ids(holdout_recordings) if holdout_recordings is not None else None
        train, test, split = fitlib.split_by_recording(selection.table, ids, holdout_fraction, seed)
        parts = [("train", out, train), ("test", _derived(out, "-test"), test)]
    else:
        parts = [("all", out, selection.table)]

    truth_path = truth if truth is not None else fitlib.find_truth(inputs)
    truth_doc = fitlib.load_truth(truth_path) if truth_path is not None else None

    fitted = {}
    deconvolved: dict[str, object] = {}
    for part, target, rows in parts:
        # Estimator warnings (e.g. ties biasing CV) become one "note:" line each.
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UserWarning)
            if deconvolve:
                dd = fitlib.fit_deconvolved(rows, sup, bootstrap, seed, where=f"the {part} rows")
                kde, part_settings = dd.kde_, {
                    **settings,
                    "node_spacing": float(dd.node_spacing),
                    "bandwidth": float(dd.node_spacing),
                    "boundary": "reflect",
                    "smoothing": dd.smoothing_,
                    "smoothing_cv": dd.cv_scores_,
                    "n_informative": dd.n_informative_,
                }
            else:
                dd = None
                kde = fitlib.fit_betas(
                    rows, bandwidth=bw, support=sup, boundary=boundary, weights=weights
                )
                part_settings = settings
        for w in {str(c.message) for c in caught}:
            typer.echo(f"note ({part}): {w}", err=True)
        prov = fitlib.build_provenance(rows, inputs, selection, part_settings, split, part)
        fitted[part] = (kde, target, rows, prov)
        deconvolved[part] = dd

    tv = tv_test = None
    if truth_doc is not None:
        main_kde = next(iter(fitted.values()))[0]
        tv = tv_distance(main_kde, truth_doc["x"], truth_doc["density"])
        if "test" in fitted:
            tv_test = tv_distance(fitted["test"][0], truth_doc["x"], truth_doc["density"])
    # Without --split every file is written atomically where it belongs; with --split they
    # all go into a staging folder beside --out that replaces it in one step at the end.
    staging = staging_folder(folder) if folder is not None else None

    def dest(path: Path) -> Path:
        """Where ``path`` is written now: itself, or its place in the staging folder."""
        return path if staging is None else staging / path.name

    def mark(path: Path) -> None:
        if staging is None:
            keep(path)  # complete where it belongs: named if a later step is interrupted

    try:
        # The figure and the grids first, the densities last: a failing plot leaves no kde.pkl
        # behind that looks like a finished run.
        grid_paths = []
        if grid_json is not None:
            for part, (kde, _target, _rows, prov) in fitted.items():
                if split is not None and "parts" in split:  # --split: every part gets its suffix
                    gpath = _derived(grid_json, f"-{part}")
                else:
                    gpath = grid_json if part in ("all", "train") else _derived(grid_json, "-test")
                artifact.export_grid(
                    kde, dest(gpath), location=prov["location"], dataset=prov["dataset"], part=part
                )
                mark(gpath)
                grid_paths.append(gpath)
        if plot is not None:
            from isgmt_data.density.plot import plot_kde

            kde, _target, rows, prov = next(iter(fitted.values()))
            test_kde = fitted["test"][0] if "test" in fitted else None
            title = f"β density — {prov['dataset']} / {prov['location']}"
            what = "deconvolved density" if deconvolve else "KDE"
            label = f"{what}, training recordings" if test_kde is not None else what
            first = next(iter(deconvolved.values()))
            plot_kde(
                kde, dest(plot), truth=truth_doc, test_kde=test_kde, title=title, tv=tv, label=label,
                uncertainty=None if first is None else first.uncertainty_,
                samples=rows["beta"].to_numpy(dtype=float)[np.isfinite(rows["beta"].to_numpy(dtype=float))]
                if deconvolve else None,
            )
            mark(plot)
        if posteriors is not None:
            from isgmt_data._atomic import atomic_path

            post = fitlib.posterior_table(deconvolved["all"], fitted["all"][2])
            with atomic_path(posteriors) as tmp:
                post.to_parquet(tmp, index=False)
            mark(posteriors)
        for part, (kde, target, _rows, prov) in fitted.items():
            dd = deconvolved[part]
            artifact.save_kde(kde, dest(target), prov, uncertainty=None if dd is None else dd.uncertainty_)
            mark(target)
        if staging is not None:
            _write_manifest(staging, fitted, split, seed)
            commit_folder(staging, folder)  # and names it as kept
    except BaseException:
        if staging is not None:
            discard_folder(staging)
        raise

    # Report.
    reasons = ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in selection.left_out.items() if v)
    typer.echo(
        f"read {selection.n_rows} β from {len(paths)} table(s); used {selection.n_used}, "
        f"left out {selection.n_left_out}"
        + (f" ({reasons})" if reasons else "")
        + (
            ""
            if keep_all or not selection.n_left_out
            else "; --keep-all keeps non-identifiable/non-converged"
        )
    )
    for part, (kde, target, _rows, prov) in fitted.items():
        stats = artifact.describe(kde)
        label = {
            "all": "density",
            "train": "training density",
            "eval": "evaluation density",
            "test": "test density",
        }[part]
        recs = ",".join(map(str, prov["recordings"]))
        dd = deconvolved[part]
        if dd is not None:
            unc = dd.uncertainty_
            ivs = "" if unc is None else (
                f"; 90 % intervals: mean [{unc['mean'][1]:.3f}, {unc['mean'][2]:.3f}], "
                f"share β<0 {unc['share_negative'][0]:.3f} [{unc['share_negative'][1]:.3f}, "
                f"{unc['share_negative'][2]:.3f}]"
            )
            typer.echo(
                f"{label}: deconvolved from {dd.n_vehicles_} vehicles ({dd.n_informative_} with "
                f"information on β; recordings {recs}), smoothing κ = {dd.smoothing_:g} "
                f"(held-out {dd.cv_scores_['folds'] if dd.cv_scores_ else 'n/a'}), mean "
                f"{stats['mean']:.3f}, std {stats['std']:.3f}, mode {stats['mode']:.3f}{ivs} → {target}"
            )
            continue
        typer.echo(
            f"{label}: n = {kde.samples_.size} (recordings {recs}), bandwidth {kde.bandwidth_:.4f} "
            f"({bw}), mean {stats['mean']:.3f}, std {stats['std']:.3f}, mode {stats['mode']:.3f} → {target}"
        )
    if tv is not None:
        typer.echo(f"total-variation distance to the ground truth ({truth_doc['path']}): {tv:.4f}")
    if tv_test is not None:
        typer.echo(f"total-variation distance of the test density to the ground truth: {tv_test:.4f}")
    for gpath in grid_paths:
        typer.echo(f"grid: {gpath}")
    if plot is not None:
        typer.echo(f"plot: {plot}")
    if posteriors is not None:
        typer.echo(f"posteriors: {posteriors}")
