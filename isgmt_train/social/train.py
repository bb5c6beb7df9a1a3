"""Training the social stage: the nine guides, then the meta-policy (``isgmt-train social``).

The ego during social training (:class:`MixedEgo`, the default ``ego="mix"``): half of
the worlds drive the scripted-careful ego, half the always-fast one
(:mod:`isgmt_train.sim.scripted_ego`). The always-fast ego never yields, so the social
vehicles meet the situations where only *their* choice (yield or force) avoids a
collision, and that choice is what β must shape; the careful ego waits at the stop line,
so they also learn to pass a waiting ego instead of stalling. A learning ego is not used
by default: it would make the social policies depend on one ego training run and cost an
SB3 forward pass per world step; ``ego="scripted-careful"`` / ``"always-fast"`` or any
callable on ego observations can be given instead.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from isgmt_data.errors import InputError
from isgmt_train.sim.config import SimConfig, normalise_scenario
from isgmt_train.sim.multiagent import MultiAgentSocialEnv
from isgmt_train.sim.scripted_ego import SCRIPTED_EGOS, scripted_ego
from isgmt_train.social.guides import BETA_BARS, DiscreteBetas, GuidePolicies
from isgmt_train.social.imitation import (
    EXPERTS,
    INITS,
    behaviour_cloning,
    collect_demonstrations,
    concat,
    make_expert,
    sampling_driver,
)
from isgmt_train.social.meta import MetaPolicy, distil_guides, guide_kl, guide_targets
from isgmt_train.social.ppo import PPOConfig, collect_rollout, ppo_update

__all__ = ["DEFAULT_C", "DEFAULT_HIDDEN", "SHIPPED_RECIPE", "MixedEgo", "SocialTrainConfig", "make_ego", "train_guides",
           "train_meta"]

#: Hidden widths of the shipped social networks.
DEFAULT_HIDDEN: tuple[int, ...] = (32, 32)
#: Default weight c of the guide KL in the meta-policy's loss (docs/social.md: the sweep).
DEFAULT_C: float = 1.0
ProgressFn = Callable[[int, int], None]


class MixedEgo:
    """Scripted-careful ego in the first ``n_careful`` worlds, always-fast in the others.

    Parameters
    ----------
    config : SimConfig
    n_worlds : int
    careful_fraction : float
        Share of the worlds with the careful ego.
    """

    def __init__(self, config: SimConfig, n_worlds: int, careful_fraction: float = 0.5) -> None:
        self.careful = scripted_ego("scripted-careful", config)
        self.fast = scripted_ego("always-fast", config)
        self.is_careful = np.arange(n_worlds) < round(careful_fraction * n_worlds)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Ego actions (n_worlds,), int64."""
        return np.where(self.is_careful, self.careful(obs), self.fast(obs))


def make_ego(ego: Any, config: SimConfig, n_worlds: int):
    """The ego of social training: ``"mix"``, a scripted ego's name, an action index or a callable."""
    if isinstance(ego, str):
        if ego == "mix":
            return MixedEgo(config, n_worlds)
        if ego in SCRIPTED_EGOS:
            return scripted_ego(ego, config)
        raise InputError(f"unknown social-training ego {ego!r}; use 'mix', {', '.join(SCRIPTED_EGOS)} "
                         "or a callable on ego observations")
    return ego


#: The :meth:`SocialTrainConfig.shipped` recipe (fields that differ from the dataclass defaults).
SHIPPED_RECIPE: dict[str, Any] = {"init": "imitation", "imitation_expert": "gap-rule-ego", "clone_kl": 1.0,
                                  "sim_options": {"diverge_leaders": True}}


