"""Table III's data step: synthetic recordings of a site → β by IRL → train / eval / test KDEs.

The paper fits its naturalistic densities to real inD / rounD recordings, split by
recording into training, intermediate-evaluation and test parts. Here the recordings are
synthetic (seeded, with ground truth; the licensed data can be put in their place) and go
through the same commands a user runs: ``isgmt-data synth``, ``extract`` and
``fit-kde --split train,eval,test`` (by recording; by time blocks at a site with a single
recording). A site whose three KDEs exist is not prepared again.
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

#: Sites whose synthetic recordings are made with the right-of-way rules
#: (``synth --right-of-way``), still off by default (issue 14): Thiergarten's one long
#: recording froze after ≈ 1830 s without them (29 vehicles standing > 60 s, seed 0).
#: The other sites' densities were fitted on recordings without them and stay so.
RIGHT_OF_WAY_SITES = frozenset({"thiergarten"})


def _run(argv: list[str]) -> None:
    from isgmt_data.cli import run

    code = run(argv)
    if code != 0:
        raise InputError(f"data step failed (exit {code}): isgmt-data {' '.join(argv)}")


def site_recordings(site: str, recordings: int, recording_s: float) -> tuple[int, float, str]:
    """How many synthetic recordings of how many seconds a site gets, and how they split.

    A site has the recording ids of the real dataset (Heckstraße three, 30–32), so a budget
    of more recordings than that gets as many as there are, each longer, with the same
    simulated time in total. A site with fewer ids than the train / eval / test parts
    (rounD's Thiergarten has one) gets one long recording, split into time blocks.

    Parameters
    ----------
    site : str
        A key of :data:`DATASET_OF_SITE`.
    recordings : int
        The budget's recordings per site.
    recording_s : float
        The budget's seconds per recording.

    Returns
    -------
    (int, float, str)
        Recordings, seconds per recording, and ``fit-kde --split-by`` (``recording`` or
        ``time``).
    """
    from isgmt_data.ingest import get_location

    ids = get_location(DATASET_OF_SITE[site], site).recording_ids or ()
    total_s = float(recording_s) * int(recordings)
    n = min(int(recordings), len(ids))
    if n < len(SPLITS):
        return 1, total_s, "time"
    return n, total_s / n, "recording"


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
        n_recordings, duration_s, split_by = site_recordings(site, b.recordings, b.recording_s)
        recordings = d / f"{dataset}-dataset-v1.1"
        if not (recordings / "data").is_dir():
            _run(["synth", "--dataset", dataset, "--location", site, "--out", str(recordings),
                  "--recordings", str(n_recordings), "--duration", f"{duration_s:g}", "--seed", str(seed),
                  "--right-of-way" if site in RIGHT_OF_WAY_SITES else "--no-right-of-way"])
        betas = d / "betas.parquet"
        if not betas.is_file():
            _run(["extract", "--dataset", dataset, "--location", site, "--root", str(recordings),
                  "--out", str(betas)])
        # --overwrite: a split folder without all three parts is from another --split
        _run(["fit-kde", str(betas), "--out", str(d / "kde"), "--split", ",".join(SPLITS),
              "--split-by", split_by, "--seed", str(seed), "--overwrite"])
    return {k: str(p) for k, p in kdes.items()}
