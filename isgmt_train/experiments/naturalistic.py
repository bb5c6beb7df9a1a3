"""Table III's data step: synthetic recordings of a site → β by IRL → train / eval / test KDEs.

The paper fits its naturalistic densities to real inD / rounD recordings, split by
recording into training, intermediate-evaluation and test parts. Here the recordings are
synthetic (seeded, with ground truth; the licensed data can be put in their place) and go
through the same commands a user runs: ``isgmt-data synth``, ``extract`` and
``fit-kde --split train,eval,test``. A site whose three KDEs exist is not prepared again.
"""

from __future__ import annotations

from pathlib import Path

from isgmt_data.errors import InputError
from isgmt_train.experiments.budgets import budget_named

__all__ = ["DATASET_OF_SITE", "SPLITS", "prepare_site"]

#: The levelX dataset of each site.
DATASET_OF_SITE = {"heckstrasse": "inD", "aseag": "inD", "neuweiler": "rounD", "thiergarten": "rounD"}
#: The parts of the recordings, in the order ``fit-kde --split`` takes them.
SPLITS = ("train", "eval", "test")


def _run(argv: list[str]) -> None:
    from isgmt_data.cli import run

    code = run(argv)
    if code != 0:
        raise InputError(f"data step failed (exit {code}): isgmt-data {' '.join(argv)}")


def prepare_site(site: str, root: str, budget: str, seed: int = 0) -> dict[str, str]:
    """The three KDEs of ``site`` in ``root/data/<site>/kde/``, made if missing.

    Parameters
    ----------
    site : str
        A key of :data:`DATASET_OF_SITE`.
    root : str
        The experiment's ``--out`` folder.
    budget : str
        Its budget's name (recording length and count).
    seed : int, default 0
        Seed of the synthetic recordings and of the split (the same for every seed of
        the experiment: the seeds vary the training, the data stay).

    Returns
    -------
    dict
        ``{"<site>:train": path, "<site>:eval": path, "<site>:test": path}``.
    """
    if site not in DATASET_OF_SITE:
        raise InputError(f"unknown site {site!r}; choose one of {', '.join(DATASET_OF_SITE)}")
    b = budget_named(budget)
    d = Path(root) / "data" / site
    # the three KDEs are one folder, committed whole by fit-kde (the recordings and the β
    # table stay beside it): a site is prepared or not, never half
    kdes = {f"{site}:{part}": d / "kde" / f"kde-{part}.pkl" for part in SPLITS}
    if not all(p.is_file() for p in kdes.values()):
        dataset = DATASET_OF_SITE[site]
        recordings = d / f"{dataset}-dataset-v1.1"
        if not (recordings / "data").is_dir():
            _run(["synth", "--dataset", dataset, "--location", site, "--out", str(recordings),
                  "--recordings", str(b.recordings), "--duration", f"{b.recording_s:g}", "--seed", str(seed)])
        betas = d / "betas.parquet"
        if not betas.is_file():
            _run(["extract", "--dataset", dataset, "--location", site, "--root", str(recordings),
                  "--out", str(betas)])
        # --overwrite: a split folder without all three parts is from another --split
        _run(["fit-kde", str(betas), "--out", str(d / "kde"), "--split", ",".join(SPLITS),
              "--seed", str(seed), "--overwrite"])
    return {k: str(p) for k, p in kdes.items()}