@dataclass(frozen=True)
class SocialTrainConfig:
    """What ``isgmt-train social`` trains.

    Attributes
    ----------
    scenario : str
    timesteps : int
        World (env) steps of both phases together, 0.1 s each; ``guide_share`` of them
        train the guides, the rest the meta-policy.
    seed : int
    c : float
        Weight of the guide KL (eq. 3).
    d : float
        Window half-width of eq. 3 (β units).
    hidden : tuple of int
        Hidden widths of the guides' network (and of the meta-policy's unless ``meta_hidden``).
    meta_hidden : tuple of int, optional
        Hidden widths of the meta-policy (None: ``hidden``). A wider meta-policy fits the
        guides more closely per gradient step and costs inference speed (docs/social.md).
    ego : str
        ``"mix"`` (default), ``"scripted-careful"`` or ``"always-fast"``.
    guide_share : float
    ppo : PPOConfig
    init : {"random", "imitation"}
        Starting weights of each phase's network: PyTorch's random initialisation, or
        behaviour cloning of ``imitation_expert`` on its own rollouts
        (:mod:`isgmt_train.social.imitation`; the PPO objective is unchanged).
    imitation_expert : {"gap-rule", "gap-rule-ego", "scripted"}
        What ``init="imitation"`` clones (docs/social.md: why ``GapRule`` by default).
    imitation_steps : int
        Policy steps of the expert's demonstration rollout (``ppo.n_envs`` worlds).
    imitation_epochs, imitation_minibatch : int
        Passes of behaviour cloning over the demonstrations and samples per gradient step
        (learning rate ``ppo.lr``).
    imitation_rounds : int
        DAgger rounds after the first cloning (the clone drives, the expert labels).
    imitation_horizon : float
        Distance to a zone entry [m] within which the expert's "wait" is a "stop".
    clone_kl : float
        Weight C of ``C·KL(π_clone(·|s) ‖ π(·|s))`` added to each phase's PPO loss over the
        visited states (closed form, each sample through its own head / β), π_clone the
        phase's network right after the imitation, frozen (AlphaStar's regulariser towards
        the supervised policy). 0: none. Needs ``init="imitation"``.
    clone_kl_anneal : bool
        Lower the weight linearly from C at the phase's start to 0 at its end (by world
        steps before each rollout); False: C throughout.
    clone_kl_meta : bool
        Whether the meta phase carries the clone KL too (session 9's runs did). False
        (default): the meta-policy's loss is eq. 3 alone (PPO + c·guide KL), its guides
        (trained with the clone KL) being its regulariser; it still starts from its own
        clone.
    distil_guides : bool
        Before the meta phase's PPO (after its imitation, if any), fit the meta-policy to
        the trained guides by eq. 3's KL term alone (:func:`~isgmt_train.social.meta.distil_guides`)
        on ``imitation_steps`` policy steps of states it visits itself (sampled), for
        ``distil_epochs`` epochs; the loss of the PPO phase is unchanged.
    distil_epochs : int
    polish_epochs : int
        After the meta phase's PPO, fit the meta-policy to the guides by eq. 3's KL term
        alone (:func:`~isgmt_train.social.meta.distil_guides`, cosine-decayed learning
        rate) for this many epochs over ``polish_steps`` policy steps of states it visits
        itself (sampled, β ~ U(−1, 3)); 0: no polish (the paper's recipe). The PPO phase
        takes the meta-policy only part of the way to eq. 3's minimiser (docs/social.md,
        "Guide reproduction: how far eq. 3 lets the meta-policy come, and the polish").
    polish_steps, polish_minibatch : int
    polish_lr : float
    sim_options : dict
        Further :class:`~isgmt_train.sim.config.SimConfig` keywords of every world the run
        makes (training, demonstrations, the behaviour table), e.g.
        ``{"diverge_leaders": True}``; recorded in ``social.json``.
    """

    scenario: str = "t-intersection"
    timesteps: int = 2_000_000
    seed: int = 0
    c: float = DEFAULT_C
    d: float = 0.5
    hidden: tuple[int, ...] = DEFAULT_HIDDEN
    meta_hidden: tuple[int, ...] | None = None
    ego: str = "mix"
    guide_share: float = 0.5
    ppo: PPOConfig = field(default_factory=PPOConfig)
    init: str = "random"
    imitation_expert: str = "gap-rule"
    imitation_steps: int = 400
    imitation_epochs: int = 4
    imitation_minibatch: int = 2048
    imitation_rounds: int = 3
    imitation_horizon: float = 15.0
    clone_kl: float = 0.0
    clone_kl_anneal: bool = False
    clone_kl_meta: bool = False
    distil_guides: bool = False
    distil_epochs: int = 8
    polish_epochs: int = 0
    polish_steps: int = 400
    polish_minibatch: int = 1024
    polish_lr: float = 1e-3
    sim_options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "scenario", normalise_scenario(self.scenario))
        if self.timesteps < 1:
            raise InputError(f"--timesteps must be >= 1, got {self.timesteps}")
        if not self.c >= 0:
            raise InputError(f"c (the guide KL weight) must be >= 0, got {self.c}")
        if not self.d >= 0:
            raise InputError(f"d (the guide window) must be >= 0, got {self.d}")
        if not 0 < self.guide_share < 1:
            raise InputError(f"guide_share must lie in (0, 1), got {self.guide_share}")
        if self.init not in INITS:
            raise InputError(f"--init must be one of {', '.join(INITS)}, got {self.init!r}")
        if self.imitation_expert not in EXPERTS:
            raise InputError(f"imitation expert must be one of {', '.join(EXPERTS)}, got {self.imitation_expert!r}")
        if (self.imitation_steps < 1 or self.imitation_epochs < 0 or self.imitation_minibatch < 1
                or self.imitation_rounds < 0):
            raise InputError(f"imitation_steps and imitation_minibatch must be >= 1, imitation_epochs and "
                             f"imitation_rounds >= 0, got {self.imitation_steps} / {self.imitation_minibatch} / "
                             f"{self.imitation_epochs} / {self.imitation_rounds}")

        if not self.clone_kl >= 0:
            raise InputError(f"--clone-kl must be >= 0, got {self.clone_kl}")
        if self.clone_kl > 0 and self.init != "imitation":
            raise InputError("--clone-kl needs --init imitation (the clone is the imitation's network)")
        if self.distil_epochs < 1:
            raise InputError(f"distil_epochs must be >= 1, got {self.distil_epochs}")
        if self.polish_epochs < 0 or self.polish_steps < 1 or self.polish_minibatch < 1 or not self.polish_lr > 0:
            raise InputError(f"polish_epochs must be >= 0, polish_steps and polish_minibatch >= 1 and polish_lr > 0, "
                             f"got {self.polish_epochs} / {self.polish_steps} / {self.polish_minibatch} / "
                             f"{self.polish_lr}")
        reserved = {"scenario", "beta", "beta_mode"} & set(self.sim_options)
        if reserved:
            raise InputError(f"sim_options cannot set {', '.join(sorted(reserved))}: the social run chooses them")
        for name in ("hidden", "meta_hidden"):
            widths = getattr(self, name)
            if widths is not None and (len(widths) == 0 or any(int(w) < 1 for w in widths)):
                raise InputError(f"{name} must be one or more widths >= 1, got {widths}")
        SimConfig.from_kwargs(scenario=self.scenario, **self.sim_options)  # unknown keys: a one-line error

    @classmethod
    def shipped(cls, **overrides: Any) -> SocialTrainConfig:
        """The recipe of the shipped policies (docs/social.md), with ``overrides``.

        The dataclass defaults are the plain recipe (random initialisation, eq. 3 alone);
        the shipped one warm-starts both phases by DAgger cloning of the ``gap-rule-ego``
        expert, regularises the guides' PPO by 1·KL to their clone (the meta-policy's
        loss stays eq. 3, its guides being its regulariser), and runs every world with
        ``diverge_leaders``. ``isgmt-train social`` and ``benchmarks/social_defaults.py``
        use it by default.
        """
        return cls(**{**SHIPPED_RECIPE, "sim_options": dict(SHIPPED_RECIPE["sim_options"]), **overrides})

    def meta_widths(self) -> tuple[int, ...]:
        """Hidden widths of the meta-policy (``meta_hidden``, else ``hidden``)."""
        return tuple(self.meta_hidden) if self.meta_hidden is not None else tuple(self.hidden)

    def uses_clone_kl(self, phase: str) -> bool:
        """Whether ``phase`` (``"guides"`` or ``"meta"``) adds the clone KL to its loss."""
        return self.clone_kl > 0 and (phase == "guides" or self.clone_kl_meta)

    def clone_kl_weight(self, done: int, steps: int) -> float:
        """Weight of the clone KL for a rollout that starts after ``done`` of the phase's ``steps`` world steps."""
        if not self.clone_kl_anneal:
            return self.clone_kl
        return self.clone_kl * max(0.0, 1.0 - done / max(steps, 1))

    def phase_steps(self) -> tuple[int, int]:
        """World steps of the guide phase and of the meta phase."""
        g = int(round(self.timesteps * self.guide_share))
        return g, self.timesteps - g


