"""Train one ego policy with SB3 PPO on the batched simulator (GEP, GIS, NEP, one CEIS round).

Read top to bottom like CleanRL's ``ppo.py``: a seeding block, the environment (β drawn
from the scheme's training distribution, rewards weighted by ``p_nat/p_train``), the PPO
model, ``learn``, then an atomic save of ``ego.pt`` (weights only) and its JSON sidecar (SPEC §5).
"""

from __future__ import annotations

import json
import random
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from isgmt_data.errors import InputError
from isgmt_data.provenance import package_version, source_record
from isgmt_train.ego.config import EgoTrainConfig
from isgmt_train.evaluation.policy_files import resolve_social, save_policy, social_record
from isgmt_train.sim.outcomes import OUTCOMES

__all__ = ["RoundSchedule", "TrainResult", "make_env", "restore_model", "run_settings", "sidecar_fields",
           "train_ego", "train_model", "with_overrides"]

Progress = Callable[[int, int], None]


class TrainResult:
    """What :func:`train_model` hands back: the model, throughput and training outcomes.

    Attributes
    ----------
    model : stable_baselines3.PPO
    steps : int
        Env steps learned in this call.
    wall_s : float
        Wall time of ``learn`` [s], summed over the sessions of a resumed call.
    wall_complete : bool
        False when the call was resumed from a checkpoint that did not record the time
        spent before it (written before the wall time was carried): ``wall_s`` is then
        only the time since the resume.
    outcomes : dict of str to int
        Episodes that ended during training, per outcome.
    mean_return : float
        Mean raw (unweighted) ego return of those episodes (nan if none ended).
    learning_rates : list of float
        The optimizer's step size at each PPO update of this call, in order.
    log_weights : ndarray of shape (n_episodes,)
        ``log p_nat(β) − log p_train(β)`` of each episode that ended (0 for GEP, NEP).
    curve : list of dict
        One entry per rollout: ``steps`` (env steps into this call), ``episodes`` that
        ended in the rollout, their ``mean_return`` (raw, nan if none) and the fraction
        of each outcome. The learning curve of ``training.png``.
    """

    def __init__(self, model: Any, steps: int, wall_s: float, outcomes: dict[str, int],
                 mean_return: float, learning_rates: list[float] | None = None,
                 log_weights: np.ndarray | None = None,
                 curve: list[dict[str, float]] | None = None, wall_complete: bool = True) -> None:
        self.model = model
        self.steps = steps
        self.wall_s = wall_s
        self.wall_complete = wall_complete
        self.outcomes = outcomes
        self.mean_return = mean_return
        self.learning_rates = list(learning_rates or [])
        self.log_weights = np.asarray([] if log_weights is None else log_weights, np.float64)
        self.curve = list(curve or [])

    @property
    def steps_per_s(self) -> float:
        """Training throughput [env steps / s], simulation + PPO updates."""
        return self.steps / self.wall_s if self.wall_s > 0 else float("nan")


class RoundSchedule:
    """Learning rate of one training call: linear decay from ``lr`` to 0 over its own steps.

    SB3 hands a schedule the progress of the whole ``learn`` call *including* the steps
    of earlier calls when ``reset_num_timesteps=False``: a warm-started CEIS round k would
    start at ``lr / k`` with SB3's own schedule. This one maps that progress back to the
    round, so every round starts at ``lr``.

    Parameters
    ----------
    lr : float
        Step size at the start of the round.
    start : int
        The model's ``num_timesteps`` when the round starts.
    steps : int
        Env steps of the round.
    decay : bool
        Linear decay to 0 over the round; False keeps ``lr``.
    call_end : int, optional
        ``num_timesteps`` at which SB3's progress reaches 0: the start of the ``learn``
        call plus its steps. Default ``start + steps`` (one call per round); a round
        learned in chunks gives each chunk's end.
    """

    def __init__(self, lr: float, start: int, steps: int, decay: bool, call_end: int | None = None) -> None:
        self.lr, self.start, self.steps, self.decay = float(lr), int(start), int(steps), bool(decay)
        self.call_end = self.start + self.steps if call_end is None else int(call_end)

    def __call__(self, progress_remaining: float) -> float:
        """Step size at SB3's ``progress_remaining`` (1 → 0 over the ``learn`` call)."""
        if not self.decay:
            return self.lr
        done = (1.0 - float(progress_remaining)) * self.call_end - self.start
        return self.lr * min(max(1.0 - done / self.steps, 0.0), 1.0)


