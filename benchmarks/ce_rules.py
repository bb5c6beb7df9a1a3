"""The paper's CE rule and the multilevel rule side by side on the same scripted egos.

Both searches (SPEC budget: 1000 per iteration, 5000 final) and a naive Monte Carlo run
of ~50 000 episodes per ego, T-intersection, p_nat = N(1.5, 0.5²), 20 s limit. Writes
``benchmarks/ce_rules.json``. Usage: ``python benchmarks/ce_rules.py``
"""

import json
import sys
import time

import numpy as np

sys.path.insert(0, "benchmarks")
from criticality_score import fast, yielding  # noqa: E402

from isgmt_data.density import load_density  # noqa: E402
from isgmt_train.evaluation import cross_entropy_search, episode_runner, run_episodes  # noqa: E402
from isgmt_train.sim.outcomes import COLLISION, TIMEOUT  # noqa: E402

p_nat = load_density("normal:1.5,0.5")
opts = {"time_limit": 20.0}
out = {}
for name, pol in (("fast", fast), ("yielding", yielding)):
    for label, kw in (("multilevel", {}), ("paper", dict(rule="paper", alpha=0.0))):
        t = time.perf_counter()
        r = cross_entropy_search(episode_runner(pol, "t-intersection", seed=1, sim_options=opts), p_nat, 1.5, seed=1, **kw)
        e = r.estimate
        out[f"{name}/{label}"] = dict(mu_path=[round(m, 3) for m in r.mu_path], stop=r.stop_reason, CR=[e.collision.p, e.collision.se], TR=[e.timeout.p, e.timeout.se], episodes=e.n_episodes_total, wall_s=round(time.perf_counter()-t, 1), warnings=e.warnings())
        print(name, label, out[f"{name}/{label}"], flush=True)
    t = time.perf_counter()
    b = p_nat.sample(50000, random_state=9)
    b = b[(b >= -1) & (b <= 3)]
    _, o = run_episodes(pol, "t-intersection", b, seed=9, sim_options=opts)
    n = o.size
    cr, tr = np.mean(o == COLLISION), np.mean(o == TIMEOUT)
    out[f"{name}/naive"] = dict(CR=[cr, np.sqrt(cr*(1-cr)/n)], TR=[tr, np.sqrt(tr*(1-tr)/n)], episodes=n, wall_s=round(time.perf_counter()-t, 1))
    print(name, "naive", out[f"{name}/naive"], flush=True)
with open("benchmarks/ce_rules.json", "w") as f:
    json.dump(out, f, indent=1, default=float)