def _env(cfg: SocialTrainConfig, beta: Any, seed: int) -> MultiAgentSocialEnv:
    config = SimConfig.from_kwargs(scenario=cfg.scenario, beta=beta, beta_mode="vehicle", **cfg.sim_options)
    return MultiAgentSocialEnv(config, cfg.ppo.n_envs, seed=seed,
                               ego_policy=make_ego(cfg.ego, config, cfg.ppo.n_envs))


def _imitate(cfg: SocialTrainConfig, model, beta: Any, seed: int, gen: torch.Generator) -> dict | None:
    """Behaviour cloning of the expert into ``model`` when ``cfg.init == "imitation"`` (else None).

    Round 0 clones the expert on its own rollout; each of the ``imitation_rounds`` DAgger
    rounds then lets the clone drive (sampled), has the expert label the states it
    visits, and fits again on all samples so far (:mod:`isgmt_train.social.imitation`).
    The demonstrations come from their own worlds (seeds ``seed + round``), so the PPO
    rollouts that follow start from the same worlds as without imitation. Returns the
    per-epoch ``history`` (each entry with its ``round``), the demonstration ``samples``
    and ``world_steps`` and the ``wall_time_s`` of the whole imitation.
    """
    if cfg.init != "imitation":
        return None
    t0 = time.perf_counter()
    expert = make_expert(cfg.imitation_expert, cfg.imitation_horizon)
    parts, history = [], []
    for rnd in range(cfg.imitation_rounds + 1):
        driver = None if rnd == 0 else sampling_driver(model, gen)
        parts.append(collect_demonstrations(_env(cfg, beta, seed + rnd), expert, cfg.imitation_steps,
                                            cfg.ppo.gamma, driver=driver))
        hist = behaviour_cloning(model, concat(parts), cfg.imitation_epochs, cfg.imitation_minibatch, cfg.ppo.lr,
                                 gen, cfg.ppo.vf_coef)
        history += [{"round": rnd, **h} for h in hist]
    return {"history": history, "samples": int(sum(len(d.actions) for d in parts)),
            "world_steps": (cfg.imitation_rounds + 1) * cfg.imitation_steps * cfg.ppo.n_envs,
            "wall_time_s": time.perf_counter() - t0}


