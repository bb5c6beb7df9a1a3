"""Is the skewed test density's miss the smoothing choice? TV to the truth at every κ (issue 13).

For the choice-model datasets of ``deconv_density.py``'s coverage part (informative regime:
λ = 8, 5–30 decisions, 600 drivers in 3 "recordings", seeds ``1000·k + 13``), fits the
deconvolution at every κ of the smoothing grid (no bootstrap) and reports the TV to the
true density per κ, the κ the held-out rule chose (one standard error) and the held-out
maximiser, for the bimodal, skewed and stand-in densities. If even the best κ in
hindsight ("oracle") misses the target, the smoothing choice is not the cause.

Usage: ``python benchmarks/deconv_smoothing.py [--datasets 5] [--json benchmarks/deconv_smoothing.json]``
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from deconv_density import REGIMES, _choice_model_curves, _grid  # noqa: E402

from isgmt_data.density import tv_distance  # noqa: E402
from isgmt_data.density.deconvolve import DEFAULT_SMOOTHING_GRID, DeconvolvedDensity  # noqa: E402
from isgmt_data.synth.standins import density_for  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", type=int, default=5)
    ap.add_argument("--vehicles", type=int, default=600)
    ap.add_argument("--densities", default="skewed,bimodal,standin")
    ap.add_argument("--json", type=Path, default=Path(__file__).with_name("deconv_smoothing.json"))
    args = ap.parse_args()
    lam, decisions = REGIMES["informative"]
    kappas = np.asarray(DEFAULT_SMOOTHING_GRID, dtype=float)
    doc = {"kappa": kappas.tolist(), "lambda": lam, "decisions": list(decisions), "n_vehicles": args.vehicles}
    for name in args.densities.split(","):
        dens = density_for(name, "heckstrasse")
        rows = []
        for k in range(args.datasets):
            _, _, curves = _choice_model_curves(dens, args.vehicles, seed=1000 * k + 13, lam=lam, decisions=decisions)
            groups = np.arange(args.vehicles) % 3
            chosen = DeconvolvedDensity(n_bootstrap=0, random_state=k).fit(curves, _grid(), groups=groups)
            scores = np.asarray(chosen.cv_scores_["held_out_log_marginal"])
            tv = [tv_distance(DeconvolvedDensity(smoothing=float(kap), n_bootstrap=0).fit(curves, _grid()).kde_,
                              dens.x, dens.density) for kap in kappas]
            rows.append({"seed": 1000 * k + 13, "tv_per_kappa": tv, "kappa_chosen": chosen.smoothing_,
                         "tv_chosen": tv_distance(chosen.kde_, dens.x, dens.density),
                         "kappa_held_out_max": float(kappas[int(np.argmax(scores))]),
                         "tv_held_out_max": tv[int(np.argmax(scores))], "tv_oracle": min(tv),
                         "kappa_oracle": float(kappas[int(np.argmin(tv))])})
            print(name, json.dumps({x: rows[-1][x] for x in rows[-1] if x != "tv_per_kappa"}), flush=True)
        doc[name] = {"runs": rows, **{f"mean_{x}": float(np.mean([r[x] for r in rows]))
                                       for x in ("tv_chosen", "tv_held_out_max", "tv_oracle")},
                     "mean_tv_per_kappa": np.mean([r["tv_per_kappa"] for r in rows], axis=0).tolist()}
        args.json.write_text(json.dumps(doc, indent=1) + "\n")
        print(name, {x: doc[name][x] for x in doc[name] if x.startswith("mean_tv_c") or x.endswith(("max", "oracle"))})


if __name__ == "__main__":
    main()
