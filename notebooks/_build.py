"""Write the exploratory notebooks from the cell sources below (run: python notebooks/_build.py).

The notebooks are kept as code here so that `tests/test_notebooks.py` can execute exactly
the cells a user sees, with small sizes, and they never go stale.
"""

from __future__ import annotations

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent

NATURALISTIC_BETA = [
    ("md", """# Naturalistic β from drone recordings (synthetic Heckstraße)

This notebook runs the data side of isgmt on a **synthetic** inD Heckstraße dataset whose
drivers have known aggressiveness β (drawn from a *stand-in* density with the summaries the
authors published — not the real data): recordings in the published levelX layout →
per-vehicle β̂ by maximum-entropy IRL → a KDE of β, compared with the ground truth.

With real data, point `ROOT` at your `inD-dataset-v1.1` folder instead and skip the
ground-truth cells. β < 0 is aggressive, 0 selfish, > 0 cooperative."""),
    ("code", """import os
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

# sizes: a 10-minute recording runs in well under a minute on 2 cores
DURATION_S = float(os.environ.get("ISGMT_NB_DURATION_S", 600))
SEED = 0
ROOT = Path(tempfile.mkdtemp(prefix="isgmt-nb-")) / "inD-dataset-v1.1\""""),
    ("code", """from isgmt_data.synth import generate_dataset

root = generate_dataset(ROOT, dataset="inD", location="heckstrasse", n_recordings=1,
                        duration_s=DURATION_S, seed=SEED)
sorted(p.name for p in (root / "data").iterdir())"""),
    ("code", """from isgmt_data.ingest import read_recording

rec = read_recording(root / "data", 30)
classes = pd.Series(rec.tracks_meta.column("class").to_pylist()).value_counts()
print(f"recording {rec.recording_id}: {rec.n_tracks} tracks, {rec.recording_meta['duration']:.0f} s")
classes"""),
    ("code", """from isgmt_data.irl import extract_betas

betas, provenance = extract_betas(root, "inD", "heckstrasse")
print(f"λ̂ = {provenance['lambda']:.1f}  (ground truth: see groundtruth/density.json)")
betas.head()"""),
    ("code", """# ground truth lives apart from data/ and is never read by extract
truth = pd.concat(
    pd.read_csv(p).assign(recordingId=int(p.name[:2]))
    for p in sorted((root / "groundtruth").glob("*_groundtruth.csv"))
)
joined = betas.merge(truth[["recordingId", "trackId", "beta"]], on=["recordingId", "trackId"],
                     suffixes=("_hat", "_true"))
ident = joined[joined.identifiable & joined.converged]
rho = ident[["beta_hat", "beta_true"]].corr(method="spearman").iloc[0, 1]
rmse = float(np.sqrt(np.mean((ident.beta_hat - ident.beta_true) ** 2)))
print(f"{len(ident)} identifiable of {len(joined)}: Spearman {rho:.2f}, RMSE {rmse:.2f}")

fig, ax = plt.subplots(figsize=(4.5, 4.5))
ax.errorbar(ident.beta_true, ident.beta_hat, yerr=1.645 * ident.beta_se, fmt=".", alpha=0.4)
ax.plot([-1, 3], [-1, 3], "k--")
ax.set(xlabel="true β", ylabel="β̂ (IRL)", title="recovery on synthetic Heckstraße");"""),
    ("code", """import json

from isgmt_data.density import GaussianKDE
from isgmt_data.density.distributions import tv_distance

kde = GaussianKDE(bandwidth="scott", support=(-1, 3)).fit(ident.beta_hat.to_numpy())
gt = json.loads((root / "groundtruth" / "density.json").read_text())
x = np.linspace(-1, 3, 401)
tv = tv_distance(kde, np.asarray(gt["x"]), np.asarray(gt["density"]))

fig, ax = plt.subplots(figsize=(6, 3.5))
ax.hist(ident.beta_hat, bins=30, range=(-1, 3), density=True, alpha=0.3, label="β̂")
ax.plot(x, kde.pdf(x), label=f"KDE (h = {kde.bandwidth_:.2f})")
ax.plot(gt["x"], gt["density"], "--", label=f"stand-in truth (TV = {tv:.2f})")
ax.set(xlabel="β", ylabel="density")
ax.legend();"""),
]

