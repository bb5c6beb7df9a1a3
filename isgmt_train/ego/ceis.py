"""CEIS: IS-guided meta training of the ego policy (Algorithm 1 of the paper, ego part).

Three naturalistic densities, as in the paper's data split (each defaults to
``config.natural``): ``p_train`` (``natural_train``) in the training weights,
``p_eval`` (``natural_eval``) in the CE searches that build the mixture, and ``p_test``
(``natural``) in every estimate that is reported.

0. ``p_0``: unless given, a short NEP pre-training (``config.pretrain_steps``, part of
   round 1's budget) gives an initial policy ``π_0``; a CE search for its failures from
   the mean of ``p_eval`` gives ``μ*_0`` and ``p_0 = N(μ*_0, σ²)`` (the paper's CEIS k = 1
   rows train on such a Gaussian). ``p_0`` is not part of any later mixture (Algorithm 1:
   ``p_k`` is built from ``μ*_1 … μ*_k``).

For ``k = 1 … K``:

1. train the ego on ``p_{k-1}`` with rewards weighted by ``p_train / p_{k-1}``; every
   ``p_k`` (``p_0`` too) carries a defensive ``α·p_train`` component, so every weight is
   ≤ 1/α. Each round has its own learning-rate schedule from ``config.learning_rate``;
2. CE search for ``π_k``'s failures from ``μ_{k-1}`` under ``p_eval`` → ``μ*_k`` and
   ``q_k``; its ``N_s`` final episodes, reweighted to ``p_test``, give the round's
   estimate;
3. learnability: every kept earlier proposal ``q_j`` (j < k, already trained on) is run
   with ``π_k``; a raw success rate below ``min_success`` is one unlearnable round, a
   higher one resets the count, and ``q_j`` leaves the mixture after ``drop_after``
   unlearnable rounds in a row. ``q_k`` has not been trained on yet and stays;
4. ``p_k`` = equal-weight mixture of the kept ``q_1 … q_k`` plus ``α·p_train``.

The output policy is ``π_K``; training warm-starts from ``π_{k-1}`` (round 1 from
``π_0``) by default. Every stage draws from a seed derived from ``(seed, k, purpose)``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from isgmt_data._atomic import write_bytes_atomic, write_text_atomic
from isgmt_data.errors import InputError
from isgmt_data.provenance import json_default, source_record
from isgmt_train.ego.config import EgoTrainConfig
from isgmt_train.ego.schemes import TrainingDistribution, summarize_log_weights
from isgmt_train.ego.train import TrainResult, check_savable, sidecar_fields, train_model
from isgmt_train.evaluation.cross_entropy import cross_entropy_search
from isgmt_train.evaluation.estimates import estimate
from isgmt_train.evaluation.evaluate import proposal_sigma
from isgmt_train.evaluation.policy_files import resolve_social, save_policy
from isgmt_train.evaluation.rollout import episode_runner, run_episodes
from isgmt_train.evaluation.seeds import subseed
from isgmt_train.sim.outcomes import SUCCESS

__all__ = ["natural_densities", "proposal_components", "train_ceis"]

# purposes of derived seeds
_TRAIN, _CE_DRAWS, _CE_WORLDS, _CHECK_DRAWS, _CHECK_WORLDS, _ESS = range(6)

Event = Callable[[str, int, int], None]


def natural_densities(config: EgoTrainConfig) -> dict[str, Any]:
    """The three naturalistic densities of a CEIS run and where each comes from.

    Parameters
    ----------
    config : EgoTrainConfig
        ``natural`` (test), ``natural_train``, ``natural_eval`` (None: ``natural``).

    Returns
    -------
    dict
        ``"train"``, ``"eval"``, ``"test"``: loaded densities; ``"specs"``: their
        sources; ``"shared"``: True when ``natural`` drives all three.
    """
    from isgmt_data.density import load_density

    specs = {"train": config.natural_train or config.natural,
             "eval": config.natural_eval or config.natural, "test": config.natural}
    loaded: dict[str, Any] = {}
    out: dict[str, Any] = {}
    for role, spec in specs.items():
        if spec not in loaded:  # one object per source, so "shared" needs no reweighting
            loaded[spec] = load_density(spec)
        out[role] = loaded[spec]
    out["specs"] = specs
    out["shared"] = config.natural_train is None and config.natural_eval is None
    return out


def _rate(r: Any) -> dict[str, Any]:
    return {"p": r.p, "se": r.se, "ci90": list(r.ci90), "ci95": list(r.ci95)}


def _summary(est: Any) -> dict[str, Any]:
    return {
        "success": est.success_complement.p,
        "success_direct": est.success.p,
        "collision": est.collision.p,
        "timeout": est.timeout.p,
        "collision_se": est.collision.se,
        "ess": est.ess,
        "n_episodes": est.n_episodes,
        "rates": {"SR": _rate(est.success_complement), "CR": _rate(est.collision),
                  "TR": _rate(est.timeout)},
    }


def _covered(p: Any, bounds: Any) -> float:
    """``P(β ∈ bounds)`` under ``p`` (1 without bounds or a cdf)."""
    if bounds is None or not hasattr(p, "cdf"):
        return 1.0
    c = np.asarray(p.cdf(np.asarray(bounds, np.float64)), np.float64)
    mass = float(c[1] - c[0])
    return mass if 0.0 < mass <= 1.0 else 1.0


def _test_estimate(ce: Any, nat: dict[str, Any]) -> Any:
    """The round's estimate under ``p_test``: the CE's final episodes, reweighted.

    ``ce.log_w = log p_eval − log q``; the same episodes weigh ``p_test/q`` as
    ``ce.log_w + log p_test − log p_eval`` (no new episodes are needed).
    """
    if nat["test"] is nat["eval"]:
        return ce.estimate
    b = ce.betas
    with np.errstate(divide="ignore"):
        lw = (ce.log_w + np.asarray(nat["test"].logpdf(b), np.float64)
              - np.asarray(nat["eval"].logpdf(b), np.float64))
    return estimate(ce.outcomes, lw, n_adaptation=ce.n_adaptation,
                    covered_mass=_covered(nat["test"], ce.bounds))


def _learned(model: Any, config: EgoTrainConfig, proposal: Any, k: int, j: int,
             social: Any) -> float:
    """Raw success rate of ``model`` on ``check_episodes`` episodes with β ~ ``proposal``."""
    betas = proposal.sample(config.check_episodes, random_state=subseed(config.seed, k, _CHECK_DRAWS, j))
    _, out = run_episodes(model, config.scenario, betas, subseed(config.seed, k, _CHECK_WORLDS, j),
                          social=social, sim_options=_sim_options(config),
                          deterministic=config.eval_deterministic)
    return float(np.mean(out == SUCCESS))


def _sim_options(config: EgoTrainConfig) -> dict[str, Any]:
    opts = dict(config.sim_options)
    opts.setdefault("time_limit", config.time_limit)
    return opts


def _start_means(mu: Any, family: str, components: int) -> Any:
    """The CE search's ``mu0`` from the previous round's means.

    A mixture search that dropped a component (its share of the elite fell to ~0) hands
    back fewer means than ``components``; it then starts again spread around their mean.
    """
    if family != "mixture" or not isinstance(mu, (tuple, list)):
        return mu
    if len(mu) == components:
        return tuple(mu)
    return float(np.mean(mu))


def _ce(model: Any, config: EgoTrainConfig, p_eval: Any, mu: Any, k: int, social: Any,
        family: str, components: int, sigma: float) -> Any:
    run = episode_runner(model, config.scenario, subseed(config.seed, k, _CE_WORLDS),
                         social=social, sim_options=_sim_options(config),
                         deterministic=config.eval_deterministic)
    return cross_entropy_search(run, p_eval, mu0=_start_means(mu, family, components),
                                n_per_iter=config.ce_episodes,
                                max_iter=config.ce_max_iter, n_final=config.ce_final_episodes,
                                sigma=sigma, alpha=config.defensive, family=family,
                                components=components, seed=subseed(config.seed, k, _CE_DRAWS))


def proposal_components(d: Any) -> list[dict[str, Any]]:
    """The Gaussians of a CE proposal with their mixture weights (one for the single Gaussian).

    Returns
    -------
    list of dict
        ``mu``, ``sigma`` (β units), ``lo``, ``hi`` (truncation, if any) and ``weight``.
    """
    from isgmt_train.ego.checkpoint import encode_density

    doc = encode_density(d)
    if doc["type"] != "mixture":
        return [{**{k: v for k, v in doc.items() if k != "type"}, "weight": 1.0}]
    return [{**{k: v for k, v in c.items() if k != "type"}, "weight": w}
            for c, w in zip(doc["components"], doc["weights"], strict=True)]


def _train_record(res: TrainResult, training: TrainingDistribution, config: EgoTrainConfig,
                  k: int) -> dict[str, Any]:
    return {
        "trained_on": training.describe(),
        "trained_on_ess_fraction": training.ess_fraction(seed=subseed(config.seed, k, _ESS)),
        "train_steps": res.steps,
        "train_wall_s": round(res.wall_s, 3),
        "train_wall_complete": res.wall_complete,
        "train_steps_per_s": res.steps_per_s,
        "train_outcomes": res.outcomes,
        "train_mean_return": res.mean_return if math.isfinite(res.mean_return) else None,
        "train_weights": summarize_log_weights(res.log_weights),
        "learning_rate_first_update": res.learning_rates[0] if res.learning_rates else None,
        "learning_rate_last_update": res.learning_rates[-1] if res.learning_rates else None,
    }


def _result_fields(res: TrainResult) -> dict[str, Any]:
    """What the final sidecar needs of the last training call (kept in checkpoints)."""
    return {"steps": res.steps, "wall_s": res.wall_s, "outcomes": res.outcomes,
            "mean_return": res.mean_return, "wall_complete": res.wall_complete}


def _result_from(fields: dict[str, Any]) -> TrainResult:
    return TrainResult(None, fields["steps"], fields["wall_s"], fields["outcomes"], fields["mean_return"],
                       wall_complete=fields.get("wall_complete", True))


def train_ceis(config: EgoTrainConfig, progress: Callable[[int, int], None] | None = None,
               *, p0: Any = None, on_event: Event | None = None,
               checkpoint_every: int | None = None, resume: bool = False,
               work_dir: str | Path | None = None, family: str = "gaussian",
               components: int = 2) -> Path:
    """Run Algorithm 1 for ``config.iterations`` rounds; save every ``π_k`` and the final one.

    Parameters
    ----------
    config : EgoTrainConfig
        ``timesteps`` per round (round 1 includes the NEP pre-training); ``iterations`` =
        K; ``natural``, ``natural_train``, ``natural_eval``; ``ce_*``, ``pretrain_timesteps``,
        ``min_success``, ``drop_after``, ``check_episodes``, ``defensive``, ``warm_start``.
    progress : callable ``(done_steps, total_steps) -> None``, optional
        Training progress over all rounds (``total_steps = K · timesteps``).
    p0 : Density or spec, optional
        ``p_0``, the first training distribution; skips the pre-training and its CE
        search. ``μ_0`` is then its mean. Default: the CE Gaussian of ``π_0``.
    on_event : callable ``(stage, k, K) -> None``, optional
        Called when a stage starts: ``"pretrain"`` and ``"ce"`` with k = 0, then
        ``"train"``, ``"ce"``, ``"check"`` for each round (a resumed run skips the
        stages it had finished).
    checkpoint_every : int, optional
        ``<out_dir>/checkpoint.pt`` is written after the pre-training's CE search, after
        every round, and with this, also every this many PPO rollouts within a training
        call (:mod:`isgmt_train.ego.checkpoint`). Part of the run's settings.
    resume : bool, default False
        Continue from ``<out_dir>/checkpoint.pt`` if there is one: a stop during a CE
        search or a check repeats that stage, a stop during training continues from the
        last chunk. The result equals that of an uninterrupted run.
    family : {"gaussian", "mixture"}, default "gaussian"
        Family of every CE search's proposal: the paper's single Gaussian of fixed σ, or
        a mixture of ``components`` such Gaussians fitted by likelihood-ratio-weighted EM
        (several failure modes in one round). ``ceis.json`` records each round's
        components with their weights (``proposal_components``).
    components : int, default 2
        Components of the mixture family (a component whose elite share falls to ~0 is
        dropped by the search).
    work_dir : path-like, optional
        Write the outputs and the checkpoint here instead of ``config.out_dir`` (the
        command line's staging folder, renamed onto ``out_dir`` when the run is done).

    Returns
    -------
    Path
        ``<out_dir>/ego.pt`` (``π_K``). Beside it: ``ego.json`` (sidecar with the CEIS
        history), ``ceis.json`` (the densities, ``p_0``, and per round: training
        distribution and its weights, learning rates, CE μ path, estimate under
        ``p_test``, learnability with reasons), ``ceis.png``, ``training.png`` and
        ``iter_<k>/ego.pt`` + ``.json`` for every round. The checkpoint stays (marked
        finished) until the caller removes it.

    Raises
    ------
    InputError
        ``resume`` with a checkpoint of other settings, or an unreadable one.
    """
    from isgmt_data.density import load_density
    from isgmt_train.ego.checkpoint import (
        Checkpoint,
        check_same_run,
        decode_density,
        encode_density,
        same_density,
    )
    from isgmt_train.ego.train import restore_model, run_settings

    check_savable(config)
    social = resolve_social(config.social, config.scenario)
    nat = natural_densities(config)
    p_train_nat, p_eval = nat["train"], nat["eval"]
    # σ of every CE Gaussian: "natural" is sd(p_eval), the density the searches run under
    sigma = proposal_sigma(config.ce_sigma, p_eval)
    out = Path(config.out_dir if work_dir is None else work_dir)
    K = config.iterations
    total = K * config.timesteps
    ck = Checkpoint(out)
    from isgmt_train.evaluation.cross_entropy import FAMILIES

    if family not in FAMILIES:
        raise InputError(f"family must be one of {', '.join(FAMILIES)}, got {family!r}")
    components = int(components) if family == "mixture" else 1
    if components < 1:
        raise InputError(f"components must be >= 1, got {components}")
    settings = run_settings(config, checkpoint_every=checkpoint_every,
                            p0=None if p0 is None else str(getattr(p0, "spec", p0)),
                            family=family, components=components)
    # the run's state between stages: what a checkpoint holds besides the model
    st: dict[str, Any] = {"settings": settings, "done": False, "pretrain": None, "rounds": [],
                          "proposals": [], "keep": [], "strikes": [], "curve": [], "steps_done": 0,
                          "elapsed_s": 0.0, "last_train": None, "partial": None}
    model = None
    blob: dict[str, Any] | None = None
    if resume and ck.exists():
        blob = ck.load()
        check_same_run(blob["state"]["settings"], settings, out)
        st = blob["state"]
        if st["done"]:
            return out / "ego.pt"
    t_start = time.perf_counter() - st["elapsed_s"]

    def save(m: Any, partial: dict[str, Any] | None = None) -> None:
        st["partial"] = partial
        st["elapsed_s"] = time.perf_counter() - t_start
        ck.save(m, st)

    def prog_from(base: int) -> Callable[[int, int], None]:
        def prog(done: int, _tot: int) -> None:
            if progress is not None:
                progress(base + done, total)
        return prog

    def add_curve(res: TrainResult, k: int, base: int) -> None:
        st["curve"].extend({**pt, "steps": base + pt["steps"], "k": k} for pt in res.curve)

    def train_phase(phase: int, training: TrainingDistribution, steps: int, warm: Any) -> TrainResult:
        """One training call; continues a chunk of it if the checkpoint stopped inside it."""
        part = st["partial"] if st["partial"] and st["partial"]["phase"] == phase else None
        if part is not None:
            warm = restore_model(config, training, social, subseed(config.seed, phase, _TRAIN), blob)

        def on_chunk(m: Any, resume_state: dict[str, Any]) -> None:
            save(m, {"phase": phase, "progress": resume_state})

        return train_model(config, training, seed=subseed(config.seed, phase, _TRAIN), model=warm,
                           progress=prog_from(st["steps_done"]), social=social, timesteps=steps,
                           chunk_rollouts=checkpoint_every, resume=None if part is None else part["progress"],
                           on_chunk=on_chunk if checkpoint_every else None)

    if blob is not None and "policy" in blob and st["partial"] is None:
        # a checkpoint between stages: the model as the last finished stage left it
        model = restore_model(config, TrainingDistribution.nep(p_train_nat), social, config.seed, blob)

    if p0 is None:
        if st["pretrain"] is None:
            if on_event is not None:
                on_event("pretrain", 0, K)
            pre = min(config.pretrain_steps, config.timesteps)
            nep = TrainingDistribution.nep(p_train_nat)
            res0 = train_phase(0, nep, pre, None)
            model = res0.model
            add_curve(res0, 0, 0)
            st["steps_done"] += res0.steps
            if on_event is not None:
                on_event("ce", 0, K)
            ce0 = _ce(model, config, p_eval, float(p_eval.mean()), 0, social, family, components, sigma)
            st["pretrain"] = {
                "start": encode_density(ce0.fitted), "mu": ce0.mu,
                "doc": {"source": "CE search against a NEP pre-training (pi_0), under p_eval",
                        "spec": str(getattr(ce0.fitted, "spec", ce0.fitted)), "mu_star_0": ce0.mu,
                        "proposal_components": proposal_components(ce0.fitted),
                        "pretrain_steps": res0.steps, "pretrain": _train_record(res0, nep, config, 0),
                        "ce": ce0.to_dict(), "estimate": _summary(_test_estimate(ce0, nat)),
                        "in_later_mixtures": False}}
            save(model)
        start = decode_density(st["pretrain"]["start"])
        mu0: Any = st["pretrain"]["mu"]
        p0_doc: dict[str, Any] = st["pretrain"]["doc"]
    else:
        start = load_density(p0)
        mu0 = float(start.mean())
        p0_doc = {"source": "given (--p0)", "spec": str(getattr(start, "spec", p0)),
                  "pretrain_steps": 0, "in_later_mixtures": False}

    def mixture() -> TrainingDistribution:
        """p_k from the finished rounds (p_0 before any)."""
        if not st["proposals"]:
            return TrainingDistribution.ceis(p_train_nat, [start], defensive=config.defensive,
                                             sigma=sigma)
        return TrainingDistribution.ceis(p_train_nat, [decode_density(q) for q in st["proposals"]],
                                         learnable=list(st["keep"]), defensive=config.defensive,
                                         sigma=sigma)

    for k in range(len(st["rounds"]) + 1, K + 1):
        training = mixture()
        mu = st["rounds"][-1]["mu_star"] if st["rounds"] else mu0
        if isinstance(mu, list):
            mu = tuple(mu)  # a mixture's means, as the CE search returns them
        proposals = [decode_density(q) for q in st["proposals"]]
        keep, strikes = list(st["keep"]), list(st["strikes"])
        if on_event is not None:
            on_event("train", k, K)
        # round 1 continues π_0: the rest of its budget (from scratch: a whole round)
        steps_k = (max(config.timesteps - st["steps_done"], 1) if k == 1 and config.warm_start
                   else config.timesteps)
        base = st["steps_done"]
        res = train_phase(k, training, steps_k, model if config.warm_start else None)
        model = res.model
        add_curve(res, k, base)
        steps_after = base + res.steps

        if on_event is not None:
            on_event("ce", k, K)
        ce = _ce(model, config, p_eval, mu, k, social, family, components, sigma)
        mu = ce.mu
        fitted = same_density(ce.fitted)  # what a resumed run would hold

        if on_event is not None:
            on_event("check", k, K)
        # proposals already in p_{k-1} were trained on: did the ego learn them?
        success_rates: list[float | None] = []
        checks: list[dict[str, Any]] = []
        for j, q in enumerate(proposals):
            if not keep[j]:
                success_rates.append(None)
                continue
            sr = _learned(model, config, q, k, j, social)
            success_rates.append(sr)
            strikes[j] = strikes[j] + 1 if sr < config.min_success else 0
            if strikes[j] >= config.drop_after:
                keep[j] = False
                reason = (f"raw success {sr:.3f} < min_success {config.min_success:g} in "
                          f"{strikes[j]} rounds in a row (drop_after {config.drop_after})")
            elif strikes[j]:
                reason = (f"raw success {sr:.3f} < min_success {config.min_success:g}: "
                          f"unlearnable round {strikes[j]} of {config.drop_after}, kept")
            else:
                reason = f"raw success {sr:.3f} >= min_success {config.min_success:g}: learnable"
            checks.append({"proposal": j + 1, "spec": str(getattr(q, "spec", q)),
                           "raw_success": sr, "unlearnable_rounds": strikes[j],
                           "kept": keep[j], "reason": reason})
        proposals.append(fitted)  # the training mixture adds its own defensive part
        keep.append(True)
        strikes.append(0)
        success_rates.append(float(np.mean(ce.outcomes == SUCCESS)))

        record = {"k": k, **_train_record(res, training, config, k), "ce": ce.to_dict(),
                  "mu_star": mu, "proposal": str(getattr(fitted, "spec", fitted)),
                  "proposal_components": proposal_components(fitted),
                  "estimate": _summary(_test_estimate(ce, nat)),
                  "proposal_raw_success": success_rates, "learnable": list(keep),
                  "learnability": checks}
        if not nat["shared"]:
            record["estimate_eval"] = _summary(ce.estimate)
        nxt = TrainingDistribution.ceis(p_train_nat, proposals, learnable=keep,
                                        defensive=config.defensive, sigma=sigma)
        record["next_training_distribution"] = nxt.describe()
        # JSON now, so that an uninterrupted run holds what a resumed one reads back
        record = json.loads(json.dumps(record, default=json_default))
        sidecar = sidecar_fields(config, record_training(record), res, steps_total=steps_after,
                                 ceis_iteration=k)
        save_policy(model, out / f"iter_{k}" / "ego.pt", sidecar)
        st["rounds"].append(record)
        st["proposals"].append(encode_density(fitted))
        st["keep"], st["strikes"] = keep, strikes
        st["steps_done"] = steps_after
        st["last_train"] = _result_fields(res)
        save(model)

    history = st["rounds"]
    proposals = [decode_density(q) for q in st["proposals"]]
    res_last = _result_from(st["last_train"])
    wall = time.perf_counter() - t_start
    final_side = sidecar_fields(config, record_training(history[-1]), res_last, steps_total=st["steps_done"],
                                ceis_iterations=K, ceis_history=[_brief(h) for h in history])
    final_side["wall_time_s"] = round(wall, 3)
    path = save_policy(model, out / "ego.pt", final_side)
    doc = {"config": config.to_dict(), "ce_family": {"family": family, "components": components},
           "ce_sigma": {"setting": config.ce_sigma, "value": sigma,
                        "source": "sd of p_eval (the CE searches' density)"
                        if config.ce_sigma == "natural" else "given"},
           "p0": p0_doc,
           "densities": {**nat["specs"], "shared": nat["shared"],
                         "note": ("--natural drives the training weights, the CE searches and the "
                                  "estimates (no --natural-train / --natural-eval given)")
                         if nat["shared"] else
                         "training weights: train; CE searches: eval; every estimate: test"},
           "natural": config.natural, "natural_source": source_record(config.natural),
           "steps_total": st["steps_done"], "wall_time_s": round(wall, 3),
           "iterations": history}
    from isgmt_train.ego.plots import ceis_figure, training_figure

    drawn = [("p_0", start)] + [(f"q_{k}", q) for k, q in enumerate(proposals, start=1)]
    write_bytes_atomic(out / "ceis.png", ceis_figure(doc, nat["test"], drawn))
    write_bytes_atomic(out / "training.png", training_figure(st["curve"], title=f"CEIS {config.scenario}"))
    write_text_atomic(out / "ceis.json", json.dumps(doc, indent=2, default=json_default,
                                                    allow_nan=False) + "\n")
    st["done"] = True
    save(model)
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
            "estimate": {k: v for k, v in h["estimate"].items() if k != "rates"},
            "learnable": h["learnable"]}
