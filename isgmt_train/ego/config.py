"""Hyperparameters of one ego training run: one dataclass, a docstring per field (CleanRL style).

Defaults are sized for a small CPU box (2 cores): many batched worlds in one process,
a short rollout per world, large minibatches, torch on one thread (the simulator keeps
the other core busy; torch's spinning worker threads otherwise slow small matmuls down
by an order of magnitude, see ``benchmarks/bench_sim.py``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from isgmt_data.errors import InputError
from isgmt_train.ego.schemes import SCHEMES

__all__ = ["CRITIC_INPUTS", "EgoTrainConfig"]

#: Values of ``EgoTrainConfig.critic_input``: nothing extra, the episode's β, or its log w
#: (here, not in ``objective.py``, so that the config imports no torch).
CRITIC_INPUTS: tuple[str, ...] = ("none", "beta", "log_weight")


@dataclass(frozen=True)
class EgoTrainConfig:
    """One ego PPO training run (a scheme, a scenario, a naturalistic density, a seed)."""

    scheme: str = "gep"
    """Training scheme: ``gep`` (U(-1, 3), no weights), ``gis`` (U(-1, 3), weights
    p_nat/p_train), ``nep`` (p_train = p_nat) or ``ceis`` (Algorithm 1, see ``ceis.py``)."""

    scenario: str = "t-intersection"
    """Simulator scenario: ``t-intersection`` or ``roundabout``."""

    natural: str = "normal:1.5,0.5"
    """Naturalistic β density: a ``kde.pkl`` path or a spec such as ``normal:1.5,0.5``.
    The test density of CEIS's estimates; it also drives training weights and the CE
    searches unless ``natural_train`` / ``natural_eval`` are given."""

    natural_train: str | None = None
    """Density in the training weights ``p_nat/p_train`` (and of the NEP pre-training):
    the paper's KDE of the training recordings. None: ``natural``."""

    natural_eval: str | None = None
    """Density of CEIS's intermediate CE searches (the proposals its mixture is built
    from): the KDE of the evaluation recordings. None: ``natural``."""

    social: str = "default"
    """Social policy: ``default`` (the meta-policy shipped for the scenario, issue 11),
    ``scripted`` (the simulator's β-dependent scripted model) or the path of a trained
    one (:func:`isgmt_train.evaluation.policy_files.resolve_social`)."""

    timesteps: int = 10_000_000
    """Env steps of PPO training (summed over worlds; one step = 0.1 s simulated), the
    paper's 1e7 per policy. For CEIS: per round (round 1 includes the NEP pre-training)."""

    n_envs: int = 1024
    """Batched simulator worlds stepped together (SB3 ``num_envs``). 1024 amortises the
    per-call cost of the simulator and the policy (with minibatch 8192: 2.7x the env
    steps/s of 64 worlds with minibatch 1024, ``benchmarks/train_throughput.json``)."""

    seed: int = 0
    """Seeds torch, numpy, the simulator worlds and every β draw of the run."""

    learning_rate: float = 3e-4
    """Adam step size (linearly decayed to 0 over each training call when ``lr_decay``:
    every CEIS round starts again at this rate)."""

    lr_decay: bool = True
    """Linear decay of the learning rate (as in the authors' code)."""

    n_steps: int = 32
    """Rollout length per world between PPO updates (policy steps); a rollout is
    ``n_steps · n_envs`` env steps (32 768 by default)."""

    batch_size: int = 8192
    """PPO minibatch size (env steps)."""

    n_epochs: int = 2
    """PPO epochs per update (the update is most of a training step's time: 2 epochs give
    ~35-43k env steps/s of CPU time here, 4 give ~26k; the learned policies were the same
    at 1e6 steps, ``docs/training.md``)."""

    gamma: float = 0.99
    """Discount factor per policy step."""

    gae_lambda: float = 0.95
    """GAE λ."""

    clip_range: float = 0.2
    """PPO clip ε."""

    ent_coef: float = 0.01
    """Entropy bonus coefficient."""

    vf_coef: float = 0.5
    """Value loss coefficient."""

    max_grad_norm: float = 0.5
    """Gradient clipping (global L2 norm)."""

    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layer sizes of the policy and value networks."""

    normalize_advantage: bool = True
    """PPO's per-minibatch advantage normalisation (SB3's default). With importance
    weights a minibatch's scale is set by its heaviest episodes; False keeps the
    advantages in reward units (weighted). Compared in ``docs/training.md``."""

    critic_input: str = "none"
    """What the critic sees besides the ego observation: ``none``, ``beta`` (the episode's
    β) or ``log_weight`` (its log p_nat/p_train). The actor never sees it
    (``isgmt_train.ego.objective``). Compared in ``docs/training.md``."""

    weight_clip: float | None = None
    """Truncate every training weight at this value (a biased objective; the defensive
    mixture of ``defensive`` bounds them without bias). None: no truncation."""

    torch_threads: int = 1
    """torch intra-op threads (1 is fastest here, see the module docstring)."""

    time_limit: float = 50.0
    """Episode time limit [s] (the simulator's default, as in the authors' code)."""

    iterations: int = 3
    """CEIS only: K, the number of train → CE-evaluate rounds of Algorithm 1 (the paper's 3)."""

    ce_episodes: int = 1000
    """CEIS only: episodes per CE iteration during the evaluation step (the paper's 1000)."""

    ce_final_episodes: int = 5000
    """CEIS only: episodes from each round's final CE proposal, N_s (the paper's 5000):
    the round's estimate."""

    ce_sigma: float | str = 0.5
    """CEIS only: fixed standard deviation of the CE Gaussians (β units, the paper's 0.5),
    or ``"natural"``: the sd of the evaluation density ``p_eval`` (``natural_eval``, else
    ``natural``), the paper's width relative to its p_nat, as ``evaluate --sigma natural``."""

    pretrain_timesteps: int | None = None
    """CEIS only: env steps of the NEP pre-training whose CE search gives ``p_0`` (when no
    ``p0`` is given). They are part of round 1's ``timesteps``, not added to them.
    None: ``timesteps // 10``."""

    ce_max_iter: int = 10
    """CEIS only: at most this many CE iterations per evaluation."""

    min_success: float = 0.05
    """CEIS only: a proposal is 'unlearnable' in a round when the policy trained on it
    succeeds in fewer than this fraction of its episodes (raw rate)."""

    drop_after: int = 2
    """CEIS only: m, a proposal leaves p_k after it was unlearnable in this many rounds in
    a row ("after a few iterations" in the paper); a learnable round resets the count."""

    defensive: float = 0.1
    """CEIS only: α, the weight of the defensive p_nat component, in the training mixture
    p_k and in the CE proposals: every weight is ≤ 1/α. 0 turns it off."""

    warm_start: bool = True
    """CEIS only: iteration k continues training the policy of iteration k-1 (on p_{k-1})
    instead of starting from scratch."""

    eval_deterministic: bool = False
    """CEIS only: the CE evaluations and learnability checks act with the policy's most
    likely action instead of sampling it (seeded per episode; see
    :func:`isgmt_train.evaluation.rollout.policy_actor`)."""

    check_episodes: int = 200
    """CEIS only: episodes per earlier proposal to test whether the policy learned it."""

    out_dir: str = "runs/ego"
    """Folder of the outputs (``ego.pt`` + ``ego.json``; CEIS adds ``iter_<k>/`` and
    ``ceis.json``)."""

    sim_options: dict[str, Any] = field(default_factory=dict)
    """Extra :class:`~isgmt_train.sim.config.SimConfig` fields (misspellings refused)."""

    def __post_init__(self) -> None:
        scheme = str(self.scheme).lower()
        if scheme not in SCHEMES:
            raise InputError(f"unknown scheme {self.scheme!r}; use one of {', '.join(SCHEMES)}")
        object.__setattr__(self, "scheme", scheme)
        object.__setattr__(self, "net_arch", tuple(int(v) for v in self.net_arch))
        for name in ("timesteps", "n_envs", "n_steps", "batch_size", "n_epochs",
                     "torch_threads", "iterations", "ce_episodes", "ce_final_episodes",
                     "check_episodes", "drop_after"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(f"{name} must be an integer >= 1, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"seed must be an integer >= 0, got {self.seed!r}")
        pre = self.pretrain_timesteps
        if pre is not None and (isinstance(pre, bool) or not isinstance(pre, int)
                                or not 1 <= pre < self.timesteps):
            raise InputError(f"pretrain_timesteps must be an integer in [1, timesteps), got {pre!r}")
        if self.ce_max_iter < 0:
            raise InputError(f"ce_max_iter must be >= 0, got {self.ce_max_iter}")
        if isinstance(self.ce_sigma, str):
            if self.ce_sigma.strip().lower() != "natural":
                raise InputError(f"ce_sigma must be a finite number > 0 or 'natural', got {self.ce_sigma!r}")
            object.__setattr__(self, "ce_sigma", "natural")
        for name in ("learning_rate", "clip_range", "time_limit") + (
                () if self.ce_sigma == "natural" else ("ce_sigma",)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a finite number > 0, got {v!r}")
        for name in ("gamma", "gae_lambda", "min_success"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise InputError(f"{name} must lie in [0, 1], got {v!r}")
        if self.critic_input not in CRITIC_INPUTS:
            raise InputError(f"critic_input must be one of {', '.join(CRITIC_INPUTS)}, "
                             f"got {self.critic_input!r}")
        clip = self.weight_clip
        if clip is not None and (isinstance(clip, bool) or not isinstance(clip, (int, float))
                                 or not math.isfinite(clip) or clip <= 0):
            raise InputError(f"weight_clip must be a finite number > 0 or None, got {clip!r}")
        if not 0.0 <= self.defensive < 1.0:
            raise InputError(f"defensive must lie in [0, 1), got {self.defensive!r}")

    @property
    def pretrain_steps(self) -> int:
        """Env steps of CEIS's NEP pre-training (``pretrain_timesteps`` or a tenth of a
        round, at least 1)."""
        if self.pretrain_timesteps is not None:
            return self.pretrain_timesteps
        return max(1, self.timesteps // 10)

    @property
    def rollout_size(self) -> int:
        """Env steps per PPO update (``n_steps · n_envs``)."""
        return self.n_steps * self.n_envs

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (for sidecars and run names)."""
        d = asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d

    def run_name(self) -> str:
        """A name that says what ran, e.g. ``gep-t-intersection-s0-200k``."""
        k = self.timesteps
        steps = f"{k // 1000}k" if k % 1000 == 0 else str(k)
        return f"{self.scheme}-{self.scenario}-s{self.seed}-{steps}"