def _visited(cfg: SocialTrainConfig, meta, gen: torch.Generator, seed: int, steps: int) -> np.ndarray:
    """Agent observations of ``steps`` policy steps of ``ppo.n_envs`` worlds of their own
    (β ~ U(−1, 3)) with the meta-policy driving (sampled); the expert's labels that
    :func:`collect_demonstrations` also makes are not used."""
    return collect_demonstrations(_env(cfg, "uniform:-1,3", seed),
                                  make_expert(cfg.imitation_expert, cfg.imitation_horizon), steps,
                                  cfg.ppo.gamma, driver=sampling_driver(meta, gen)).obs


def _distil(cfg: SocialTrainConfig, meta, guides, gen: torch.Generator, bc: dict | None) -> dict:
    """:func:`~isgmt_train.social.meta.distil_guides` before PPO on states the meta-policy
    visits (``imitation_steps`` steps, seed ``seed + 3000``); its record in ``bc``."""
    t0 = time.perf_counter()
    obs = _visited(cfg, meta, gen, cfg.seed + 3000, cfg.imitation_steps)
    hist = distil_guides(meta, guides, obs, cfg.d, cfg.distil_epochs, cfg.imitation_minibatch, cfg.ppo.lr,
                         gen)
    wall = time.perf_counter() - t0
    out = dict(bc) if bc is not None else {"history": [], "samples": 0, "world_steps": 0, "wall_time_s": 0.0}
    out["distillation"] = {"history": hist, "samples": int(len(obs)),
                           "world_steps": cfg.imitation_steps * cfg.ppo.n_envs, "wall_time_s": wall}
    out["wall_time_s"] = out["wall_time_s"] + wall  # the run's cost counts it with the imitation
    return out


