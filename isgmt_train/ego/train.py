"""Train one ego policy with SB3 PPO on the batched simulator (GEP, GIS, NEP, one CEIS round).

Read top to bottom like CleanRL's ``ppo.py``: a seeding block, the environment (β drawn
from the scheme's training distribution, rewards weighted by ``p_nat/p_train``), the PPO
model, ``learn``, then an atomic save of ``ego.zip`` and its JSON sidecar (SPEC §5).
"""

from __future__ import annotations

import io
import json
import os
import random
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from isgmt_data._atomic import atomic_path
from isgmt_data.errors import InputError, MissingInputError
from isgmt_data.provenance import json_default, package_version
from isgmt_train.ego.config import EgoTrainConfig

__all__ = [
    "SIDECAR_SCHEMA",
    "TrainResult",
    "load_policy",
    "resolve_social",
    "save_policy",
    "subseed",
    "train_ego",
    "train_model",
]

#: Version of the policy sidecar layout (``ego.json``).
SIDECAR_SCHEMA = 1

Progress = Callable[[int, int], None]


def subseed(seed: int, *keys: int) -> int:
    """A 31-bit seed derived from the run seed and integer keys (iteration, purpose).

    31 bits because SB3 seeds numpy's legacy global generator, which takes < 2**32.
    """
    state = np.random.SeedSequence([int(seed), *map(int, keys)]).generate_state(1, np.uint32)
    return int(state[0] >> np.uint32(1))


def resolve_social(social: str | os.PathLike[str] | None) -> Any:
    """The simulator's ``social`` argument for ``--social``.

    ``"scripted"`` (or None) is the simulator's β-dependent scripted model. A path must
    exist; loading it needs ``isgmt_train.social.load_social_policy``, which is not built
    yet, so a path is refused with a message saying so.

    Raises
    ------
    MissingInputError
        The path does not exist.
    InputError
        A trained social policy was given (not supported yet).
    """
    if social is None or str(social).strip().lower() == "scripted":
        return "scripted"
    path = Path(social)
    if not path.exists():
        raise MissingInputError(
            f"--social {social}: no such file; pass 'scripted' or the path of a trained social policy"
        )
    try:
        from isgmt_train.social import load_social_policy  # type: ignore[attr-defined]
    except ImportError:
        raise InputError(
            f"--social {social}: trained social policies are not built yet "
            "('isgmt-train social' is pending); use --social scripted"
        ) from None
    return load_social_policy(path)


class TrainResult:
    """What :func:`train_model` hands back: the model, throughput and training outcomes.

    Attributes
    ----------
    model : stable_baselines3.PPO
    steps : int
        Env steps learned in this call.
    wall_s : float
        Wall time of ``learn`` [s].
    outcomes : dict of str to int
        Episodes that ended during training, per outcome.
    mean_return : float
        Mean raw (unweighted) ego return of those episodes (nan if none ended).
    """

    def __init__(self, model: Any, steps: int, wall_s: float, outcomes: dict[str, int],
                 mean_return: float) -> None:
        self.model = model
        self.steps = steps
        self.wall_s = wall_s
        self.outcomes = outcomes
        self.mean_return = mean_return

    @property
    def steps_per_s(self) -> float:
        """Training throughput [env steps / s], simulation + PPO updates."""
        return self.steps / self.wall_s if self.wall_s > 0 else float("nan")


