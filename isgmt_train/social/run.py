"""One ``isgmt-train social`` run: guides, meta-policy, the must-show measurements, the files.

Writes ``DIR/social.pt`` + ``social.json`` (the meta-policy: what the simulator loads
with ``--social DIR/social.pt``) and ``DIR/guides.pt`` + ``guides.json`` (the nine
guides, kind ``"social-guides"``, for inspection). ``social.json`` holds the scenario,
B̄, d, c, steps, seed, package version, the initialisation (``init``: random, or
``imitation`` with its expert), training cost, the behaviour table, the guide
reproduction KLs and the interpolation check.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.learned_social import LearnedSocial
from isgmt_train.sim.multiagent import MultiAgentSocialEnv
from isgmt_train.social.behaviour import behaviour_row, behaviour_table
from isgmt_train.social.checkpoint import SocialCheckpoint, check_same_run
from isgmt_train.social.guides import BETA_BARS, DiscreteBetas, GuidePolicies
from isgmt_train.social.imitation import EGO_RULE_DEFAULTS
from isgmt_train.social.meta import MetaPolicy
from isgmt_train.social.ppo import PPOConfig
from isgmt_train.social.train import SocialTrainConfig, make_ego, train_guides, train_meta

__all__ = ["AUTHORS_ENV_STEPS_PER_S", "as_learned", "evaluate_social", "guide_kl_table", "guide_reproduction",
           "interpolation", "json_safe", "load_trained", "reevaluate", "train_social", "visited_states"]

#: The paper's reported training throughput (env steps/s, 12 processes + a GPU).
AUTHORS_ENV_STEPS_PER_S = (200.0, 245.0)


def as_learned(meta: MetaPolicy, deterministic: bool = False, meta_info: dict | None = None) -> LearnedSocial:
    """The meta-policy's actor as the simulator's :class:`LearnedSocial` (no file in between)."""
    layers = [(lin.weight.detach().numpy(), lin.bias.detach().numpy()) for lin in meta.actor.layers]
    return LearnedSocial(layers, meta.actor.spec(), deterministic=deterministic, meta=meta_info)


def visited_states(meta: MetaPolicy, scenario: str, beta: Any, seed: int, ego: str = "mix",
                   sim_options: dict[str, Any] | None = None, n_worlds: int = 128,
                   n_steps: int = 64) -> np.ndarray:
    """Agent observations of the present social vehicles while ``meta`` drives (sampled actions).

    Parameters
    ----------
    meta : MetaPolicy
    scenario : str
    beta : sampler or spec
        β per vehicle (``SimConfig.beta``), e.g. :class:`DiscreteBetas` or ``"uniform:-1,3"``.
    seed : int
        Seed of the worlds.
    ego : str
        The ego of the worlds (:func:`~isgmt_train.social.train.make_ego`).
    sim_options : dict, optional
        Further ``SimConfig`` keywords.
    n_worlds, n_steps : int
        Worlds stepped together and policy steps (0.1 s each).

    Returns
    -------
    ndarray of shape (n, AGENT_OBS_DIM), float32
    """
    config = SimConfig.from_kwargs(scenario=scenario, beta=beta, beta_mode="vehicle", **(sim_options or {}))
    env = MultiAgentSocialEnv(config, n_worlds, seed=seed, ego_policy=make_ego(ego, config, n_worlds))
    pol = as_learned(meta, deterministic=False)
    obs, present = env.reset()
    states = []
    for _ in range(n_steps):
        states.append(obs[present])
        obs, *_ = env.step(pol.decide(env.state))
        present = env.state.valid[:, 1:]
    return np.concatenate(states).astype(np.float32, copy=False)


def guide_kl_table(guides: GuidePolicies, x: torch.Tensor,
                   log_probs_at: Callable[[torch.Tensor, int], torch.Tensor]) -> list[dict[str, float]]:
    """Per β̄_k: mean KL(π*_β̄k ‖ q_k) over the states ``x`` and the neighbouring guides' mean KL.

    ``log_probs_at(x_k, k)`` gives log q_k(·|s) of shape (n, n_actions) at the states with
    β set to β̄_k (the meta-policy's, or any candidate's, e.g. eq. 3's minimiser in
    ``benchmarks/social_meta_capacity.py``). ``kl_neighbours`` = mean over j = k ± 1 of
    KL(π*_β̄k ‖ π*_β̄j), both at their own β̄.
    """
    out = []
    with torch.no_grad():
        logg = [guides.log_probs_at(x, k) for k in range(len(BETA_BARS))]
        for k, b in enumerate(BETA_BARS):
            xk = x.clone()
            xk[:, 1] = float(b)
            logq = log_probs_at(xk, k)
            pk = logg[k].exp()
            kl = float((pk * (logg[k] - logq)).sum(-1).mean())
            nb = [float((pk * (logg[k] - logg[j])).sum(-1).mean()) for j in (k - 1, k + 1)
                  if 0 <= j < len(BETA_BARS)]
            out.append({"beta_bar": float(b), "kl_meta": kl, "kl_neighbours": float(np.mean(nb)),
                        "states": int(len(x))})
    return out


def guide_reproduction(guides: GuidePolicies, meta: MetaPolicy, cfg: SocialTrainConfig,
                       n_worlds: int = 128, n_steps: int = 64, seed: int = 12345) -> list[dict[str, float]]:
    """Mean KL of the meta-policy to each guide over visited states, against the neighbours' KL.

    States are visited by the meta-policy (sampled actions) with β per vehicle uniform on
    B̄; at each state the vehicle's β is replaced by β̄_k. Per k: ``kl_meta`` = mean
    KL(π*_β̄k ‖ π(·|s, β̄_k)); ``kl_neighbours`` = mean over the adjacent guides j = k ± 1 of
    KL(π*_β̄k(·|s) ‖ π*_β̄j(·|s)) (both at their own β̄).
    """
    x = torch.from_numpy(visited_states(meta, cfg.scenario, DiscreteBetas(BETA_BARS), seed, cfg.ego,
                                        cfg.sim_options, n_worlds, n_steps))
    return guide_kl_table(guides, x, lambda xk, k: torch.log_softmax(meta.policy(xk), -1))


def interpolation(policy: LearnedSocial, scenario: str, n_episodes: int, seed: int,
                  sim_options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Behaviour at β = 0, 0.25, 0.5 against the always-fast ego; ``between`` per column."""
    rows = {b: behaviour_row(policy, scenario, b, "always-fast", n_episodes, seed, sim_options)
            for b in (0.0, 0.25, 0.5)}
    between = {}
    for col in ("social_mean_speed", "yield_rate", "ego_collision_rate"):
        lo, mid, hi = rows[0.0][col], rows[0.25][col], rows[0.5][col]
        between[col] = bool(min(lo, hi) <= mid <= max(lo, hi))
    return {"rows": [rows[b] for b in (0.0, 0.25, 0.5)], "between": between}


