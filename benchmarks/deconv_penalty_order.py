"""Is the floor of the test shapes the penalty, not the rule? TV at every κ per penalty order (issue 13).

``deconv_smoothing_rules.py`` shows that even the best κ in hindsight misses TV ≤ 0.06 for
the skewed and bimodal shapes at 600 vehicles of the choice model. This script refits the
same kind of datasets with the roughness penalty on the first, second (the estimator's)
or third differences of the log masses (κ → ∞: uniform, log-linear, Gaussian) and reports
per order the TV of the best κ in hindsight and of the Laplace marginal-likelihood pick
(which needs no folds, so it is cheap here).

Usage: ``python benchmarks/deconv_penalty_order.py [--datasets 5] [--json benchmarks/deconv_penalty_order.json]``
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy import special
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from deconv_density import REGIMES, _choice_model_curves, _grid  # noqa: E402

from isgmt_data.density import tv_distance  # noqa: E402
from isgmt_data.density.deconvolve import DEFAULT_SMOOTHING_GRID, DeconvolvedDensity, _Problem  # noqa: E402


def _problem(lik: np.ndarray, kappa: float, n_nodes: int, order: int) -> _Problem:
    prob = _Problem(lik, kappa, n_nodes)
    dk = np.diff(np.eye(n_nodes), n=order, axis=0)
    prob.penalty = dk.T @ dk
    prob.curv = prob.kappa * prob.penalty + np.ones((n_nodes, n_nodes))
    return prob


def per_order(curves: np.ndarray, x: np.ndarray, p: np.ndarray, order: int, kappas: np.ndarray) -> dict:
    dd = DeconvolvedDensity(n_bootstrap=0, smoothing=1.0).fit(curves, _grid())
    n_nodes = dd.nodes_.size
    lik = dd._node_lik(curves, _grid())
    lik = lik[lik.min(axis=1) < 1.0 - 1e-12]
    w = np.ones(lik.shape[0])
    q = np.linalg.qr(np.eye(n_nodes) - 1.0 / n_nodes, mode="reduced")[0][:, : n_nodes - 1]
    tv, laml = [], []
    theta = np.zeros(n_nodes)
    for kap in kappas[::-1]:
        prob = _problem(lik, kap, n_nodes, order)
        theta = prob.fit(w, theta)
        a = prob.hessian(theta, w) - prob.curv
        sign, logdet = np.linalg.slogdet(q.T @ (a + kap * prob.penalty) @ q)
        ll = float(prob.log_marginal(theta, lik).sum())
        laml.append(ll - 0.5 * kap * float(theta @ prob.penalty @ theta)
                    + 0.5 * (n_nodes - order) * np.log(kap) - 0.5 * logdet if sign > 0 else -np.inf)
        tv.append(tv_distance(dd._as_kde(special.softmax(theta)), x, p))
    tv, laml = np.asarray(tv[::-1]), np.asarray(laml[::-1])
    return {"tv_per_kappa": tv.tolist(), "tv_oracle": float(tv.min()), "tv_laml": float(tv[np.argmax(laml)]),
            "kappa_oracle": float(kappas[np.argmin(tv)]), "kappa_laml": float(kappas[np.argmax(laml)])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", type=int, default=5)
    ap.add_argument("--vehicles", type=int, default=600)
    ap.add_argument("--json", type=Path, default=Path(__file__).with_name("deconv_penalty_order.json"))
    args = ap.parse_args()
    from isgmt_data.synth.standins import density_for

    lam, decisions = REGIMES["informative"]
    kappas = np.asarray(DEFAULT_SMOOTHING_GRID, dtype=float)
    orders = {1: kappas / 100.0, 2: kappas, 3: kappas * 100.0}  # κ scales with the order's reach
    doc: dict = {"vehicles": args.vehicles, "kappa_grid": {str(k): v.tolist() for k, v in orders.items()}}
    with threadpool_limits(limits=1, user_api="blas"):
        for name, loc in (("skewed", "heckstrasse"), ("bimodal", "heckstrasse"), ("standin", "heckstrasse")):
            dens = density_for(name, loc)
            rows = []
            for k in range(args.datasets):
                seed = 1000 * k + 29
                _, _, curves = _choice_model_curves(dens, args.vehicles, seed=seed, lam=lam, decisions=decisions)
                row = {"seed": seed, **{f"order{o}": per_order(curves, dens.x, dens.density, o, kg)
                                        for o, kg in orders.items()}}
                rows.append(row)
                print(name, seed, {o: (round(row[o]["tv_oracle"], 4), round(row[o]["tv_laml"], 4))
                                   for o in row if o != "seed"}, flush=True)
            doc[f"{name}:{loc}"] = {"runs": rows, "mean": {
                f"order{o}": {m: float(np.mean([r[f"order{o}"][m] for r in rows])) for m in ("tv_oracle", "tv_laml")}
                for o in orders}}
            print(name, json.dumps(doc[f"{name}:{loc}"]["mean"]), flush=True)
            args.json.write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
