"""CE-IS evaluation of an ego policy: the CE search over β, then the final IS estimate.

:func:`evaluate_policy` runs the SPEC §4 procedure on a saved policy ``.zip`` (scenario,
social policy and simulator options from its sidecar) or on any policy callable
``obs (n, obs_dim) -> actions (n,)``, and returns the report dict and the
:class:`~isgmt_train.evaluation.cross_entropy.CEResult`;
:func:`~isgmt_train.evaluation.report.write_report` turns them into files.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from typing import Any

from isgmt_data._validate import check_int
from isgmt_data.errors import InputError
from isgmt_data.provenance import package_version
from isgmt_train.evaluation.cross_entropy import CEResult, cross_entropy_search
from isgmt_train.evaluation.policy_files import DEFAULT_SOCIAL, load_policy, resolve_social
from isgmt_train.evaluation.rollout import FAILURE_LEVEL, episode_runner, policy_actor
from isgmt_train.evaluation.seeds import subseed
from isgmt_train.sim.config import normalise_scenario
from isgmt_train.sim.vector_env import social_sim_options

__all__ = ["check_budget", "evaluate_policy", "proposal_sigma"]

# purposes of the seeds derived from the run seed
_CE_DRAWS, _WORLDS = 0, 1

#: Sidecar fields of the evaluated policy that the report repeats.
_POLICY_FIELDS = ("scheme", "scenario", "natural", "social", "seed", "steps",
                  "training_distribution", "package_version", "content_sha256", "scripted")


def check_budget(episodes: int, ce_episodes: int, max_iter: int,
                 names: tuple[str, str, str] = ("episodes", "ce_episodes", "max_iter")) -> None:
    """Refuse episode budgets the CE search cannot run, before anything is loaded.

    Parameters
    ----------
    episodes : int
        Episodes from the final proposal, ≥ 2.
    ce_episodes : int
        Episodes per CE iteration, ≥ 2.
    max_iter : int
        CE iterations, ≥ 0.
    names : (str, str, str)
        How the three are named in the message (the CLI passes its option names).

    Raises
    ------
    InputError
        A budget is not an integer or below its minimum.
    """
    for name, value, minimum in zip(names, (episodes, ce_episodes, max_iter), (2, 2, 0),
                                    strict=True):
        check_int(name, value, minimum)


def _scripted(name: str, scenario: str | None, social: Any,
              sim_options: dict[str, Any] | None) -> tuple[Any, dict[str, Any]]:
    """A scripted reference ego and the sidecar-like record of it (no file)."""
    from isgmt_train.sim.config import SimConfig
    from isgmt_train.sim.scripted_ego import scripted_ego

    scenario = normalise_scenario(scenario or "t-intersection")
    # the dynamics a learned social policy was trained in, unless given (as the rollout does)
    opts = {**social_sim_options(resolve_social(social, scenario)), **(sim_options or {})}
    cfg = SimConfig.from_kwargs(scenario=scenario, **{k: v for k, v in opts.items() if k != "beta"})
    return scripted_ego(name, cfg), {"scheme": name, "scripted": True, "scenario": scenario,
                                     "social": DEFAULT_SOCIAL if social is None else social,
                                     "sim_options": opts}


def _policy_and_sidecar(ego: Any, scenario: str | None, social: Any,
                        sim_options: dict[str, Any] | None) -> tuple[Any, dict[str, Any]]:
    """The policy and what the run needs to know of it (a file's sidecar, or the arguments)."""
    from isgmt_train.sim.scripted_ego import SCRIPTED_EGOS

    if isinstance(ego, str) and ego in SCRIPTED_EGOS:
        return _scripted(ego, scenario, social, sim_options)
    if isinstance(ego, (str, os.PathLike)):
        given = [n for n, v in (("scenario", scenario), ("social", social),
                                ("sim_options", sim_options)) if v is not None]
        if given:
            raise InputError(f"{', '.join(given)}: a policy file brings its own, in its sidecar; "
                             "pass them only with a policy object")
        return load_policy(ego)
    policy_actor(ego)  # refuses what is neither an SB3 model nor a callable
    if scenario is None:
        raise InputError("scenario is needed with a policy object (a policy file has it in its sidecar)")
    return ego, {"scenario": normalise_scenario(scenario),
                 "social": DEFAULT_SOCIAL if social is None else social,
                 "sim_options": dict(sim_options or {})}


def proposal_sigma(sigma: float | str, p_nat: Any) -> float:
    """The CE proposal's σ [β units]: a positive number as given, or ``"natural"`` = sd(p_nat).

    Raises
    ------
    InputError
        Neither a positive finite number nor ``"natural"``.
    """
    if isinstance(sigma, str):
        text = sigma.strip().lower()
        if text == "natural":
            return float(p_nat.std())
        try:
            sigma = float(text)
        except ValueError:
            raise InputError(f"--sigma must be a positive number or 'natural', got {sigma!r}") from None
    if not (isinstance(sigma, (int, float)) and math.isfinite(sigma) and sigma > 0):
        raise InputError(f"--sigma must be a positive number or 'natural', got {sigma!r}")
    return float(sigma)


def evaluate_policy(
    ego: str | os.PathLike[str] | Any,
    natural: str,
    episodes: int = 5000,
    ce_episodes: int = 1000,
    seed: int = 0,
    *,
    scenario: str | None = None,
    social: str | None = None,
    sim_options: dict[str, Any] | None = None,
    mu0: float | None = None,
    sigma: float | str = 0.5,
    rho: float = 0.1,
    max_iter: int = 10,
    family: str = "gaussian",
    components: int = 2,
    alpha: float = 0.1,
    event: str = "failure",
    rule: str = "multilevel",
    tol: float = 0.01,
    deterministic: bool = False,
    collision_measure: str = "ttc",
    on_episodes: Callable[[int], None] | None = None,
    on_iteration: Callable[[int, float, float], None] | None = None,
) -> tuple[dict[str, Any], CEResult]:
    """Cross-entropy search for the ego's failures, then the IS estimate (SPEC §4).

    Parameters
    ----------
    ego : path, name, SB3 model or callable
        A policy ``ego.pt`` (or a folder with ``ego.pt``) with its JSON sidecar; the name
        of a scripted reference ego (``"scripted-careful"``, ``"always-fast"``, see
        :mod:`isgmt_train.sim.scripted_ego`; ``scenario`` defaults to the T-intersection);
        or a policy object: an SB3 model or a callable ``obs (n, obs_dim) -> actions (n,)``.
    natural : str
        ``p_nat``: a ``kde.pkl`` path or a spec such as ``normal:1.5,0.5`` (β units).
    episodes : int, default 5000
        ``N_s``, episodes from the final proposal (≥ 2).
    ce_episodes : int, default 1000
        Episodes per CE iteration (≥ 2).
    seed : int, default 0
        Seeds the β draws and the simulator worlds: same seed, same estimate.
    scenario : {"t-intersection", "roundabout"}, optional
        Only with a policy object (required) or a scripted ego.
    social : "default", "scripted" or path, optional
        Only with a policy object or a scripted ego (default ``"default"``: the meta-policy
        shipped for the scenario).
    sim_options : dict, optional
        Only with a policy object or a scripted ego: extra :class:`~isgmt_train.sim.config.SimConfig`
        fields (e.g. ``{"time_limit": 8.0}``, seconds).
    mu0 : float, optional
        Initial proposal mean (β units); default the mean of ``p_nat``.
    sigma : float or "natural", default 0.5
        Fixed standard deviation of the Gaussian proposal components (β units; the
        paper's 0.5), or ``"natural"``: the standard deviation of ``p_nat``. The paper's
        σ = 0.5 is the spread of its synthetic p_nat = N(1.5, 0.5²); under another p_nat
        the same relative width is sd(p_nat), and half of it under-covers smooth failure
        curves (``docs/evaluation.md``).
    rho, max_iter, family, components, alpha, event, rule, tol
        As in :func:`~isgmt_train.evaluation.cross_entropy.cross_entropy_search`; the
        criticality is :func:`~isgmt_train.evaluation.rollout.criticality` for ``event``.
    deterministic : bool, default False
        A trained ego's actions: sampled from its policy with seeded per-episode streams
        (False), or its most likely action (True, the authors' evaluation). Scripted egos
        are deterministic either way. See :func:`~isgmt_train.evaluation.rollout.policy_actor`.
    collision_measure : {"ttc", "conflict-ttc"}, default "ttc"
        The collision closeness of the criticality score
        (:func:`~isgmt_train.evaluation.rollout.criticality`; ``docs/evaluation.md`` compares them).
    on_episodes : callable ``(n) -> None``, optional
        Called after each batch of ``n`` episodes.
    on_iteration : callable ``(k, mu, threshold) -> None``, optional

    Returns
    -------
    (report, ce) : (dict, CEResult)
        ``report`` is JSON-able: the estimate (every SPEC §4 field), the CE search, the
        policy sidecar, timings [s].

    Raises
    ------
    InputError
        A budget below its minimum, a negative seed, a bad density spec, a policy that is
        not one, scenario/social/sim_options given with a policy file (or no scenario
        with a policy object).
    MissingInputError
        The policy file, its sidecar or the density file does not exist.
    """
    from isgmt_data.density import load_density

    check_budget(episodes, ce_episodes, max_iter)
    check_int("seed", seed, 0)
    p_nat = load_density(natural)
    sigma = proposal_sigma(sigma, p_nat)
    model, meta = _policy_and_sidecar(ego, scenario, social, sim_options)
    if hasattr(model, "predict"):
        import torch

        # one intra-op thread: torch's spinning workers slow the small batched MLP ~5x here
        torch.set_num_threads(1)
    scenario = meta["scenario"]
    social_model = resolve_social(meta.get("social", "scripted"), scenario)
    # the worlds' options: the policy's, over those a learned social policy brings (recorded)
    sim_opts = {**social_sim_options(social_model), **(meta.get("sim_options") or {})}
    run = episode_runner(model, scenario, subseed(seed, _WORLDS), event=event,
                         social=social_model, sim_options=sim_opts,
                         on_batch=on_episodes, deterministic=deterministic,
                         collision_measure=collision_measure)
    start = float(p_nat.mean()) if mu0 is None else float(mu0)
    t0 = time.perf_counter()
    ce = cross_entropy_search(run, p_nat, mu0=start, sigma=sigma, rho=rho, n_per_iter=ce_episodes,
                              max_iter=max_iter, n_final=episodes, family=family,
                              components=components, alpha=alpha, event=event, rule=rule,
                              tol=tol, failure_level=FAILURE_LEVEL, seed=subseed(seed, _CE_DRAWS),
                              on_iteration=on_iteration)
    wall = time.perf_counter() - t0
    est = ce.estimate
    n_all = est.n_episodes_total
    report = {
        "kind": "isgmt CE-IS evaluation",
        "package_version": package_version(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "ego": str(ego) if isinstance(ego, (str, os.PathLike)) else _object_name(ego),
        # "file", "scripted" (a reference ego of sim/scripted_ego.py) or "object"
        "ego_kind": ("scripted" if meta.get("scripted") else
                     "file" if isinstance(ego, (str, os.PathLike)) else "object"),
        "policy": {k: meta.get(k) for k in _POLICY_FIELDS},
        "scenario": scenario,
        "sim_options": sim_opts,
        "natural": natural,
        "p_nat": str(getattr(p_nat, "spec", type(p_nat).__name__)),
        "seed": int(seed),
        "settings": {"episodes": episodes, "ce_episodes": ce_episodes, "mu0": start,
                     "ego_actions": ("scripted" if meta.get("scripted") else
                                     "callable" if not hasattr(model, "predict") else
                                     "deterministic" if deterministic else "sampled"),
                     "collision_measure": collision_measure,
                     **ce.settings},
        "rates": {
            "success_complement": est.success_complement.p, "collision": est.collision.p,
            "timeout": est.timeout.p, "success_direct": est.success.p,
            "note": "SR = success_complement, the complement estimate, covered p_nat mass - CR - TR: unbiased, and "
                    "precise under a failure-seeking proposal, which samples successes where "
                    "their weights are large. SR_direct = mean(w*1[success]) is unbiased too; "
                    "the two differ by sampling error (the direct one's is the larger).",
        },
        "ce_stop": ce.describe_stop(),
        "warnings": est.warnings(),
        "estimate": est.to_dict(),
        "ce": ce.to_dict(),
        "wall_time_s": round(wall, 3),
        "episodes_per_s": n_all / wall if wall > 0 else None,
    }
    return report, ce


def _object_name(policy: Any) -> str:
    """How a policy object is named in the report (it has no file)."""
    return f"<{getattr(policy, '__qualname__', type(policy).__qualname__)}>"
