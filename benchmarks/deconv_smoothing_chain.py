"""TV to the truth at every κ for the synthetic-chain datasets (issue 13): the smoothing choice.

``python benchmarks/deconv_smoothing_chain.py NAME ...`` reads ``/tmp/deconv-data/NAME``
(``betas.parquet`` and the dataset beside it, as ``deconv_density.py --generate`` writes
them) and prints one JSON line per dataset: the κ the one-standard-error rule chose, the
held-out maximiser, every κ's held-out score minus the best, and the TV at every κ of
:data:`~isgmt_data.density.deconvolve.DEFAULT_SMOOTHING_GRID`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from deconv_density import SUPPORT, _truth  # noqa: E402

from isgmt_data.density import tv_distance  # noqa: E402
from isgmt_data.density.deconvolve import DEFAULT_SMOOTHING_GRID, DeconvolvedDensity  # noqa: E402
from isgmt_data.density.fit import fit_deconvolved  # noqa: E402
from isgmt_data.irl.types import CURVE_GRID, read_betas_file, read_curves  # noqa: E402

for name in sys.argv[1:]:
    d = Path("/tmp/deconv-data") / name
    table, meta = read_betas_file(d / "betas.parquet")
    root = next(d.glob("*-dataset-v1.1"))
    truth, doc = _truth(root)
    x, p = np.asarray(doc["x"]), np.asarray(doc["density"])
    dd = fit_deconvolved(table, SUPPORT, 0, seed=0)
    cv = dd.cv_scores_
    curves = read_curves(table)
    tv = []
    for k in DEFAULT_SMOOTHING_GRID:
        f = DeconvolvedDensity(smoothing=float(k), n_bootstrap=0).fit(curves, CURVE_GRID)
        tv.append(round(tv_distance(f.kde_, x, p), 4))
    sc = np.asarray(cv["held_out_log_marginal"])
    print(json.dumps({"dataset": name, "chosen": dd.smoothing_, "argmax": DEFAULT_SMOOTHING_GRID[int(np.argmax(sc))],
                      "score_minus_best": [round(float(v - sc.max()), 2) for v in sc], "tv": tv}), flush=True)