def _polish(cfg: SocialTrainConfig, meta, guides) -> dict:
    """The polish after PPO (``cfg.polish_epochs``): states from seed ``seed + 4000``, its own
    generator (so a resumed phase polishes the same way); returns its record."""
    t0 = time.perf_counter()
    gen = torch.Generator().manual_seed(cfg.seed + 4000)
    obs = _visited(cfg, meta, gen, cfg.seed + 4000, cfg.polish_steps)
    hist = distil_guides(meta, guides, obs, cfg.d, cfg.polish_epochs, cfg.polish_minibatch, cfg.polish_lr, gen,
                         lr_decay=True)
    return {"history": hist, "samples": int(len(obs)), "world_steps": cfg.polish_steps * cfg.ppo.n_envs,
            "epochs": cfg.polish_epochs, "minibatch": cfg.polish_minibatch, "lr": cfg.polish_lr,
            "wall_time_s": time.perf_counter() - t0}


def _run(env, model, steps: int, cfg: SocialTrainConfig, gen, progress, done0: int, total: int,
         extra: Callable | None = None, on_rollout: Callable | None = None, saved: dict | None = None,
         checkpoint: Callable[[Callable[[], dict], int, bool], None] | None = None,
         imitation: dict | None = None, clone=None) -> tuple[list[dict], dict]:
    """PPO iterations until ``steps`` world steps; returns the history and the cost.

    ``extra(roll, done, steps)`` gives a rollout's additional minibatch loss (``done``:
    the phase's world steps before it); ``clone`` (the frozen network of the clone KL,
    if any) goes into the snapshots.

    ``imitation`` (the behaviour-cloning history of :func:`_imitate`, if any) is kept in
    the cost and in the checkpoints' counters, so a resumed phase reports it too.

    ``saved`` (a :func:`_snapshot` of an earlier attempt) continues where it stopped: the
    network, Adam, the generators and the worlds as they were, so the rest of the run is
    the uninterrupted run's. ``checkpoint(snapshot, n_rollouts, finished)`` is called after every
    rollout with a function that makes the :func:`_snapshot` (only when it keeps one)
    and whether the phase is done.
    """
    opt = torch.optim.Adam(model.parameters(), lr=cfg.ppo.lr)
    if saved is None:
        obs, present = env.reset()
        history, done, slot_steps, agent_steps, wall0 = [], 0, 0, 0, 0.0
    else:
        from isgmt_train.sim.multiagent import agent_observations
        from isgmt_train.social.checkpoint import decode_world

        model.load_state_dict(saved["model"])
        opt.load_state_dict(saved["optimizer"])
        gen.set_state(saved["generator"])
        torch.set_rng_state(saved["torch_rng"])
        env.state = decode_world(saved["world"], env.config, env.layout)
        obs, present = agent_observations(env.state), env.state.valid[:, 1:].copy()
        c = saved["counters"]
        history, done, slot_steps, agent_steps, wall0 = (list(saved["history"]), c["world_steps"],
                                                         c["slot_steps"], c["agent_steps"], c["wall_time_s"])
        imitation = c.get("imitation")
    t0 = time.perf_counter()
    while done < steps:
        roll, obs, present = collect_rollout(env, obs, present, model.policy, model.value, cfg.ppo, gen)
        xl = extra(roll, done, steps) if extra is not None else None
        stats = ppo_update(model.parameters(), opt, roll, model.policy, model.value, cfg.ppo, gen, xl)
        done += roll.world_steps
        slot_steps += roll.slot_steps
        agent_steps += len(roll.actions)
        history.append({"world_steps": done, "mean_reward": roll.mean_reward, **stats})
        if on_rollout is not None:
            on_rollout(roll, history[-1])
        if checkpoint is not None:
            counters = {"world_steps": done, "slot_steps": slot_steps, "agent_steps": agent_steps,
                        "wall_time_s": wall0 + time.perf_counter() - t0}
            if imitation is not None:
                counters["imitation"] = imitation
            checkpoint(lambda counters=counters: _snapshot(model, opt, gen, env, history, counters, clone),
                       len(history), done >= steps)
        if progress is not None:
            progress(done0 + done, total)
    wall = wall0 + time.perf_counter() - t0
    cost = {"world_steps": done, "agent_steps": agent_steps, "slot_steps": slot_steps, "wall_time_s": wall,
            "world_steps_per_s": done / wall, "agent_steps_per_s": agent_steps / wall}
    if imitation is not None:
        cost["imitation"] = imitation
    return history, cost


