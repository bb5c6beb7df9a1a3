"""λ̂'s model-based and robust standard errors over datasets of the choice model (issue 13).

One line of JSON per call: ``python benchmarks/deconv_lambda_se.py METHOD PERSISTENCE REPS
VEHICLES DECISIONS`` draws ``REPS`` datasets (β ~ U(0, 2) from ``default_rng(100 + r)``,
λ = 8, decisions from ``sample_decision_features(..., seed=1000 + r, persistence=P)``: a
driver keeps each choice for P decisions), fits λ (``lambda_method=METHOD``) and reports
λ̂'s mean and spread, the mean of ``lambda_se_`` and of ``robust_lambda_se()``, and how
often λ ± 1.645·se covers the true λ. The committed ``deconv_lambda_se.json`` holds the
five runs of docs/irl.md.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from isgmt_data.irl import MaxEntBetaEstimator
from isgmt_data.synth import sample_decision_features

LAM = 8.0


def main() -> None:
    method, pers, reps, nveh, ndec = sys.argv[1], *(int(x) for x in sys.argv[2:6])
    t = time.time()
    out = []
    for r in range(reps):
        beta = np.random.default_rng(100 + r).uniform(0.0, 2.0, nveh)
        f = sample_decision_features(beta, LAM, n_decisions=ndec, seed=1000 + r, persistence=pers)
        est = MaxEntBetaEstimator(lambda_method=method).fit(f)
        out.append((est.lambda_, est.lambda_se_, est.robust_lambda_se()))
    o = np.array(out)
    z = np.abs(o[:, 0] - LAM)
    print(json.dumps(dict(
        method=method, pers=pers, reps=reps, nveh=nveh, ndec=ndec, mean=o[:, 0].mean(), sd=o[:, 0].std(ddof=1),
        naive=o[:, 1].mean(), robust=o[:, 2].mean(), cov_naive=np.mean(z <= 1.645 * o[:, 1]),
        cov_robust=np.mean(z <= 1.645 * o[:, 2]), s_per_rep=(time.time() - t) / reps,
    )), flush=True)


if __name__ == "__main__":
    main()