def _callback(total: int, progress: Progress | None):
    from stable_baselines3.common.callbacks import BaseCallback

    class _Track(BaseCallback):
        """Counts episode outcomes and reports progress (no per-world work per step)."""

        def __init__(self) -> None:
            super().__init__()
            self.outcomes = {"success": 0, "collision": 0, "timeout": 0}
            self.ret_sum = 0.0
            self.n_ep = 0
            self._start = 0

        def _on_training_start(self) -> None:
            self._start = self.model.num_timesteps

        def _on_step(self) -> bool:
            dones = self.locals["dones"]
            if dones.any():
                infos = self.locals["infos"]
                for w in np.flatnonzero(dones):
                    self.outcomes[infos[w]["outcome"]] += 1
                    self.ret_sum += infos[w]["episode"]["r"]
                    self.n_ep += 1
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
    ImportanceWeightedReward
        Over an ``Sb3VecEnv`` of ``config.n_envs`` worlds (weights 1 for GEP and NEP).
    """
    from isgmt_train.ego.weighting import ImportanceWeightedReward
    from isgmt_train.sim.sb3 import make_sb3_env

    opts = dict(config.sim_options)
    opts.setdefault("time_limit", config.time_limit)
    env = make_sb3_env(config.scenario, num_envs=config.n_envs, seed=seed, beta=training,
                       social=social, **opts)
    return ImportanceWeightedReward(env, training)


def _new_model(config: EgoTrainConfig, env: Any, seed: int):
    from stable_baselines3 import PPO

    lr = config.learning_rate
    schedule = (lambda remaining: lr * remaining) if config.lr_decay else lr
    return PPO(
        "MlpPolicy", env,
        learning_rate=schedule, n_steps=config.n_steps,
        batch_size=min(config.batch_size, config.rollout_size), n_epochs=config.n_epochs,
        gamma=config.gamma, gae_lambda=config.gae_lambda, clip_range=config.clip_range,
        ent_coef=config.ent_coef, vf_coef=config.vf_coef, max_grad_norm=config.max_grad_norm,
        policy_kwargs={"net_arch": list(config.net_arch)}, seed=seed, device="cpu", verbose=0,
    )


def train_model(config: EgoTrainConfig, training: Any, *, seed: int | None = None,
                model: Any = None, progress: Progress | None = None,
                social: Any = "scripted") -> TrainResult:
    """Run PPO for ``config.timesteps`` env steps on β ~ ``training``.

    Parameters
    ----------
    config : EgoTrainConfig
    training : TrainingDistribution
    seed : int, optional
        Seed of torch, numpy and the simulator (default ``config.seed``).
    model : stable_baselines3.PPO, optional
        Continue training this model on the new distribution (CEIS warm start).
    progress : callable ``(done_steps, total_steps) -> None``, optional
    social : "scripted" or callable

    Returns
    -------
    TrainResult
    """
    import torch

    # ---- seeding: every random draw of the run follows from one seed -------------------
    seed = config.seed if seed is None else int(seed)
    random.seed(seed)
    np.random.seed(seed % (1 << 32))
    torch.manual_seed(seed)
    torch.set_num_threads(config.torch_threads)

    env = make_env(config, training, seed, social)
    if model is None:
        model = _new_model(config, env, seed)
        fresh = True
    else:
        model.set_env(env)
        model.set_random_seed(seed)
        fresh = False
    cb = _callback(config.timesteps, progress)
    start = model.num_timesteps
    t0 = time.perf_counter()
    model.learn(total_timesteps=config.timesteps, callback=cb, reset_num_timesteps=fresh,
                progress_bar=False)
    wall = time.perf_counter() - t0
    if progress is not None:
        progress(config.timesteps, config.timesteps)
    mean_ret = cb.ret_sum / cb.n_ep if cb.n_ep else float("nan")
    return TrainResult(model, model.num_timesteps - start, wall, dict(cb.outcomes), mean_ret)


def _finite(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def save_policy(model: Any, path: str | os.PathLike[str], sidecar: dict[str, Any]) -> Path:
    """Save ``model`` to ``path`` (``.zip``) and ``sidecar`` beside it (``.json``), atomically.

    Both files are written to temporaries first and renamed only when both are complete,
    so an interrupted save leaves any previous policy intact.

    Returns
    -------
    Path
        The ``.zip`` path.
    """
    path = Path(path)
    if path.suffix != ".zip":
        path = path.with_suffix(".zip")
    buf = io.BytesIO()
    model.save(buf)
    text = json.dumps(sidecar, indent=2, default=json_default, allow_nan=False)
    with atomic_path(path) as tmp_zip, atomic_path(path.with_suffix(".json")) as tmp_json:
        tmp_zip.write_bytes(buf.getvalue())
        tmp_json.write_text(text, encoding="utf-8")
    return path


def sidecar_fields(config: EgoTrainConfig, training: Any, result: TrainResult,
                   steps_total: int | None = None, **extra: Any) -> dict[str, Any]:
    """The policy sidecar (SPEC §5): scenario, training distribution, seed, steps, version."""
    opts = dict(config.sim_options)
    opts.setdefault("time_limit", config.time_limit)
    return {
        "schema": SIDECAR_SCHEMA,
        "kind": "isgmt ego policy (stable-baselines3 PPO)",
        "scheme": config.scheme,
        "scenario": config.scenario,
        "natural": config.natural,
        "social": config.social,
        "training_distribution": training.describe(),
        "seed": config.seed,
        "steps": int(steps_total if steps_total is not None else result.steps),
        "package_version": package_version(),
        "wall_time_s": round(result.wall_s, 3),
        "steps_per_s": _finite(result.steps_per_s),
        "sim_options": opts,
        "train_outcomes": result.outcomes,
        "train_mean_return": _finite(result.mean_return),
        "config": config.to_dict(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        **extra,
    }


def train_ego(config: EgoTrainConfig, progress: Progress | None = None, *,
              training: Any = None, name: str = "ego") -> Path:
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
        File stem: ``<out_dir>/<name>.zip`` and ``<name>.json``.

    Returns
    -------
    Path
        The saved ``.zip``.
    """
    from isgmt_data.density import load_density
    from isgmt_train.evaluation import make_training_distribution

    social = resolve_social(config.social)
    p_nat = load_density(config.natural)
    if training is None:
        if config.scheme == "ceis":
            training = make_training_distribution("ceis", p_nat, proposals=[p_nat])
        else:
            training = make_training_distribution(config.scheme, p_nat)
    result = train_model(config, training, progress=progress, social=social)
    return save_policy(result.model, Path(config.out_dir) / f"{name}.zip",
                       sidecar_fields(config, training, result))