def _snapshot(model, opt, gen, env, history: list[dict], counters: dict, clone=None) -> dict:
    """What :func:`_run` needs to continue (references; the checkpoint writer copies what it keeps)."""
    from isgmt_train.social.checkpoint import encode_world

    snap = {"model": model.state_dict(), "optimizer": opt.state_dict(), "generator": gen.get_state(),
            "torch_rng": torch.get_rng_state(), "world": encode_world(env.state), "history": history,
            "counters": counters}
    if clone is not None:
        snap["clone"] = clone.state_dict()
    return snap


def _frozen_clone(cfg: SocialTrainConfig, phase: str, model, saved: dict | None):
    """The phase's frozen clone for the clone KL: ``model`` now (just imitated) or the checkpoint's; None if unused."""
    if not cfg.uses_clone_kl(phase):
        return None
    clone = copy.deepcopy(model)
    if saved is not None:
        clone.load_state_dict(saved["clone"])
    for p in clone.parameters():
        p.requires_grad_(False)
    return clone


def _with_clone_kl(cfg: SocialTrainConfig, clone, extra: Callable | None, log: dict):
    """``extra`` (rollout → minibatch loss, or None) plus the clone KL of :class:`SocialTrainConfig`.

    The clone's log-probabilities are computed once per rollout; ``log["kl"]`` receives
    each minibatch's mean KL (nats) and ``log["weight"]`` the rollout's weight, for the
    history.
    """
    if clone is None:
        return extra

    def both(roll, done, steps):
        inner = extra(roll, done, steps) if extra is not None else None
        weight = log["weight"] = cfg.clone_kl_weight(done, steps)
        with torch.no_grad():
            logp = torch.log_softmax(clone.policy(torch.from_numpy(roll.obs)), -1)

        def loss(idx, logits):
            lp = logp[idx]
            kl = (lp.exp() * (lp - torch.log_softmax(logits, -1))).sum(-1).mean()
            log["kl"].append(float(kl.detach()))
            out = weight * kl
            return out + inner(idx, logits) if inner is not None else out

        return loss

    return both


def _note_clone_kl(clone, log: dict, note: Callable | None):
    """``on_rollout`` that also records the rollout's mean clone KL and its weight (``note`` if no clone)."""
    if clone is None:
        return note

    def both(roll, row):
        if note is not None:
            note(roll, row)
        row["clone_kl"] = float(np.mean(log["kl"])) if log["kl"] else None
        row["clone_kl_weight"] = log["weight"]
        log["kl"].clear()

    return both