def json_safe(obj: Any) -> Any:
    """``obj`` with NaN / inf floats as None (JSON has no NaN: a rate with no events)."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    return obj


def evaluate_social(meta: MetaPolicy, guides: GuidePolicies, cfg: SocialTrainConfig,
                    n_episodes: int = 500) -> dict[str, Any]:
    """The must-show measurements of a trained meta-policy (the sidecar's entries).

    The behaviour table and the interpolation check run the policy with *sampled*
    actions (``deterministic=False``, from the world streams: seeded and reproducible):
    π(a | s, β) is a distribution and its β-dependence lives in the probabilities; the
    argmax of a briefly trained policy can be the same action at every β in most states
    (docs/social.md shows the deterministic table of the same policy).
    """
    sampled = as_learned(meta, deterministic=False)
    table = behaviour_table(sampled, cfg.scenario, BETA_BARS, n_episodes=n_episodes, seed=cfg.seed + 7,
                            sim_options=cfg.sim_options or None)
    table["actions"] = "sampled"
    return {"behaviour_table": table, "guide_reproduction": guide_reproduction(guides, meta, cfg),
            "interpolation": interpolation(sampled, cfg.scenario, n_episodes, cfg.seed + 7, cfg.sim_options or None)}


def load_trained(social_pt: str | Path) -> tuple[MetaPolicy, GuidePolicies, dict[str, Any]]:
    """The meta-policy of a saved run (``social.pt``), its guides (the ``guides_file`` beside it) and its sidecar.

    Each network gets the widths its own file records (the meta-policy may be wider than
    its guides, ``SocialTrainConfig.meta_hidden``) and the recorded ``sample_block_steps``.
    """
    from isgmt_train.weights import load_weights

    social_pt = Path(social_pt)
    sd, side = load_weights(social_pt, kind="social")
    gsd, gside = load_weights(social_pt.parent / side["guides_file"], kind="social-guides")
    meta, guides = MetaPolicy(tuple(side["network"]["hidden"])), GuidePolicies(tuple(gside["network"]["hidden"]))
    meta.actor.load_state_dict(sd)
    guides.actor.load_state_dict(gsd)
    block = int(side["network"].get("sample_block_steps", 1))
    meta.actor.sample_block_steps = guides.actor.sample_block_steps = block
    return meta, guides, side


def reevaluate(social_pt: str | Path, n_episodes: int = 500) -> Path:
    """Recompute :func:`evaluate_social` for a saved run (``social.pt`` beside ``guides.pt``) and rewrite its sidecar.

    The weights and hence the content hash are unchanged.
    """
    from isgmt_train.weights import save_weights

    torch.set_num_threads(1)
    social_pt = Path(social_pt)
    meta, guides, side = load_trained(social_pt)
    block = meta.actor.sample_block_steps
    cfg = SocialTrainConfig(scenario=side["scenario"], timesteps=side["steps"], seed=side["seed"], c=side["c"],
                            d=side["d"], hidden=tuple(guides.actor.hidden), meta_hidden=tuple(meta.actor.hidden),
                            ego=side["ego"], ppo=PPOConfig(sample_block=block),
                            sim_options=dict(side.get("sim_options") or {}))
    sd = meta.actor.state_dict()
    t1 = time.perf_counter()
    keep = {k: v for k, v in side.items() if k not in ("format", "schema", "kind", "weights_sha256",
                                                       "content_sha256")}
    keep.update(evaluate_social(meta, guides, cfg, n_episodes))
    keep["evaluation_wall_s"] = time.perf_counter() - t1
    return save_weights(social_pt, sd, json_safe(keep), kind="social")


def _run_settings(cfg: SocialTrainConfig, n_episodes: int) -> dict[str, Any]:
    """The settings a checkpoint must agree with to be resumed (JSON-able)."""
    return json.loads(json.dumps({**asdict(cfg), "hidden": list(cfg.hidden), "n_episodes": int(n_episodes)}))


def _checkpoint_writer(ckpt: SocialCheckpoint, every: int | None, phase: str, settings: dict,
                       tensors: dict, state: dict):
    """The ``checkpoint`` callback of one training phase: a checkpoint every ``every`` rollouts."""

    def write(snapshot, n_rollouts: int, finished: bool) -> None:
        if not every or finished or n_rollouts % every:
            return  # a phase's end is checkpointed by train_social, with its cost
        s = snapshot()
        clone = {"clone": s["clone"]} if "clone" in s else {}  # the frozen clone of the clone KL
        ckpt.save({"model": s["model"], "optimizer": s["optimizer"], "generator": s["generator"],
                   "torch_rng": s["torch_rng"], **clone, **tensors}, s["world"],
                  {"settings": settings, "phase": phase, "history": s["history"], "counters": s["counters"],
                   **state})

    return write


def _phase_saved(saved: dict | None, phase: str) -> dict | None:
    """The mid-phase snapshot of a checkpoint, if it stopped inside ``phase``."""
    if saved is None or saved["state"]["phase"] != phase or "model" not in saved:
        return None
    st = saved["state"]
    return {k: saved[k] for k in ("model", "optimizer", "generator", "torch_rng", "world", "clone") if k in saved} | {
        "history": st["history"], "counters": st["counters"]}


def train_social(cfg: SocialTrainConfig, out_dir: str | Path, progress=None, on_stage=None,
                 n_episodes: int = 500, *, checkpoint_every: int | None = None, resume: bool = False) -> Path:
    """Train guides and meta-policy, measure them, write the policy files; returns ``social.pt``.

    Parameters
    ----------
    cfg : SocialTrainConfig
    out_dir : path-like
        Where the files (and the checkpoint) are written; the CLI passes its ``OUT.partial``.
    progress : callable, optional
        ``(done, total)`` in world steps of training.
    on_stage : callable, optional
        ``(name)`` when a stage starts ("guides", "meta", "behaviour table").
    n_episodes : int
        Episodes per row of the behaviour table.
    checkpoint_every : int, optional
        Write ``out_dir/checkpoint.pt`` every this many PPO rollouts (None or 0: only at
        the end of each phase). The checkpoints only read the run: the files are the
        same with or without them.
    resume : bool
        Continue from ``out_dir/checkpoint.pt`` if there is one (the settings must be the
        same), to the files an uninterrupted run writes (the sidecars' wall times aside).

    Raises
    ------
    InputError
        ``resume`` with a checkpoint of other settings, or an unreadable one.
    """
    import isgmt_train
    from isgmt_train.weights import save_weights

    torch.set_num_threads(1)  # small matmuls: torch's spinning threads cost more than they give
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ckpt = SocialCheckpoint(out_dir)
    settings = _run_settings(cfg, n_episodes)
    saved = ckpt.load() if resume and ckpt.exists() else None
    if saved is not None:
        check_same_run(saved["state"]["settings"], settings, out_dir, what="social run")
    phase = saved["state"]["phase"] if saved is not None else "guides"
    g_steps, m_steps = cfg.phase_steps()
    stage = on_stage or (lambda name: None)
    hidden = tuple(cfg.hidden)
    n_act = len(SimConfig.from_kwargs(scenario=cfg.scenario).social_speeds)
    if phase == "guides":
        stage("guides")
        guides, g_hist, g_cost = train_guides(
            cfg, g_steps, progress, 0, cfg.timesteps, saved=_phase_saved(saved, "guides"),
            checkpoint=_checkpoint_writer(ckpt, checkpoint_every, "guides", settings, {}, {}))
        ckpt.save({"guides": guides.state_dict()}, None,
                  {"settings": settings, "phase": "meta", "guides_history": g_hist, "guides_cost": g_cost})
    else:
        guides = GuidePolicies(hidden, n_act)
        guides.actor.sample_block_steps = cfg.ppo.sample_block
        guides.load_state_dict(saved["guides"])
        g_hist, g_cost = saved["state"]["guides_history"], saved["state"]["guides_cost"]
    done_state = {"guides_history": g_hist, "guides_cost": g_cost}
    if phase in ("guides", "meta"):
        stage("meta")
        meta, m_hist, m_cost = train_meta(
            cfg, guides, m_steps, progress, g_cost["world_steps"], cfg.timesteps,
            saved=_phase_saved(saved, "meta"),
            checkpoint=_checkpoint_writer(ckpt, checkpoint_every, "meta", settings,
                                          {"guides": guides.state_dict()}, done_state))
        ckpt.save({"guides": guides.state_dict(), "meta": meta.state_dict()}, None,
                  {"settings": settings, "phase": "trained", **done_state, "meta_history": m_hist,
                   "meta_cost": m_cost})
    else:
        meta = MetaPolicy(cfg.meta_widths(), n_act)
        meta.actor.sample_block_steps = cfg.ppo.sample_block
        meta.load_state_dict(saved["meta"])
        m_hist, m_cost = saved["state"]["meta_history"], saved["state"]["meta_cost"]
    # PPO's wall time plus the imitation's and the polish's (their steps are not in world_steps)
    train_wall = sum(c["wall_time_s"] + sum(c[k]["wall_time_s"] for k in ("imitation", "polish") if k in c)
                     for c in (g_cost, m_cost))
    stage("behaviour table")
    steps = g_cost["world_steps"] + m_cost["world_steps"]
    agent = g_cost["agent_steps"] + m_cost["agent_steps"]
    cost = {"wall_time_s": train_wall, "world_steps": steps, "agent_steps": agent,
            "world_steps_per_s": steps / train_wall, "agent_steps_per_s": agent / train_wall,
            "guides": g_cost, "meta": m_cost, "torch_threads": 1,
            "authors_env_steps_per_s": list(AUTHORS_ENV_STEPS_PER_S),
            "vs_authors": steps / train_wall / AUTHORS_ENV_STEPS_PER_S[1]}
    common = {"scenario": cfg.scenario, "beta_bars": BETA_BARS.tolist(), "d": cfg.d, "c": cfg.c,
              "steps": steps, "seed": cfg.seed, "package_version": isgmt_train.__version__,
              "ego": cfg.ego, "ppo": asdict(cfg.ppo), "hidden": list(cfg.hidden), "init": cfg.init}
    if cfg.meta_hidden is not None:  # the meta-policy's own widths (its network entry has them too)
        common["meta_hidden"] = list(cfg.meta_hidden)
    if cfg.init == "imitation":  # how the networks were warm-started (their BC histories: training_cost)
        common["imitation"] = {"expert": cfg.imitation_expert, "steps": cfg.imitation_steps,
                               "epochs": cfg.imitation_epochs, "minibatch": cfg.imitation_minibatch,
                               "rounds": cfg.imitation_rounds,
                               "horizon_m": cfg.imitation_horizon}
        if cfg.imitation_expert == "gap-rule-ego":  # the expert's margin law, so the clone's origin is on file
            common["imitation"]["ego_margin"] = dict(EGO_RULE_DEFAULTS)
    if cfg.distil_guides:  # the meta-policy's start: distilled from the guides (history: training_cost)
        common["distil_guides"] = {"epochs": cfg.distil_epochs, "steps": cfg.imitation_steps}
    if cfg.polish_epochs:  # eq. 3's KL term alone after the meta phase's PPO (history: training_cost.meta.polish)
        common["polish"] = {"epochs": cfg.polish_epochs, "steps": cfg.polish_steps,
                            "minibatch": cfg.polish_minibatch, "lr": cfg.polish_lr}
    if cfg.sim_options:  # the dynamics the policy was trained in (an ego run should use the same)
        common["sim_options"] = dict(cfg.sim_options)
    if cfg.clone_kl > 0:  # PPO regularised towards the frozen clone (per rollout: history's clone_kl / _weight)
        common["clone_kl"] = {"weight": cfg.clone_kl, "anneal": cfg.clone_kl_anneal, "meta": cfg.clone_kl_meta}
    gpath = save_weights(out_dir / "guides.pt", guides.actor.state_dict(),
                         {"network": {**guides.actor.spec(), "heads": len(BETA_BARS)}, **common,
                          "training_cost": g_cost, "history": json_safe(g_hist)}, kind="social-guides")
    side = {"network": meta.actor.spec(), **common, "training_cost": cost, "guides_file": gpath.name,
            "history": {"guides": g_hist, "meta": m_hist}}
    t1 = time.perf_counter()
    side.update(evaluate_social(meta, guides, cfg, n_episodes))
    side["evaluation_wall_s"] = time.perf_counter() - t1
    path = save_weights(out_dir / "social.pt", meta.actor.state_dict(), json_safe(side), kind="social")
    ckpt.remove()
    return path