SIMULATOR_IS = [
    ("md", """# The batched simulator and importance-sampling evaluation

Thousands of T-intersection worlds stepped together; social traffic whose aggressiveness
β is drawn per episode. We evaluate a naive *always fast* ego under the naturalistic
density `N(1.5, 0.5²)` with cross-entropy importance sampling and compare the unbiased
estimate with plain Monte Carlo."""),
    ("code", """import os

import matplotlib.pyplot as plt
import numpy as np

from isgmt_train.evaluation import cross_entropy_search, episode_runner, run_episodes
from isgmt_train.sim.outcomes import COLLISION

N = int(os.environ.get("ISGMT_NB_EPISODES", 1000))


def always_fast(obs):
    \"\"\"Ego that always picks the fastest desired speed (action indices slowest → fastest).\"\"\"
    return np.full(len(obs), 2)"""),
    ("code", """# collision rate of the naive ego against traffic of fixed β
grid = np.array([-1.0, 0.0, 1.0, 2.0, 3.0])
rates = []
for b in grid:
    _, outcome = run_episodes(always_fast, "t-intersection", np.full(N // 4, b), seed=0)
    rates.append(np.mean(outcome == COLLISION))
plt.plot(grid, rates, "o-")
plt.xlabel("social β (aggressive < 0 < cooperative)")
plt.ylabel("collision rate");"""),
    ("code", """from isgmt_data.density import load_density

p_nat = load_density("normal:1.5,0.5")
runner = episode_runner(always_fast, "t-intersection", seed=1)
result = cross_entropy_search(runner, p_nat, mu0=1.5, n_per_iter=N, n_final=N, seed=1)
est = result.estimate
print("CE proposal means:", [round(m, 3) for m in result.mu_path])
print(f"collision rate under p_nat: {est.collision.p:.4f} ± {est.collision.se:.4f} "
      f"(90% CI {est.collision.ci90[0]:.4f}–{est.collision.ci90[1]:.4f}), ESS {est.ess:.0f}")"""),
    ("code", """# plain Monte Carlo with the same number of final episodes, for comparison
_, outcome = run_episodes(always_fast, "t-intersection", p_nat.sample(N, random_state=2), seed=2)
p_mc = np.mean(outcome == COLLISION)
print(f"naive Monte Carlo: {p_mc:.4f} ± {np.sqrt(p_mc * (1 - p_mc) / N):.4f}")"""),
    ("md", """For this naive ego collisions are common (≈ 17 %), so the failure-conditioned β density
is close to `p_nat` itself: the CE search barely moves and the IS estimate is no tighter
than plain Monte Carlo. Importance sampling pays off for rare failures — a trained ego —
where naive Monte Carlo needs `n ≈ z²(1−p)/(ε²p)` episodes (see `docs/evaluation.md`)."""),
]