def load_policy(path: str | os.PathLike[str]) -> tuple[Any, dict[str, Any]]:
    """Load an ego policy ``.zip`` and its sidecar.

    Parameters
    ----------
    path : path-like
        The ``.zip`` or a folder holding ``ego.zip``.

    Returns
    -------
    (model, sidecar) : (stable_baselines3.PPO, dict)

    Raises
    ------
    MissingInputError
        No such file, or its ``.json`` sidecar is missing.
    InputError
        Not a readable SB3 policy, or a sidecar of a newer schema.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "ego.zip"
    if not p.is_file():
        raise MissingInputError(f"ego policy {path} not found; train one with 'isgmt-train gep|gis|nep|ceis'")
    side = p.with_suffix(".json")
    if not side.is_file():
        raise MissingInputError(f"ego policy {p} has no sidecar {side.name}; it was not saved by isgmt-train")
    try:
        meta = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"sidecar {side}: not valid JSON ({exc})") from None
    if not isinstance(meta, dict) or int(meta.get("schema", 0)) > SIDECAR_SCHEMA:
        raise InputError(f"sidecar {side}: schema {meta.get('schema') if isinstance(meta, dict) else '?'} "
                         f"is newer than this isgmt ({SIDECAR_SCHEMA}); upgrade isgmt to read it")
    from stable_baselines3 import PPO

    try:
        model = PPO.load(p, device="cpu")
    except Exception as exc:  # SB3 raises many kinds (zip, pickle, key) for a bad file
        raise InputError(f"ego policy {p}: not a readable stable-baselines3 PPO file ({type(exc).__name__})") from None
    return model, meta


def with_overrides(config: EgoTrainConfig, **changes: Any) -> EgoTrainConfig:
    """A copy of ``config`` with some fields changed (validated again)."""
    return replace(config, **changes)