#: What a training callback accumulates, as kept in a checkpoint.
_TRACK_STATE = ("outcomes", "ret_sum", "n_ep", "log_w", "lrs", "curve", "_pending")


def _callback(total: int, progress: Progress | None, start: int):
    from stable_baselines3.common.callbacks import BaseCallback

    class _Track(BaseCallback):
        """Counts outcomes, keeps episode log weights, the learning curve and the step size
        of every update (per-world work only at episode ends). One object follows a whole
        training call, across the ``learn`` calls of its chunks."""

        def __init__(self) -> None:
            super().__init__()
            self.outcomes = dict.fromkeys(OUTCOMES, 0)
            self.ret_sum = 0.0
            self.n_ep = 0
            self._start = int(start)
            self.log_w: list[float] = []
            self.lrs: list[float] = []
            self.curve: list[dict[str, float]] = []
            self._pending = False  # an update ran whose step size is not recorded yet
            self._roll: dict[str, float] = {}

        def state(self) -> dict[str, Any]:
            """The accumulators (JSON-able), for a checkpoint."""
            return {k: getattr(self, k) for k in _TRACK_STATE}

        def load_state(self, st: dict[str, Any]) -> None:
            """Continue from :meth:`state` of an interrupted run."""
            for k in _TRACK_STATE:
                setattr(self, k, st[k])

        def _lr(self) -> float:
            return float(self.model.policy.optimizer.param_groups[0]["lr"])

        def _record_lr(self) -> None:
            # the update after the previous rollout has set the optimizer's rate by now
            if self._pending:
                self.lrs.append(self._lr())
                self._pending = False

        def _on_rollout_start(self) -> None:
            self._record_lr()
            self._roll = {"n": 0, "ret": 0.0, **dict.fromkeys(OUTCOMES, 0)}

        def _on_rollout_end(self) -> None:
            n = self._roll["n"]
            point = {"steps": int(self.model.num_timesteps - self._start), "episodes": int(n),
                     "mean_return": self._roll["ret"] / n if n else float("nan")}
            point.update({o: self._roll[o] / n if n else float("nan") for o in OUTCOMES})
            self.curve.append(point)
            self._pending = True  # train() follows every rollout

        def _on_training_end(self) -> None:
            self._record_lr()

        def _on_step(self) -> bool:
            dones = self.locals["dones"]
            if dones.any():
                infos = self.locals["infos"]
                for w in np.flatnonzero(dones):
                    outcome, ret = infos[w]["outcome"], infos[w]["episode"]["r"]
                    self.outcomes[outcome] += 1
                    self.ret_sum += ret
                    self.n_ep += 1
                    self.log_w.append(infos[w].get("log_weight", 0.0))
                    self._roll[outcome] += 1
                    self._roll["ret"] += ret
                    self._roll["n"] += 1
            if progress is not None and self.n_calls % 16 == 0:
                progress(min(self.model.num_timesteps - self._start, total), total)
            return True

    return _Track()


def make_env(config: EgoTrainConfig, training: Any, seed: int, social: Any = "scripted"):
    """The weighted SB3 training env: β ~ ``training`` per episode, reward × p_nat/p_train.

    Parameters
    ----------
    config : EgoTrainConfig
    training : TrainingDistribution
    seed : int
        Seed of the simulator worlds.
    social : "scripted" or callable

    Returns
    -------
    ImportanceWeightedReward or CriticInputObservation
        Over an ``Sb3VecEnv`` of ``config.n_envs`` worlds (weights 1 for GEP and NEP,
        truncated at ``config.weight_clip``); with ``config.critic_input`` the
        observations carry the episode's β or log w as a last column for the critic.
    """
    from isgmt_train.ego.weighting import ImportanceWeightedReward
    from isgmt_train.sim.sb3 import make_sb3_env

    opts = dict(config.sim_options)
    opts.setdefault("time_limit", config.time_limit)
    env = make_sb3_env(config.scenario, num_envs=config.n_envs, seed=seed, beta=training,
                       social=social, **opts)
    env = ImportanceWeightedReward(env, training, max_weight=config.weight_clip)
    if config.critic_input != "none":
        from isgmt_train.ego.objective import CriticInputObservation

        env = CriticInputObservation(env, config.critic_input)
    return env


