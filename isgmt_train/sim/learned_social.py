"""Learned social policies in the simulator: a small MLP over the agents' observations.

A trained social policy (``isgmt-train social``, :mod:`isgmt_train.social`) is an MLP
from each social vehicle's observation (:func:`isgmt_train.sim.multiagent.agent_observations`,
which holds the vehicle's own β) to logits over the discrete target speeds
``SimConfig.social_speeds``. Here it runs batched over every *present* social slot of
every world in one numpy forward pass (float32, no torch: the simulator stays light and
single-threaded), and :func:`command_from_actions` turns the chosen speeds into the
step's :class:`~isgmt_train.sim.social.SocialCommand`.

Actions are *sampled* by default: one uniform per slot from the world's own
counter-based stream (:mod:`isgmt_train.sim._random`, salted so the draws never
coincide with the simulator's spawn draws) at the draw index ``(episode, step)``, so a
seed gives identical rollouts however the worlds are batched. The argmax
(``deterministic=True``, or a policy path ending in ``:argmax``, see
:func:`split_action_mode`) is available but is not the default: PPO trains π(a | s, β)
as a distribution, and the argmax of the shipped policies is the same action at almost
every β (``docs/social.md``, "Deterministic or sampled", measured by
``benchmarks/social_action_mode.py``).

The policy decides once per policy step (:meth:`LearnedSocial.decide`, called by
:func:`isgmt_train.sim.core.step`); with ``action_repeat > 1`` the same speeds hold over
the policy step's physics steps, as in the multi-agent training view.

File format: the weights-only policy files of :mod:`isgmt_train.weights` with
``kind="social"``; the sidecar's ``network`` entry is :func:`network_spec`'s dict and
the state dict holds ``layers.{i}.weight`` (out, in) and ``layers.{i}.bias`` for the
``len(hidden) + 1`` linear layers (the torch module's layout, ``torch.nn.Linear``).

The shipped policies, one meta-policy per scenario, lie in the package under
``isgmt_train/social/data/<scenario>/`` (:data:`SHIPPED_DIR`, :func:`default_social_path`),
produced by the committed command ``python benchmarks/social_defaults.py`` (fixed seed);
``--social default`` names them.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from isgmt_data.errors import InputError
from isgmt_train.sim import _kernels, _random
from isgmt_train.sim.config import normalise_scenario
from isgmt_train.sim.dynamics import FREE_GAP, leaders
from isgmt_train.sim.multiagent import AGENT_OBS_DIM, BASE_OBS_DIM, world_conflicts
from isgmt_train.sim.social import SocialCommand, command_from_actions
from isgmt_train.sim.state import WorldState

__all__ = ["SHIPPED_DIR", "default_social_path", "ACTION_MODES", "NETWORK_TYPE", "OBSERVATION_VERSION", "LearnedSocial", "action_uniforms", "load_social_policy",
           "network_spec", "present_observations", "social_policy_file", "softmax_sample", "split_action_mode"]

#: Suffixes of a policy path that choose the action mode (``PATH:argmax``); none: sampled.
ACTION_MODES = {"sampled": False, "argmax": True}
#: The sidecar's ``network["type"]`` of a social MLP.
NETWORK_TYPE = "social-mlp"
#: Which agent observation layout the network reads (bumped when ``agent_observations`` changes).
OBSERVATION_VERSION = 2
#: Salt of the social draws' keys: distinct from the world keys the spawn kernel uses.
_SALT = np.uint64(0x50C1A1AC7105EED5)


@njit(cache=True, nogil=True, error_model="numpy")
def _present_observations(valid, route, s, v, yaw, x, y, beta, gap, v_lead, lengths, zone_lo, zone_hi,
                          n_routes, conf, yields, R, vref, half, free_gap, out):  # pragma: no cover
    """Rows of :func:`agent_observations` for the present social slots, in row-major order.

    The same features as the numpy function (equal to float32 rounding), computed only
    where a vehicle is: the simulator's inference path, where a quarter to two thirds of
    the slots are empty and numpy's per-call overhead over all slots dominated.
    Returns the number of rows written.
    """
    n = 0
    n_w, n_v = valid.shape
    for w in range(n_w):
        ev, eyaw = v[w, 0], yaw[w, 0]
        evx_w, evy_w = ev * np.cos(eyaw), ev * np.sin(eyaw)
        enz = _kernels.next_zone(zone_lo, zone_hi, route[w, 0], s[w, 0], half)
        enz_f = min(max(max(enz, 0.0) / R, 0.0), 1.0)
        for i in range(1, n_v):
            if not valid[w, i]:
                continue
            c, sn = np.cos(yaw[w, i]), np.sin(yaw[w, i])
            dx, dy = x[w, 0] - x[w, i], y[w, 0] - y[w, i]
            evx, evy = evx_w - v[w, i] * c, evy_w - v[w, i] * sn
            nz = _kernels.next_zone(zone_lo, zone_hi, route[w, i], s[w, i], half)
            b = beta[w, i]
            g = gap[w, i]
            out[n, 0] = 1.0
            out[n, 1] = 0.0 if np.isnan(b) else b
            out[n, 2] = v[w, i] / vref
            out[n, 3] = s[w, i] / lengths[route[w, i]]
            out[n, 4] = min(max(max(nz, 0.0) / R, 0.0), 1.0)
            out[n, 5] = c
            out[n, 6] = sn
            out[n, 7] = (dx * c + dy * sn) / R
            out[n, 8] = (-dx * sn + dy * c) / R
            out[n, 9] = (evx * c + evy * sn) / vref
            out[n, 10] = (-evx * sn + evy * c) / vref
            out[n, 11] = enz_f
            out[n, 12] = min(g / R, 1.0) if g < free_gap else 1.0
            out[n, 13] = (v_lead[w, i] - v[w, i]) / vref if g < free_gap else 0.0
            world_conflicts(w, i, valid, route, s, v, n_routes, conf, yields, half, R, vref, out, n,
                            BASE_OBS_DIM)
            n += 1
    return n


#: Activation codes of :func:`_dense` (0: none, the logits layer).
_ACT_CODES = {"tanh": 1, "relu": 2}
# Eigen's float tanh: a 13/6 rational function on [-7.9053, 7.9053] (outside, ±1 to
# float32 precision), a few ulp from tanh; vectorisable, unlike libm's scalar tanhf.
_TANH_CLAMP = 7.90531110763549805
_TANH_A = (4.89352455891786e-03, 6.37261928875436e-04, 1.48572235717979e-05, 5.12229709037114e-08,
           -8.60467152213735e-11, 2.00018790482477e-13, -2.76076847742355e-16)
_TANH_B = (4.89352518554385e-03, 2.26843463243900e-03, 1.18534705686654e-04, 1.19825839466702e-06)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _tanh32(x):  # pragma: no cover
    """tanh of a float32 by the rational approximation above (float32 arithmetic)."""
    f = np.float32
    x = min(max(x, f(-_TANH_CLAMP)), f(_TANH_CLAMP))
    x2 = x * x
    p = f(_TANH_A[6])
    p = p * x2 + f(_TANH_A[5])
    p = p * x2 + f(_TANH_A[4])
    p = p * x2 + f(_TANH_A[3])
    p = p * x2 + f(_TANH_A[2])
    p = p * x2 + f(_TANH_A[1])
    p = p * x2 + f(_TANH_A[0])
    q = f(_TANH_B[3])
    q = q * x2 + f(_TANH_B[2])
    q = q * x2 + f(_TANH_B[1])
    q = q * x2 + f(_TANH_B[0])
    return x * p / q


#: Agents per block of the column-major MLP (:func:`_mlp_columns`): a block's activations
#: (width × block float32) stay in the L1 / L2 cache.
_MLP_BLOCK = 256


@njit(cache=True, nogil=True, error_model="numpy")
def _dense_columns(xt, w, b, act, out, nb, active, n_active):  # pragma: no cover
    """``out[:, :nb] = act(w @ xt[:, :nb] + b)`` for one block of agents in columns (float32).

    ``xt``: (in, block), ``w``: (out, in) (torch's layout), ``out``: (out, block). Only
    the inputs ``active[:n_active]`` (in increasing order) are read: the others are zero
    in this block (the T-intersection's conflict blocks always are), and adding zeros
    changes no sum. The innermost loop runs over the block's agents, contiguous and
    independent: it vectorises (AVX2: 8 agents per instruction) without reassociating
    any sum, so every agent's result is the same whatever the batch. ``act``: 0 none, 1
    tanh (:func:`_tanh32`), 2 relu.
    """
    n4 = n_active - n_active % 4
    for j in range(w.shape[0]):
        row = out[j]
        bj = b[j]
        for c in range(nb):
            row[c] = bj
        # four inputs per pass over the block: a quarter of the loads and stores of ``row``;
        # ``((row + a) + b) + ...`` is the order of one input at a time, so the sums are unchanged
        for q in range(0, n4, 4):
            i0, i1, i2, i3 = active[q], active[q + 1], active[q + 2], active[q + 3]
            w0, w1, w2, w3 = w[j, i0], w[j, i1], w[j, i2], w[j, i3]
            x0, x1, x2, x3 = xt[i0], xt[i1], xt[i2], xt[i3]
            for c in range(nb):
                row[c] = row[c] + w0 * x0[c] + w1 * x1[c] + w2 * x2[c] + w3 * x3[c]
        for q in range(n4, n_active):
            i = active[q]
            wji = w[j, i]
            xr = xt[i]
            for c in range(nb):
                row[c] += wji * xr[c]
        if act == 1:
            for c in range(nb):
                row[c] = _tanh32(row[c])
        elif act == 2:
            for c in range(nb):
                row[c] = max(row[c], np.float32(0.0))


@njit(cache=True, nogil=True, error_model="numpy")
def _mlp_columns(x, wflat, layout, act, block, out):  # pragma: no cover
    """Logits ``out`` (n, n_actions) of the MLP packed in ``wflat`` for the rows of ``x`` (n, in).

    ``layout`` (n_layers, 4) int64: per linear layer the offsets of its weight (out, in)
    and bias in ``wflat`` and its in / out widths. Hidden layers use ``act``; the last
    layer none. The agents go through in blocks of ``block`` columns (transposed once
    here): a compiled loop instead of numpy's matmul, whose BLAS threads cost more than
    they gave on this shared 2-core machine, and instead of row-by-row loops, which do
    not vectorise over the 32 outputs of a layer as well as over the agents. Input
    features that are zero for every agent of a block are skipped.
    """
    n, d = x.shape
    n_layers = layout.shape[0]
    width = d
    for li in range(n_layers):
        width = max(width, layout[li, 3])
    a = np.empty((width, block), np.float32)
    bbuf = np.empty((width, block), np.float32)
    every = np.arange(width)
    active = np.empty(d, np.int64)
    for lo in range(0, n, block):
        nb = min(block, n - lo)
        for c in range(nb):
            for i in range(d):
                a[i, c] = x[lo + c, i]
        n_active = 0
        for i in range(d):
            nonzero = False
            for c in range(nb):
                if a[i, c] != 0.0:
                    nonzero = True
                    break
            if nonzero:
                active[n_active] = i
                n_active += 1
        src, dst = a, bbuf
        for li in range(n_layers):
            wo, bo, n_in, n_out = layout[li, 0], layout[li, 1], layout[li, 2], layout[li, 3]
            w = wflat[wo:wo + n_in * n_out].reshape((n_out, n_in))
            _dense_columns(src, w, wflat[bo:bo + n_out], act if li < n_layers - 1 else 0, dst, nb,
                           active if li == 0 else every, n_active if li == 0 else n_in)
            src, dst = dst, src
        n_act = layout[n_layers - 1, 3]
        for c in range(nb):
            for j in range(n_act):
                out[lo + c, j] = src[j, c]


def present_observations(state: WorldState) -> np.ndarray:
    """``agent_observations(state)[state.valid[:, 1:]]`` (float32, shape (n_present, AGENT_OBS_DIM)).

    Compiled and over the present slots only (see :func:`_present_observations`).
    """
    cfg, lay = state.config, state.layout
    gap, v_lead = leaders(state, cfg.vehicle_length)
    out = np.empty((int(state.valid[:, 1:].sum()), AGENT_OBS_DIM), np.float32)
    _present_observations(state.valid, state.route, state.s, state.v, state.yaw, state.x, state.y, state.beta,
                          gap, v_lead, lay.lengths, lay.zone_lo, lay.zone_hi, lay.n_routes,
                          lay.stacked["conf"], lay.stacked["conf_yields"], float(cfg.obs_range),
                          float(lay.v_ref), 0.5 * cfg.vehicle_length, float(FREE_GAP), out)
    return out


def network_spec(hidden: Sequence[int], n_actions: int, activation: str = "tanh",
                 sample_block_steps: int = 1) -> dict[str, Any]:
    """The sidecar ``network`` entry of a social MLP.

    Parameters
    ----------
    hidden : sequence of int
        Hidden layer widths.
    n_actions : int
        Number of discrete target speeds (``len(SimConfig.social_speeds)``).
    activation : {"tanh", "relu"}
    sample_block_steps : int
        Policy steps that share one sampling uniform per vehicle (:func:`action_uniforms`):
        the policy was trained with this temporally coherent sampling and is run with it.
    """
    return {"type": NETWORK_TYPE, "obs_dim": AGENT_OBS_DIM, "observation_version": OBSERVATION_VERSION,
            "hidden": [int(h) for h in hidden], "n_actions": int(n_actions), "activation": activation,
            "sample_block_steps": int(sample_block_steps)}


def action_uniforms(state: WorldState, block: int = 1) -> np.ndarray:
    """The sampling uniforms of the social slots, shape (n_worlds, n_social), from the world streams.

    Parameters
    ----------
    state : WorldState
    block : int
        Consecutive policy steps ``t // block`` of an episode share their uniforms, so a
        sampled action is drawn at the same quantile of π(·|s_t, β) for ``block`` steps
        (0.1 s each): exploration that holds a choice (brake, go) long enough to change
        what happens, where independent draws every 0.1 s average out (docs/social.md,
        "Coherent sampling"). The training rollouts and the simulator draw the same numbers.
    """
    t = state.t if block == 1 else state.t // int(block)
    return _random.step_uniforms(state.key, state.episode, t, _SALT, state.n_vehicles - 1)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _softmax_draw(logits, r, u, cdf):  # pragma: no cover
    """Inverse-CDF draw from ``softmax(logits[r])`` with the uniform ``u`` (float32 CDF in ``cdf``)."""
    k = logits.shape[1]
    top = logits[r, 0]
    for j in range(1, k):
        top = max(top, logits[r, j])
    acc = np.float32(0.0)
    for j in range(k):
        acc += np.exp(logits[r, j] - top)
        cdf[j] = acc
    thresh = u * cdf[k - 1]
    a = 0
    for j in range(k):
        a += cdf[j] < thresh
    return min(a, k - 1)


@njit(cache=True, nogil=True, error_model="numpy")
def _softmax_rows(logits, u, out):  # pragma: no cover
    """Inverse-CDF draws from ``softmax(logits[r])`` with ``u[r]`` into ``out[r]`` (float32 CDF)."""
    cdf = np.empty(logits.shape[1], np.float32)
    for r in range(logits.shape[0]):
        out[r] = _softmax_draw(logits, r, u[r], cdf)


@njit(cache=True, nogil=True, error_model="numpy")
def _scatter_present(valid, logits, u, sample, out):  # pragma: no cover
    """Actions of the present social slots (row-major, as :func:`_present_observations`) into ``out``.

    ``sample``: inverse-CDF draws with the slots' uniforms ``u`` (n_worlds, n_social);
    else the argmax (first of equal logits, as ``numpy.argmax``).
    """
    n_w, n_v = valid.shape
    k = logits.shape[1]
    cdf = np.empty(k, np.float32)
    n = 0
    for w in range(n_w):
        for i in range(1, n_v):
            if not valid[w, i]:
                out[w, i - 1] = 0
                continue
            if sample:
                out[w, i - 1] = _softmax_draw(logits, n, u[w, i - 1], cdf)
            else:
                best = 0
                for j in range(1, k):
                    if logits[n, j] > logits[n, best]:
                        best = j
                out[w, i - 1] = best
            n += 1


def softmax_sample(logits: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Inverse-CDF draw from ``softmax(logits)`` row by row with the uniforms ``u``.

    Parameters
    ----------
    logits : ndarray of shape (n, k)
    u : ndarray of shape (n,), uniforms in [0, 1)

    Returns
    -------
    ndarray of shape (n,), int64
    """
    out = np.empty(len(logits), np.int64)
    _softmax_rows(np.ascontiguousarray(logits, np.float32), np.ascontiguousarray(u, np.float64), out)
    return out


class LearnedSocial:
    """A social MLP acting for every present social slot of every world.

    Parameters
    ----------
    layers : sequence of (W, b)
        Weights ``W`` of shape (out, in) and biases ``b`` (out,) of the linear layers, the
        last one giving the logits.
    network : mapping
        The :func:`network_spec` dict the layers follow.
    deterministic : bool
        Argmax actions; False (default) samples from the world streams.
    meta : mapping, optional
        The policy file's sidecar (provenance; ``content_sha256`` names the policy).
    """

    def __init__(self, layers: Sequence[tuple[np.ndarray, np.ndarray]], network: Mapping[str, Any],
                 *, deterministic: bool = False, meta: Mapping[str, Any] | None = None) -> None:
        act = network.get("activation")
        if act not in _ACT_CODES:
            raise InputError(f"social policy network: unknown activation {act!r}; expected one of "
                             f"{sorted(_ACT_CODES)}")
        self.weights = [(np.ascontiguousarray(w, np.float32), np.ascontiguousarray(b, np.float32))
                        for w, b in layers]  # (out, in), (out,): torch's layout
        # one flat float32 buffer for the compiled forward pass (:func:`_mlp_columns`)
        parts, rows, off = [], [], 0
        for w, b in self.weights:
            rows.append((off, off + w.size, w.shape[1], w.shape[0]))
            parts += [w.ravel(), b]
            off += w.size + b.size
        self._flat = np.concatenate(parts).astype(np.float32)
        self._layout = np.asarray(rows, np.int64)
        self.network = dict(network)
        self.n_actions = int(network["n_actions"])
        self.deterministic = bool(deterministic)
        # files written before coherent sampling were trained with one uniform per step
        self.sample_block = int(network.get("sample_block_steps", 1))
        if self.sample_block < 1:
            raise InputError(f"social policy network: sample_block_steps must be >= 1, got {self.sample_block}")
        self.meta = dict(meta or {})
        self._act = _ACT_CODES[act]

    @property
    def content_sha256(self) -> str | None:
        """The policy file's content hash (None for a policy built in memory)."""
        return self.meta.get("content_sha256")

    def logits(self, obs: np.ndarray) -> np.ndarray:
        """Action logits of shape (n, n_actions), float32, for observations (n, AGENT_OBS_DIM)."""
        x = np.ascontiguousarray(obs, np.float32)
        out = np.empty((len(x), self.n_actions), np.float32)
        _mlp_columns(x, self._flat, self._layout, self._act, _MLP_BLOCK, out)
        return out

    def decide(self, state: WorldState) -> np.ndarray:
        """Speed action indices of shape (n_worlds, n_social), int64 (0 for empty slots).

        Only the present slots are evaluated; sampled actions draw from the world
        streams at ``(episode, step)`` (see the module docstring).
        """
        n_speeds = len(state.config.social_speeds)
        if n_speeds != self.n_actions:
            raise InputError(f"social policy has {self.n_actions} speed actions but the simulator "
                             f"config has {n_speeds} social_speeds; use the config it was trained with")
        out = np.zeros((state.n_worlds, state.n_vehicles - 1), np.int64)
        obs = present_observations(state)
        if not len(obs):
            return out
        logits = self.logits(obs)
        u = self.uniforms(state) if not self.deterministic else np.empty((1, 1))
        _scatter_present(state.valid, logits, u, not self.deterministic, out)
        return out

    def uniforms(self, state: WorldState) -> np.ndarray:
        """One uniform per social slot, shape (n_worlds, n_social): :func:`action_uniforms` with the policy's block."""
        return action_uniforms(state, self.sample_block)

    def __call__(self, state: WorldState) -> SocialCommand:
        """The step's command (the social-policy signature ``state -> SocialCommand``)."""
        return command_from_actions(state, self.decide(state))

    def __repr__(self) -> str:
        h = self.content_sha256
        return (f"LearnedSocial(hidden={self.network.get('hidden')}, "
                f"deterministic={self.deterministic}{', ' + h[:12] if h else ''})")


def _layers_from_state(state_dict: Mapping[str, Any], network: Mapping[str, Any], label: str):
    """The (W, b) pairs of a social MLP's state dict, checked against its network entry."""
    try:
        hidden = [int(h) for h in network["hidden"]]
        obs_dim, n_act = int(network["obs_dim"]), int(network["n_actions"])
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{label}: its network entry lacks hidden / obs_dim / n_actions") from None
    if network.get("type") != NETWORK_TYPE:
        raise InputError(f"{label}: network type {network.get('type')!r} is not a social MLP ({NETWORK_TYPE!r})")
    if obs_dim != AGENT_OBS_DIM or network.get("observation_version") != OBSERVATION_VERSION:
        raise InputError(f"{label}: trained on agent observations of size {obs_dim} (version "
                         f"{network.get('observation_version')}), this simulator has {AGENT_OBS_DIM} "
                         f"(version {OBSERVATION_VERSION}); retrain it with 'isgmt-train social'")
    sizes = [obs_dim, *hidden, n_act]
    layers = []
    for k in range(len(sizes) - 1):
        wk, bk = f"layers.{k}.weight", f"layers.{k}.bias"
        if wk not in state_dict or bk not in state_dict:
            raise InputError(f"{label}: weights lack {wk} / {bk}; not a social MLP state dict")
        w = state_dict[wk].detach().cpu().numpy() if hasattr(state_dict[wk], "detach") else np.asarray(state_dict[wk])
        b = state_dict[bk].detach().cpu().numpy() if hasattr(state_dict[bk], "detach") else np.asarray(state_dict[bk])
        if w.shape != (sizes[k + 1], sizes[k]) or b.shape != (sizes[k + 1],):
            raise InputError(f"{label}: {wk} has shape {w.shape}, the network entry implies "
                             f"{(sizes[k + 1], sizes[k])}")
        if not (np.isfinite(w).all() and np.isfinite(b).all()):
            raise InputError(f"{label}: {wk} holds NaN or inf")
        layers.append((w, b))
    return layers


def split_action_mode(spec: str | os.PathLike[str]) -> tuple[Path, bool | None]:
    """A social-policy argument split into its path and action mode.

    ``"runs/s/social.pt:argmax"`` -> ``(Path("runs/s/social.pt"), True)``; ``":sampled"``
    -> False; no suffix (or a path that exists as given) -> ``(path, None)``: the default,
    sampled.
    """
    text = os.fspath(spec)
    head, sep, mode = text.rpartition(":")
    if sep and mode in ACTION_MODES and not Path(text).exists():
        return Path(head), ACTION_MODES[mode]
    return Path(text), None


def social_policy_file(path: str | os.PathLike[str]) -> Path:
    """The ``.pt`` file a social-policy argument names: the path, or ``social.pt`` in a folder.

    An action-mode suffix (:func:`split_action_mode`) is dropped.
    """
    p = split_action_mode(path)[0]
    return p / "social.pt" if p.is_dir() else p


def load_social_policy(path: str | os.PathLike[str], *, deterministic: bool | None = None) -> LearnedSocial:
    """Read a social policy file (``social.pt`` + ``social.json``) for the simulator.

    Parameters
    ----------
    path : path-like
        The ``.pt`` file, or a folder holding ``social.pt``; ``:argmax`` / ``:sampled``
        appended chooses the action mode.
    deterministic : bool, optional
        Argmax actions (True) or sampled from the world streams (False); overrides the
        path's suffix. Default: the suffix, else sampled.

    Returns
    -------
    LearnedSocial

    Raises
    ------
    MissingInputError
        No such file or no sidecar.
    InputError
        Not an isgmt social policy (foreign, corrupt, another kind, another observation
        layout).
    """
    from isgmt_train.weights import load_weights

    mode = split_action_mode(path)[1]
    if deterministic is None:
        deterministic = bool(mode)
    p = social_policy_file(path)
    state, meta = load_weights(p, kind="social")
    layers = _layers_from_state(state, meta["network"], f"social policy {p}")
    return LearnedSocial(layers, meta["network"], deterministic=deterministic, meta=meta)


#: Folder of the shipped social policies (package data of :mod:`isgmt_train.social`).
SHIPPED_DIR = Path(__file__).resolve().parents[1] / "social" / "data"


def default_social_path(scenario: str) -> Path | None:
    """The shipped ``social.pt`` of ``scenario``, or None when none is shipped."""
    p = SHIPPED_DIR / normalise_scenario(scenario) / "social.pt"
    return p if p.is_file() else None
