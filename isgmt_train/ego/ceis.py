"""CEIS: IS-guided meta training of the ego policy (Algorithm 1 of the paper, ego part).

For ``k = 1 … K``:

1. train the ego on ``p_{k-1}`` with rewards weighted by ``p_nat / p_{k-1}`` (``p_0`` is
   ``p_nat`` unless given, so round 1 is NEP-like, every weight 1);
2. cross-entropy evaluation of ``π_k`` from ``μ_{k-1}`` → ``μ*_k`` and the proposal
   ``q_k = N(μ*_k, σ²)`` (truncated to [−1, 3]), with its IS estimate of ``π_k``;
3. learnability check: every earlier proposal ``q_j`` (j < k, already trained on) is run
   with ``π_k``; if its raw success rate is below ``min_success`` the ego could not learn
   those scenarios and ``q_j`` is dropped from then on (the paper's filter). ``q_k`` itself
   has not been trained on yet and always stays;
4. ``p_k`` = equal-weight mixture of the kept ``q_1 … q_k`` (the whole mixture's density
   in the weights; optional defensive ``α · p_nat``).

The output policy is ``π_K`` (trained on ``p_{K-1}``); training warm-starts from
``π_{k-1}`` by default. Every stage draws from a seed derived from ``(seed, k, purpose)``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from isgmt_data._atomic import write_text_atomic
from isgmt_data.provenance import json_default
from isgmt_train.ego.config import EgoTrainConfig
from isgmt_train.ego.schemes import TrainingDistribution
from isgmt_train.ego.train import sidecar_fields, train_model
from isgmt_train.evaluation.cross_entropy import cross_entropy_search
from isgmt_train.evaluation.policy_files import resolve_social, save_policy
from isgmt_train.evaluation.rollout import episode_runner, run_episodes
from isgmt_train.evaluation.seeds import subseed
from isgmt_train.sim.outcomes import SUCCESS

__all__ = ["train_ceis"]

# purposes of derived seeds
_TRAIN, _CE_DRAWS, _CE_WORLDS, _CHECK_DRAWS, _CHECK_WORLDS = range(5)

Event = Callable[[str, int, int], None]


def _summary(est: Any) -> dict[str, Any]:
    return {
        "success": est.success_complement.p,
        "success_direct": est.success.p,
        "collision": est.collision.p,
        "timeout": est.timeout.p,
        "collision_se": est.collision.se,
        "ess": est.ess,
    }


def _learned(model: Any, config: EgoTrainConfig, proposal: Any, k: int, j: int,
             social: Any) -> float:
    """Raw success rate of ``model`` on ``check_episodes`` episodes with β ~ ``proposal``."""
    betas = proposal.sample(config.check_episodes, random_state=subseed(config.seed, k, _CHECK_DRAWS, j))
    _, out = run_episodes(model, config.scenario, betas, subseed(config.seed, k, _CHECK_WORLDS, j),
                          social=social, sim_options=_sim_options(config))
    return float(np.mean(out == SUCCESS))


def _sim_options(config: EgoTrainConfig) -> dict[str, Any]:
    opts = dict(config.sim_options)
    opts.setdefault("time_limit", config.time_limit)
    return opts


def train_ceis(config: EgoTrainConfig, progress: Callable[[int, int], None] | None = None,
               *, p0: Any = None, on_event: Event | None = None) -> Path:
    """Run Algorithm 1 for ``config.iterations`` rounds; save every ``π_k`` and the final one.

    Parameters
    ----------
    config : EgoTrainConfig
        ``timesteps`` per round; ``iterations`` = K; ``ce_*``, ``min_success``,
        ``check_episodes``, ``defensive``, ``warm_start`` as documented there.
    progress : callable ``(done_steps, total_steps) -> None``, optional
        Training progress over all rounds.
    p0 : Density or spec, optional
        ``p_0`` (default ``p_nat``). ``μ_0`` is its mean.
    on_event : callable ``(stage, k, K) -> None``, optional
        Called when a stage starts: ``"train"``, ``"ce"``, ``"check"``.

    Returns
    -------
    Path
        ``<out_dir>/ego.zip`` (``π_K``). Beside it: ``ego.json`` (sidecar with the CEIS
        history), ``ceis.json`` (per round: training distribution, CE μ path, estimate,
        learnability) and ``iter_<k>/ego.zip`` + ``.json`` for every round.
    """
    from isgmt_data.density import load_density

    social = resolve_social(config.social)
    p_nat = load_density(config.natural)
    start = load_density(p0) if p0 is not None else p_nat
    out = Path(config.out_dir)
    K = config.iterations
    total = K * config.timesteps
    training = TrainingDistribution.ceis(p_nat, [start])
    mu = float(start.mean())
    proposals: list[Any] = []
    keep: list[bool] = []
    history: list[dict[str, Any]] = []
    model = None
    steps_done = 0
    t_start = time.perf_counter()

    for k in range(1, K + 1):
        if on_event is not None:
            on_event("train", k, K)
        base = steps_done

        def prog(done: int, _tot: int, base=base) -> None:
            if progress is not None:
                progress(base + done, total)

        res = train_model(config, training, seed=subseed(config.seed, k, _TRAIN),
                          model=model if config.warm_start else None, progress=prog,
                          social=social)
        model = res.model
        steps_done += res.steps

        if on_event is not None:
            on_event("ce", k, K)
        run = episode_runner(model, config.scenario, subseed(config.seed, k, _CE_WORLDS),
                             social=social, sim_options=_sim_options(config))
        ce = cross_entropy_search(run, p_nat, mu0=mu, n_per_iter=config.ce_episodes,
                                  max_iter=config.ce_max_iter, n_final=config.ce_final_episodes,
                                  seed=subseed(config.seed, k, _CE_DRAWS))
        mu = ce.mu

        if on_event is not None:
            on_event("check", k, K)
        # proposals already in p_{k-1} were trained on: did the ego learn them?
        success_rates: list[float | None] = []
        for j, q in enumerate(proposals):
            if keep[j]:
                sr = _learned(model, config, q, k, j, social)
                success_rates.append(sr)
                keep[j] = sr >= config.min_success
            else:
                success_rates.append(None)
        proposals.append(ce.fitted)  # the training mixture adds its own defensive part
        keep.append(True)
        success_rates.append(float(np.mean(ce.outcomes == SUCCESS)))

        record = {
            "k": k,
            "trained_on": training.describe(),
            "train_steps": res.steps,
            "train_wall_s": round(res.wall_s, 3),
            "train_steps_per_s": res.steps_per_s,
            "train_outcomes": res.outcomes,
            "ce": ce.to_dict(),
            "mu_star": mu,
            "estimate": _summary(ce.estimate),
            "proposal_raw_success": success_rates,
            "learnable": list(keep),
        }
        training = TrainingDistribution.ceis(p_nat, proposals, learnable=keep,
                                             defensive=config.defensive)
        record["next_training_distribution"] = training.describe()
        history.append(record)
        sidecar = sidecar_fields(config, record_training(record), res, steps_total=steps_done,
                                 ceis_iteration=k)
        save_policy(model, out / f"iter_{k}" / "ego.zip", sidecar)

    wall = time.perf_counter() - t_start
    final_side = sidecar_fields(config, record_training(history[-1]), res, steps_total=steps_done,
                                ceis_iterations=K, ceis_history=[_brief(h) for h in history])
    final_side["wall_time_s"] = round(wall, 3)
    path = save_policy(model, out / "ego.zip", final_side)
    doc = {"config": config.to_dict(), "p0": getattr(start, "spec", str(p0)),
           "natural": config.natural, "wall_time_s": round(wall, 3), "iterations": history}
    write_text_atomic(out / "ceis.json", json.dumps(doc, indent=2, default=json_default,
                                                    allow_nan=False) + "\n")
    return path


class _Described:
    """A stand-in with ``describe()`` for the sidecar (the distribution π_k was trained on)."""

    def __init__(self, d: dict[str, Any]) -> None:
        self._d = d

    def describe(self) -> dict[str, Any]:
        return self._d


def record_training(record: dict[str, Any]) -> _Described:
    """The training distribution of a CEIS round, for :func:`sidecar_fields`."""
    return _Described(record["trained_on"])


def _brief(h: dict[str, Any]) -> dict[str, Any]:
    return {"k": h["k"], "trained_on": h["trained_on"]["p_train"], "mu_star": h["mu_star"],
            "estimate": h["estimate"], "learnable": h["learnable"]}