def _new_model(config: EgoTrainConfig, env: Any, seed: int):
    from stable_baselines3 import PPO

    policy: Any = "MlpPolicy"
    if config.critic_input != "none":  # the critic sees β or log w, the actor does not
        from isgmt_train.ego.objective import CriticInputPolicy

        policy = CriticInputPolicy
    # the round's own schedule is set by train_model, before every learn call
    return PPO(
        policy, env, normalize_advantage=config.normalize_advantage,
        learning_rate=config.learning_rate, n_steps=config.n_steps,
        batch_size=min(config.batch_size, config.rollout_size), n_epochs=config.n_epochs,
        gamma=config.gamma, gae_lambda=config.gae_lambda, clip_range=config.clip_range,
        ent_coef=config.ent_coef, vf_coef=config.vf_coef, max_grad_norm=config.max_grad_norm,
        policy_kwargs={"net_arch": list(config.net_arch)}, seed=seed, device="cpu", verbose=0,
    )


#: Purpose tag of the seeds of training chunks after the first (see :func:`subseed`).
_CHUNK_SEED = 7919


def train_model(config: EgoTrainConfig, training: Any, *, seed: int | None = None,
                model: Any = None, progress: Progress | None = None,
                social: Any = "scripted", timesteps: int | None = None,
                chunk_rollouts: int | None = None, resume: dict[str, Any] | None = None,
                on_chunk: Callable[[Any, dict[str, Any]], None] | None = None) -> TrainResult:
    """Run PPO for ``config.timesteps`` env steps on β ~ ``training``.

    Every call has its own learning-rate schedule (:class:`RoundSchedule`): a warm-started
    model starts again at ``config.learning_rate`` and decays to 0 over this call.

    With ``chunk_rollouts`` the call is learned in chunks of that many rollouts, with a
    checkpoint (``on_chunk``) between them. Each chunk after the first starts from a known
    random state: torch, numpy, ``random`` and the simulator worlds are seeded from
    ``(seed, chunk)`` and every world starts a new episode (the running ones are cut, as
    at a rollout's end). A run resumed at a chunk therefore continues exactly as the
    uninterrupted run did; the chunking itself is part of the run's settings.

    Parameters
    ----------
    config : EgoTrainConfig
    training : TrainingDistribution
    seed : int, optional
        Seed of torch, numpy and the simulator (default ``config.seed``).
    model : stable_baselines3.PPO, optional
        Continue training this model on the new distribution (CEIS warm start), or, with
        ``resume``, the model restored from the checkpoint
        (:func:`restore_model`).
    progress : callable ``(done_steps, total_steps) -> None``, optional
    social : "scripted" or callable
    timesteps : int, optional
        Env steps of this call (default ``config.timesteps``; CEIS's NEP pre-training and
        its shortened round 1 pass their own).
    chunk_rollouts : int, optional
        Rollouts (``n_steps · n_envs`` env steps each) per chunk; None: one chunk.
    resume : dict, optional
        What ``on_chunk`` was given at the chunk to continue from.
    on_chunk : callable ``(model, resume_state) -> None``, optional
        Called between chunks (not after the last) with the model and a JSON-able dict to
        pass back as ``resume``.

    Returns
    -------
    TrainResult
    """
    import torch

    from isgmt_train.evaluation.seeds import subseed

    steps = config.timesteps if timesteps is None else int(timesteps)

    # ---- seeding: every random draw of the run follows from one seed -------------------
    seed = config.seed if seed is None else int(seed)
    random.seed(seed)
    np.random.seed(seed % (1 << 32))
    torch.manual_seed(seed)
    torch.set_num_threads(config.torch_threads)

    env = make_env(config, training, seed, social)
    rollout = config.rollout_size
    n_rollouts = -(-steps // rollout)  # SB3 learns whole rollouts
    per_chunk = n_rollouts if chunk_rollouts is None else max(1, int(chunk_rollouts))
    n_chunks = -(-n_rollouts // per_chunk)
    if resume is not None:
        if model is None:
            raise ValueError("resume needs the restored model")
        model.set_env(env)
        fresh, start, first = False, int(resume["start"]), int(resume["chunk"])
    elif model is None:
        model = _new_model(config, env, seed)
        fresh, start, first = True, 0, 0
    else:
        model.set_env(env)
        model.set_random_seed(seed)
        fresh, start, first = False, model.num_timesteps, 0
    cb = _callback(steps, progress, start)
    # the wall time carries over a resume (a run of the paper's budget spans sessions)
    wall_before, wall_complete = 0.0, True
    if resume is not None:
        cb.load_state(resume["callback"])
        wall_complete = "wall_s" in resume
        wall_before = float(resume.get("wall_s", 0.0))
    t0 = time.perf_counter()
    for c in range(first, n_chunks):
        if c > 0:
            # a known random state at every chunk start: the same whether or not the run
            # stopped here (a reset with a seed restarts every world's streams)
            model.set_random_seed(subseed(seed, _CHUNK_SEED, c))
            model._last_obs = None  # learn() resets the env
        # one chunk's steps; the last chunk (or the only one) asks for exactly the rest
        call = steps - c * per_chunk * rollout if c == n_chunks - 1 else per_chunk * rollout
        model.lr_schedule = RoundSchedule(config.learning_rate, start, steps, config.lr_decay,
                                          call_end=model.num_timesteps + call)
        model.learn(total_timesteps=call, callback=cb, reset_num_timesteps=fresh and c == 0,
                    progress_bar=False)
        if on_chunk is not None and c < n_chunks - 1:
            on_chunk(model, {"start": start, "chunk": c + 1, "callback": cb.state(),
                             "wall_s": wall_before + time.perf_counter() - t0})
    wall = wall_before + time.perf_counter() - t0
    if progress is not None:
        progress(steps, steps)
    mean_ret = cb.ret_sum / cb.n_ep if cb.n_ep else float("nan")
    return TrainResult(model, model.num_timesteps - start, wall, dict(cb.outcomes), mean_ret,
                       learning_rates=cb.lrs, log_weights=np.asarray(cb.log_w, np.float64),
                       curve=cb.curve, wall_complete=wall_complete)


def restore_model(config: Any, training: Any, social: Any, seed: int, blob: dict[str, Any]) -> Any:
    """A PPO model built as for training, with the checkpoint's weights, optimizer and step count.

    Parameters
    ----------
    config : EgoTrainConfig
    training : TrainingDistribution
        Distribution of the env the model is built on (training replaces the env anyway).
    social : "scripted" or callable
    seed : int
    blob : dict
        :meth:`isgmt_train.ego.checkpoint.Checkpoint.load`'s result, with ``policy`` and ``optimizer``.
    """
    model = _new_model(config, make_env(config, training, seed, social), seed)
    model.policy.load_state_dict(blob["policy"], strict=True)
    model.policy.optimizer.load_state_dict(blob["optimizer"])
    model.num_timesteps = int(blob["num_timesteps"])
    return model


def _finite(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def check_savable(config: EgoTrainConfig) -> None:
    """Refuse, before any training, a run whose policy could not be saved as a policy file.

    A critic that sees β or log w (``critic_input``, the weighted-objective study of
    ``docs/training.md``) widens the observation by an unbounded column that the
    weights-only format cannot describe yet; such policies are trained with
    :func:`train_model` and measured in memory.

    Raises
    ------
    InputError
        ``critic_input`` other than ``"none"``.
    """
    if config.critic_input != "none":
        raise InputError(f"critic_input={config.critic_input!r}: policies with a critic input cannot be saved "
                         "as policy files yet; use train_model for the study, or critic_input='none'")


def sidecar_fields(config: EgoTrainConfig, training: Any, result: TrainResult,
                   steps_total: int | None = None, **extra: Any) -> dict[str, Any]:
    """The policy sidecar (SPEC §5): scenario, training distribution, seed, steps, version.

    ``sim_options`` are the worlds' options as trained: the config's, the time limit, and a
    learned social policy's own (:func:`~isgmt_train.sim.vector_env.social_sim_options`),
    so that an evaluation of the file meets the same dynamics.
    """
    from isgmt_train.sim.vector_env import social_sim_options

    opts = {**social_sim_options(resolve_social(config.social, config.scenario)), **config.sim_options}
    opts.setdefault("time_limit", config.time_limit)
    return {
        "trainer": "stable-baselines3 PPO",
        "scheme": config.scheme,
        "scenario": config.scenario,
        "natural": config.natural,
        # the density itself, not the path it had on this host (issue 12)
        "natural_source": source_record(config.natural),
        "social": config.social,
        # which social policy the ego met, by content hash (a path says nothing elsewhere)
        "social_policy": social_record(config.social, config.scenario),
        "training_distribution": training.describe(),
        "seed": config.seed,
        "steps": int(steps_total if steps_total is not None else result.steps),
        "package_version": package_version(),
        "wall_time_s": round(result.wall_s, 3),
        "wall_time_complete": result.wall_complete,
        "steps_per_s": _finite(result.steps_per_s),
        "sim_options": opts,
        "train_outcomes": result.outcomes,
        "train_mean_return": _finite(result.mean_return),
        "config": config.to_dict(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        **extra,
    }


def run_settings(config: EgoTrainConfig, **extra: Any) -> dict[str, Any]:
    """What must be equal for a checkpoint to be resumed: the config (not its folder) and ``extra``."""
    d = config.to_dict()
    d.pop("out_dir", None)
    return json.loads(json.dumps({**d, **extra}, default=str))


def train_ego(config: EgoTrainConfig, progress: Progress | None = None, *,
              training: Any = None, name: str = "ego", checkpoint_every: int | None = None,
              resume: bool = False, work_dir: str | Path | None = None) -> Path:
    """Train an ego policy with the scheme of ``config`` and save it under ``config.out_dir``.

    Parameters
    ----------
    config : EgoTrainConfig
        ``scheme`` gep/gis/nep (for ``ceis`` use :func:`isgmt_train.ego.ceis.train_ceis`,
        which calls this logic once per iteration; here ``ceis`` means one round on p_0 =
        ``p_nat``).
    progress : callable ``(done_steps, total_steps) -> None``, optional
    training : TrainingDistribution, optional
        Override the scheme's distribution.
    name : str, default "ego"
        File stem: ``<out_dir>/<name>.pt`` and ``<name>.json``.
    checkpoint_every : int, optional
        Write ``<out_dir>/checkpoint.pt`` every this many PPO rollouts
        (:mod:`isgmt_train.ego.checkpoint`); None: no checkpoints. Part of the run's
        settings: a resumed run must use the same value.
    resume : bool, default False
        Continue from ``<out_dir>/checkpoint.pt`` if there is one (to the same policy as
        an uninterrupted run); without one, start from the beginning.
    work_dir : path-like, optional
        Write the outputs and the checkpoint here instead of ``config.out_dir`` (the
        command line's staging folder, renamed onto ``out_dir`` when the run is done).

    Returns
    -------
    Path
        The saved ``.pt``; ``training.png`` (the learning curve) is written beside it.
        The checkpoint stays (marked finished) until the caller removes it.

    Raises
    ------
    InputError
        ``resume`` with a checkpoint of other settings, or an unreadable one.
    """
    from isgmt_data.density import load_density
    from isgmt_train.ego.checkpoint import Checkpoint, check_same_run
    from isgmt_train.ego.schemes import make_training_distribution

    check_savable(config)
    social = resolve_social(config.social, config.scenario)
    p_nat = load_density(config.natural)
    if training is None:
        if config.scheme == "ceis":
            training = make_training_distribution("ceis", p_nat, proposals=[p_nat])
        else:
            training = make_training_distribution(config.scheme, p_nat)
    out = Path(config.out_dir if work_dir is None else work_dir)
    ck = Checkpoint(out)
    settings = run_settings(config, checkpoint_every=checkpoint_every, name=name,
                            training=training.describe())
    model, partial = None, None
    if resume and ck.exists():
        blob = ck.load()
        check_same_run(blob["state"]["settings"], settings, out)
        if blob["state"].get("done"):
            return out / f"{name}.pt"
        model = restore_model(config, training, social, config.seed, blob)
        partial = blob["state"]["partial"]

    def on_chunk(m: Any, st: dict[str, Any]) -> None:
        ck.save(m, {"settings": settings, "partial": st, "done": False})

    result = train_model(config, training, progress=progress, social=social, model=model,
                         chunk_rollouts=checkpoint_every, resume=partial,
                         on_chunk=on_chunk if checkpoint_every else None)
    path = save_policy(result.model, out / f"{name}.pt", sidecar_fields(config, training, result))
    from isgmt_data._atomic import write_bytes_atomic
    from isgmt_train.ego.plots import training_figure

    write_bytes_atomic(path.parent / "training.png",
                       training_figure(result.curve, title=f"{config.scheme.upper()} {config.scenario}"))
    if checkpoint_every:
        ck.save(None, {"settings": settings, "done": True})
    return path


def with_overrides(config: EgoTrainConfig, **changes: Any) -> EgoTrainConfig:
    """A copy of ``config`` with some fields changed (validated again)."""
    return replace(config, **changes)