EXPLORE_RECORDING = [
    ("md", """# Exploring a recording

One recording of the embedded synthetic sample (inD Heckstraße, in the published levelX
layout; with real data, point `DATA` at your `inD-dataset-v1.1/data` folder): the road
users over the background, their classes, speed profiles, and the conflict zones where
the routes of the scene cross or merge."""),
    ("code", """import os

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from isgmt_data.ingest import read_recording
from isgmt_data.synth.sample import sample_root

root, _made = sample_root("inD", "heckstrasse")  # generated into the user cache once
DATA = root / "data"
rec_id = int(sorted(p.name[:2] for p in DATA.glob("*_tracks.csv"))[0])
rec = read_recording(DATA, rec_id)
print(f"recording {rec.recording_id}: {rec.n_tracks} road users, {rec.n_rows} rows, "
      f"{rec.recording_meta['duration']:.0f} s at {rec.frame_rate:g} Hz")"""),
    ("code", """meta = pd.DataFrame({name: rec.meta_column(name) for name in ("trackId", "class", "numFrames")})
meta["duration_s"] = meta.numFrames / rec.frame_rate
meta.groupby("class").agg(n=("trackId", "size"), mean_duration_s=("duration_s", "mean"))"""),
    ("code", """from isgmt_data.scenes import draw_scene, get_scene

scene = get_scene("heckstrasse")
fig, ax = plt.subplots(figsize=(7, 6))
draw_scene(ax, scene, labels=False)
x, y, tid = rec.column("xCenter"), rec.column("yCenter"), rec.column("trackId")
N_SHOWN = int(os.environ.get("ISGMT_NB_TRACKS", 60))
shown = np.isin(tid, rec.track_ids[:N_SHOWN])
ax.scatter(x[shown], y[shown], c=tid[shown], s=0.3, cmap="tab20")
ax.set(title=f"first {N_SHOWN} tracks over the background (local metres)", xlabel="x [m]", ylabel="y [m]");"""),
    ("code", """speed = np.hypot(rec.column("xVelocity"), rec.column("yVelocity"))
frame = rec.column("frame")
fig, ax = plt.subplots(figsize=(7, 3))
for t in rec.track_ids[:12]:
    m = tid == t
    ax.plot(frame[m] / rec.frame_rate, speed[m] * 3.6, lw=1)
ax.set(xlabel="time [s]", ylabel="speed [km/h]", title="speed profiles of the first 12 tracks");"""),
    ("code", """conflicts = pd.DataFrame([{"routes": f"{c.route_a} × {c.route_b}", "kind": c.kind}
                          for c in scene.conflicts])
print(f"{len(scene.routes)} routes, {len(conflicts)} conflicts")
conflicts.kind.value_counts()"""),
]

