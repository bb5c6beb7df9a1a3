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

__all__ = ["EgoTrainConfig"]


@dataclass(frozen=True)
class EgoTrainConfig:
    """One ego PPO training run (a scheme, a scenario, a naturalistic density, a seed)."""

    scheme: str = "gep"
    """Training scheme: ``gep`` (U(-1, 3), no weights), ``gis`` (U(-1, 3), weights
    p_nat/p_train), ``nep`` (p_train = p_nat) or ``ceis`` (Algorithm 1, see ``ceis.py``)."""

    scenario: str = "t-intersection"
    """Simulator scenario: ``t-intersection`` or ``roundabout``."""

    natural: str = "normal:1.5,0.5"
    """Naturalistic β density: a ``kde.pkl`` path or a spec such as ``normal:1.5,0.5``."""

    social: str = "scripted"
    """Social policy: ``scripted`` (the simulator's β-dependent model) or a policy path
    (trained social policies are not built yet, see ``train.resolve_social``)."""

    timesteps: int = 200_000
    """Env steps of PPO training (summed over worlds; one step = 0.1 s simulated).
    For CEIS: per iteration."""

    n_envs: int = 64
    """Batched simulator worlds stepped together (SB3 ``num_envs``)."""

    seed: int = 0
    """Seeds torch, numpy, the simulator worlds and every β draw of the run."""

    learning_rate: float = 3e-4
    """Adam step size (linearly decayed to 0 over the run when ``lr_decay``)."""

    lr_decay: bool = True
    """Linear decay of the learning rate (as in the authors' code)."""

    n_steps: int = 64
    """Rollout length per world between PPO updates (policy steps)."""

    batch_size: int = 1024
    """PPO minibatch size (env steps)."""

    n_epochs: int = 4
    """PPO epochs per update."""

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

    torch_threads: int = 1
    """torch intra-op threads (1 is fastest here, see the module docstring)."""

    time_limit: float = 50.0
    """Episode time limit [s] (the simulator's default, as in the authors' code)."""

    iterations: int = 1
    """CEIS only: K, the number of train → CE-evaluate rounds of Algorithm 1."""

    ce_episodes: int = 1000
    """CEIS only: episodes per CE iteration during the evaluation step."""

    ce_final_episodes: int = 1000
    """CEIS only: episodes from the final CE proposal (the learnability check)."""

    ce_max_iter: int = 10
    """CEIS only: at most this many CE iterations per evaluation."""

    min_success: float = 0.05
    """CEIS only: a proposal is 'unlearnable' (filtered from p_k) when the policy trained
    on it succeeds in fewer than this fraction of its episodes (raw rate)."""

    defensive: float = 0.0
    """CEIS only: weight of a defensive p_nat component in p_k (bounds weights by 1/α)."""

    warm_start: bool = True
    """CEIS only: iteration k continues training the policy of iteration k-1 (on p_{k-1})
    instead of starting from scratch."""

    check_episodes: int = 200
    """CEIS only: episodes per earlier proposal to test whether the policy learned it."""

    out_dir: str = "runs/ego"
    """Folder of the outputs (``ego.zip`` + ``ego.json``; CEIS adds ``iter_<k>/`` and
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
                     "check_episodes"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(f"{name} must be an integer >= 1, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"seed must be an integer >= 0, got {self.seed!r}")
        if self.ce_max_iter < 0:
            raise InputError(f"ce_max_iter must be >= 0, got {self.ce_max_iter}")
        for name in ("learning_rate", "clip_range", "time_limit"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a finite number > 0, got {v!r}")
        for name in ("gamma", "gae_lambda", "min_success"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise InputError(f"{name} must lie in [0, 1], got {v!r}")
        if not 0.0 <= self.defensive < 1.0:
            raise InputError(f"defensive must lie in [0, 1), got {self.defensive!r}")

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