def train_guides(cfg: SocialTrainConfig, steps: int, progress: ProgressFn | None = None, done0: int = 0,
                 total: int | None = None, *, saved: dict | None = None,
                 checkpoint: Callable[[Callable[[], dict], int, bool], None] | None = None):
    """The nine guides on ``steps`` world steps (β per vehicle uniform on B̄).

    ``saved`` / ``checkpoint``: continue a stopped phase / observe its snapshots (see
    :func:`_run` and :mod:`isgmt_train.social.checkpoint`).

    Returns
    -------
    guides : GuidePolicies
    history : list of dict
        Per rollout: world steps so far, mean agent reward, PPO statistics.
    cost : dict
    """
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    env = _env(cfg, DiscreteBetas(BETA_BARS), cfg.seed)
    guides = GuidePolicies(cfg.hidden, len(env.config.social_speeds))
    guides.actor.sample_block_steps = cfg.ppo.sample_block
    bc = _imitate(cfg, guides, DiscreteBetas(BETA_BARS), cfg.seed + 1000, gen) if saved is None else None
    clone, log = _frozen_clone(cfg, "guides", guides, saved), {"kl": [], "weight": None}
    history, cost = _run(env, guides, steps, cfg, gen, progress, done0, total or steps,
                         _with_clone_kl(cfg, clone, None, log), _note_clone_kl(clone, log, None), saved=saved,
                         checkpoint=checkpoint, imitation=bc, clone=clone)
    return guides, history, cost


def train_meta(cfg: SocialTrainConfig, guides: GuidePolicies, steps: int, progress: ProgressFn | None = None,
               done0: int = 0, total: int | None = None, *, saved: dict | None = None,
               checkpoint: Callable[[Callable[[], dict], int, bool], None] | None = None):
    """The meta-policy on ``steps`` world steps, β per vehicle ~ U(−1, 3), with the guide KL.

    ``saved`` / ``checkpoint`` as in :func:`train_guides`.

    Returns
    -------
    meta : MetaPolicy
    history : list of dict
        As :func:`train_guides`, plus ``guide_kl`` (mean windowed KL sum per sample).
    cost : dict
    """
    torch.manual_seed(cfg.seed + 1)
    gen = torch.Generator().manual_seed(cfg.seed + 1)
    env = _env(cfg, "uniform:-1,3", cfg.seed + 1)
    meta = MetaPolicy(cfg.meta_widths(), len(env.config.social_speeds))
    meta.actor.sample_block_steps = cfg.ppo.sample_block
    bc = _imitate(cfg, meta, "uniform:-1,3", cfg.seed + 2000, gen) if saved is None else None
    if cfg.distil_guides and saved is None:
        bc = _distil(cfg, meta, guides, gen, bc)
    kl_log: list[float] = []

    def extra(roll, done, steps):
        if cfg.c == 0:
            return None
        probs, mask = guide_targets(guides, roll.obs, cfg.d)

        def loss(idx, logits):
            kl = guide_kl(logits, probs[idx], mask[idx]).mean()
            kl_log.append(float(kl.detach()))
            return cfg.c * kl

        return loss

    def note(roll, row):
        row["guide_kl"] = float(np.mean(kl_log)) if kl_log else None
        kl_log.clear()

    clone, log = _frozen_clone(cfg, "meta", meta, saved), {"kl": [], "weight": None}
    history, cost = _run(env, meta, steps, cfg, gen, progress, done0, total or steps,
                         _with_clone_kl(cfg, clone, extra, log), _note_clone_kl(clone, log, note), saved=saved,
                         checkpoint=checkpoint, imitation=bc, clone=clone)
    if cfg.polish_epochs:
        cost["polish"] = _polish(cfg, meta, guides)
    return meta, history, cost