ONE_CEIS_RUN = [
    ("md", """# One CEIS run

Algorithm 1 of the paper on the T-intersection, with the naturalistic density fitted to
the embedded synthetic sample (Heckstraße): round by round, the CE proposal found against
the current ego, the importance weights the next round trains with, and the ego's
success, collision and timeout rates under p_nat with their 90 % intervals. The budget
here is tiny (it shows the loop, not a trained ego); `isgmt-train ceis` runs it at the
paper's."""),
    ("code", """import json
import os
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from isgmt_data.density import GaussianKDE, save_kde
from isgmt_data.irl import extract_betas
from isgmt_data.synth.sample import sample_root

STEPS = int(os.environ.get("ISGMT_NB_STEPS", 20000))
ROUNDS = int(os.environ.get("ISGMT_NB_ROUNDS", 2))
EPISODES = int(os.environ.get("ISGMT_NB_EPISODES", 300))
OUT = Path(tempfile.mkdtemp(prefix="isgmt-ceis-"))

root, _made = sample_root("inD", "heckstrasse")
betas, _prov = extract_betas(root, "inD", "heckstrasse")
ident = betas[betas.identifiable & betas.converged]
p_nat = GaussianKDE(bandwidth="scott", support=(-1, 3)).fit(ident.beta.to_numpy())
save_kde(p_nat, OUT / "kde.pkl")
print(f"KDE of {len(ident)} identifiable drivers: mean {p_nat.mean():.2f}")"""),
    ("code", """import torch

from isgmt_train.ego import EgoTrainConfig
from isgmt_train.ego.ceis import train_ceis

torch.set_num_threads(1)
config = EgoTrainConfig(scheme="ceis", natural=str(OUT / "kde.pkl"), timesteps=STEPS, iterations=ROUNDS,
                        ce_episodes=EPISODES, ce_final_episodes=EPISODES, ce_max_iter=3,
                        check_episodes=EPISODES // 4, n_envs=32, out_dir=str(OUT / "ceis"), seed=0)
train_ceis(config)
doc = json.loads((OUT / "ceis" / "ceis.json").read_text())
for it in doc["iterations"]:
    print(f"round {it['k']}: proposal {it['proposal']}, SR {it['estimate']['success']:.3f}, "
          f"CR {it['estimate']['collision']:.4f}, TR {it['estimate']['timeout']:.4f}")"""),
    ("code", """from isgmt_data.density import load_density

x = np.linspace(-1, 3, 401)
fig, ax = plt.subplots(figsize=(6, 3.2))
ax.plot(x, p_nat.pdf(x), "k", lw=2, label="p_nat (KDE)")
p0 = load_density(doc["p0"]["spec"])
ax.plot(x, p0.pdf(x), "--", label=f"p_0 = {doc['p0']['spec']}")
for it in doc["iterations"]:
    q = load_density(it["proposal"])
    ax.plot(x, q.pdf(x), label=f"q_{it['k']} = {it['proposal']}")
ax.set(xlabel="β", ylabel="density", title="proposals over p_nat")
ax.legend(fontsize=7);"""),
    ("code", """# the training weights of each round: p_nat / p_k, bounded by the defensive component (≤ 1/α)
for it in doc["iterations"]:
    w = it["train_weights"]
    seen = "no weighted steps recorded" if w["min"] is None else f"weights seen in [{w['min']:.3g}, {w['max']:.3g}]"
    print(f"round {it['k']}: {seen}; ESS fraction of p_k {it['trained_on_ess_fraction']:.2f}")"""),
    ("code", """fig, ax = plt.subplots(figsize=(6, 3.2))
k = [it["k"] for it in doc["iterations"]]
for name, colour in (("SR", "tab:green"), ("CR", "tab:red"), ("TR", "tab:orange")):
    r = [it["estimate"]["rates"][name] for it in doc["iterations"]]
    p = np.array([v["p"] for v in r])
    lo, hi = np.array([v["ci90"][0] for v in r]), np.array([v["ci90"][1] for v in r])
    # the SR complement can sit just outside its [0, 1]-clipped interval: clip the bars
    ax.errorbar(k, p, yerr=[np.clip(p - lo, 0, None), np.clip(hi - p, 0, None)], fmt="o-", color=colour,
                label=name, capsize=3)
ax.set(xlabel="CEIS round k", ylabel="rate under p_nat", ylim=(0, 1), xticks=k)
ax.legend();"""),
]


def _cell(kind: str, source: str) -> dict:
    lines = source.splitlines(keepends=True)
    if kind == "md":
        return {"cell_type": "markdown", "metadata": {}, "source": lines}
    return {"cell_type": "code", "execution_count": None, "metadata": {}, "outputs": [],
            "source": lines}


def notebook(cells: list[tuple[str, str]]) -> dict:
    """A minimal nbformat-4 notebook document from (kind, source) pairs."""
    return {
        "cells": [_cell(k, s) for k, s in cells],
        "metadata": {"kernelspec": {"display_name": "Python 3", "language": "python",
                                    "name": "python3"},
                     "language_info": {"name": "python"}},
        "nbformat": 4,
        "nbformat_minor": 5,
    }


NOTEBOOKS = {
    "01_naturalistic_beta.ipynb": NATURALISTIC_BETA,
    "02_simulator_and_importance_sampling.ipynb": SIMULATOR_IS,
    "03_exploring_a_recording.ipynb": EXPLORE_RECORDING,
    "04_one_ceis_run.ipynb": ONE_CEIS_RUN,
}

if __name__ == "__main__":
    for name, cells in NOTEBOOKS.items():
        (HERE / name).write_text(json.dumps(notebook(cells), indent=1, ensure_ascii=False) + "\n")
        print("wrote", HERE / name)
