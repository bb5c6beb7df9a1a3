"""Which rule should choose the deconvolution's smoothing κ? Every rule on the same fits (issue 13).

For every dataset, the deconvolution is fitted at every κ of a grid once on all vehicles
(giving the TV to the true density per κ, the Laplace-approximate marginal likelihood of
κ and the effective degrees of freedom), once per held-out recording and once per fold of
a K-fold split of the vehicles (held-out marginal log-likelihood per vehicle). The rules
are then applied to these numbers, so they are compared on identical fits:

``one_se_recordings``   the current rule: largest κ within one SE of the best held-out score, recordings as folds
``max_recordings``      the held-out maximiser, recordings as folds
``max_kfold``           the held-out maximiser, K random folds of vehicles
``one_se_kfold``        the one-SE rule on the K-fold scores
``laml``                the maximiser of the Laplace-approximate marginal likelihood of κ
                        (the penalty read as a Gaussian prior on θ; REML-type, no refits on folds)
``aic``                 the maximiser of log-lik − effective degrees of freedom
``oracle``              the best κ in hindsight (not a rule: the floor)

Datasets: ``--choice-datasets`` per density drawn from the IRL's own choice model
(informative regime of ``deconv_density.py``: λ = 8, 5–30 decisions, ``--vehicles``
drivers in 3 "recordings"), for the stand-ins of the four sites and the two test shapes;
and every synth → extract dataset cached under ``--cache`` (folders with a
``betas.parquet`` beside a ``*-dataset-v1.1`` root holding the ground truth).

Usage: ``python benchmarks/deconv_smoothing_rules.py [--choice-datasets 8] [--cache DIR ...]
[--json benchmarks/deconv_smoothing_rules.json]``
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy import special
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from deconv_density import REGIMES, _choice_model_curves, _grid, _truth  # noqa: E402

from isgmt_data.density import tv_distance  # noqa: E402
from isgmt_data.density.deconvolve import DeconvolvedDensity, _Problem, smoothing_grid_for  # noqa: E402

RULES = ("one_se_recordings", "max_recordings", "max_kfold", "one_se_kfold", "laml", "aic", "oracle")
CHOICE_DENSITIES = (("standin", "heckstrasse"), ("standin", "aseag"), ("standin", "neuweiler"),
                    ("standin", "thiergarten"), ("bimodal", "heckstrasse"), ("skewed", "heckstrasse"))


def _held_out(lik: np.ndarray, fold: np.ndarray, kappas: np.ndarray, n_nodes: int, order: int) -> np.ndarray:
    """Per-vehicle held-out log marginal of every κ, (K, n)."""
    w = np.ones(lik.shape[0])
    contrib = np.zeros((kappas.size, lik.shape[0]))
    for f in np.unique(fold):
        train, test = fold != f, fold == f
        theta = np.zeros(n_nodes)
        for k in np.argsort(-kappas):  # smoothest first: warm starts
            prob = _Problem(lik[train], kappas[k], n_nodes, order)
            theta = prob.fit(w[train], theta)
            contrib[k, test] = prob.log_marginal(theta, lik[test])
    return contrib


def _one_se(contrib: np.ndarray, kappas: np.ndarray) -> int:
    scores = contrib.sum(axis=1)
    best = int(np.argmax(scores))
    se = np.sqrt(contrib.shape[1]) * (contrib[best][None, :] - contrib).std(axis=1)
    within = np.flatnonzero(scores >= scores[best] - se)
    return int(within[np.argmax(kappas[within])])


def evaluate(curves: np.ndarray, groups: np.ndarray, x: np.ndarray, p: np.ndarray, seed: int,
             n_kfold: int, order: int = 2) -> dict:
    """Per-κ numbers and every rule's pick on one dataset (penalty on the ``order``-th differences)."""
    kappas = np.asarray(smoothing_grid_for(order), dtype=float)
    dd = DeconvolvedDensity(n_bootstrap=0, smoothing=1.0)
    dd.fit(curves, _grid(), groups=groups)  # sets nodes_; the fits below reuse its likelihood matrix
    n_nodes = dd.nodes_.size
    lik = dd._node_lik(curves, _grid())
    keep = lik.min(axis=1) < 1.0 - 1e-12
    lik, groups = lik[keep], groups[keep]
    n = lik.shape[0]
    w = np.ones(n)
    # an orthonormal basis of the sum-zero subspace (softmax's free constant removed)
    q_basis = np.linalg.qr(np.eye(n_nodes) - 1.0 / n_nodes, mode="reduced")[0][:, : n_nodes - 1]
    tv, laml, aic, loglik, edf = [], [], [], [], []
    theta = np.zeros(n_nodes)
    for kap in kappas[::-1]:  # smoothest first: warm starts
        prob = _Problem(lik, kap, n_nodes, order)
        theta = prob.fit(w, theta)
        ll = float(prob.log_marginal(theta, lik).sum())
        a = prob.hessian(theta, w) - prob.curv  # −∇² of the log-likelihood
        pen = kap * prob.penalty
        h = q_basis.T @ (a + pen) @ q_basis
        sign, logdet = np.linalg.slogdet(h)
        # log p(data | κ) ≈ ℓ(θ̂) − κ/2 θ̂ᵀPθ̂ + ½ log|κP|₊ − ½ log|A + κP| (J − order penalised directions)
        laml.append(ll - 0.5 * kap * float(theta @ prob.penalty @ theta)
                    + 0.5 * (n_nodes - order) * np.log(kap) - 0.5 * logdet if sign > 0 else -np.inf)
        df = float(np.trace(np.linalg.solve(h, q_basis.T @ a @ q_basis)))
        edf.append(df)
        aic.append(ll - df)
        loglik.append(ll)
        g = special.softmax(theta)
        tv.append(tv_distance(dd._as_kde(g), x, p))
    tv, laml, aic, edf = (np.asarray(v[::-1]) for v in (tv, laml, aic, edf))
    _, rec = np.unique(groups, return_inverse=True)
    rng = np.random.default_rng(seed)
    kfold = rng.permutation(n) % n_kfold
    if rec.max() == 0:  # one recording: 5 folds of vehicles, as DeconvolvedDensity does
        rec = np.random.default_rng(seed).permutation(n) % 5
    c_rec = _held_out(lik, rec, kappas, n_nodes, order)
    c_kf = _held_out(lik, kfold, kappas, n_nodes, order)
    pick = {
        "one_se_recordings": _one_se(c_rec, kappas),
        "max_recordings": int(np.argmax(c_rec.sum(axis=1))),
        "max_kfold": int(np.argmax(c_kf.sum(axis=1))),
        "one_se_kfold": _one_se(c_kf, kappas),
        "laml": int(np.argmax(laml)),
        "aic": int(np.argmax(aic)),
        "oracle": int(np.argmin(tv)),
    }
    return {
        "n_informative": int(n),
        "tv_per_kappa": tv.tolist(),
        "laml_per_kappa": laml.tolist(),
        "edf_per_kappa": edf.tolist(),
        "held_out_recordings": c_rec.sum(axis=1).tolist(),
        "held_out_kfold": c_kf.sum(axis=1).tolist(),
        "kappa": {r: float(kappas[i]) for r, i in pick.items()},
        "tv": {r: float(tv[i]) for r, i in pick.items()},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--choice-datasets", type=int, default=8)
    ap.add_argument("--vehicles", type=int, default=600)
    ap.add_argument("--kfold", type=int, default=5)
    ap.add_argument("--penalty-order", type=int, default=2)
    ap.add_argument("--cache", type=Path, action="append", default=[])
    ap.add_argument("--json", type=Path, default=Path(__file__).with_name("deconv_smoothing_rules.json"))
    args = ap.parse_args()
    from isgmt_data.irl.types import read_betas_file, read_curves
    from isgmt_data.synth.standins import density_for

    doc: dict = {"kappa_grid": list(smoothing_grid_for(args.penalty_order)), "penalty_order": args.penalty_order,
                 "rules": list(RULES), "kfold": args.kfold,
                 "choice_model": {"vehicles": args.vehicles, "regime": "informative", "groups": {}},
                 "synth": {}}

    def summary(rows: list[dict]) -> dict:
        return {r: float(np.mean([row["tv"][r] for row in rows])) for r in RULES}

    def save() -> None:
        args.json.write_text(json.dumps(doc, indent=1) + "\n")

    lam, decisions = REGIMES["informative"]
    t0 = time.process_time()
    with threadpool_limits(limits=1, user_api="blas"):
        for name, loc in CHOICE_DENSITIES if args.choice_datasets > 0 else ():
            dens = density_for(name, loc)
            rows = []
            for k in range(args.choice_datasets):
                seed = 1000 * k + 29  # not the seeds the earlier rules were looked at on
                _, _, curves = _choice_model_curves(dens, args.vehicles, seed=seed, lam=lam, decisions=decisions)
                row = evaluate(curves, np.arange(args.vehicles) % 3, dens.x, dens.density, seed, args.kfold,
                               args.penalty_order)
                rows.append({"seed": seed, **row})
                print(name, loc, seed, json.dumps(row["tv"]), flush=True)
            key = f"{name}:{loc}"
            doc["choice_model"]["groups"][key] = {"runs": rows, "mean_tv": summary(rows)}
            print(key, json.dumps(doc["choice_model"]["groups"][key]["mean_tv"]), flush=True)
            save()
        for cache in args.cache:
            for betas in sorted(cache.glob("*/betas.parquet")):
                table, _ = read_betas_file(betas)
                root = next(betas.parent.glob("*-dataset-v1.1"))
                _, truth = _truth(root)
                groups = table["recordingId"].astype(str).to_numpy()
                row = evaluate(read_curves(table), groups, np.asarray(truth["x"]), np.asarray(truth["density"]),
                               0, args.kfold, args.penalty_order)
                doc["synth"][betas.parent.name] = {"truth": truth.get("description"), **row}
                print(betas.parent.name, json.dumps(row["tv"]), json.dumps(row["kappa"]), flush=True)
                save()
    doc["cpu_seconds"] = round(time.process_time() - t0, 1)
    save()


if __name__ == "__main__":
    main()
