"""Ego policy files as plain data: ``ego.pt`` (weights) + ``ego.json`` (sidecar), never a pickle.

Every stage that writes or reads a trained ego policy goes through here: ego training
saves with :func:`save_policy`, evaluation loads with :func:`load_policy`, and
``--social`` arguments are resolved by :func:`resolve_social`. The files are written and
read by :mod:`isgmt_train.weights` (kind ``"ego"``): the policy network's state dict,
read back with ``torch.load(weights_only=True)``, and a JSON sidecar whose ``network``
entry says how to rebuild the SB3 ``ActorCriticPolicy`` (spaces, ``net_arch``,
activation). Loading never unpickles an object, so a shared policy cannot run code.

SB3 ``.zip`` files made elsewhere are refused by :func:`load_policy`; :func:`import_sb3`
(``isgmt-train import-sb3``) converts one explicitly. It reads only the zip's
``policy.pth`` (weights-only) and never the pickled ``data`` member, so it cannot run the
file's code either; the network layout it cannot read from the weights (the activation)
is an argument, which is why it warns.

The module sits at the evaluation level, below the training stages, so the ego and the
social stage share it without importing each other.
"""

from __future__ import annotations

import io
import os
import warnings
import zipfile
from pathlib import Path
from typing import Any

from isgmt_data.errors import InputError, MissingInputError

__all__ = ["ACTIVATIONS", "DEFAULT_SOCIAL", "POLICY_KIND", "build_policy", "import_sb3", "load_policy", "policy_network",
           "resolve_social", "save_policy", "social_record"]

#: ``kind`` of ego policy files in :mod:`isgmt_train.weights`.
POLICY_KIND = "ego"
#: Activation names of the ``network`` entry and the torch modules they rebuild.
ACTIVATIONS = ("tanh", "relu", "elu", "leakyrelu", "silu", "gelu")
_TORCH_ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leakyrelu": "LeakyReLU",
                      "silu": "SiLU", "gelu": "GELU"}


def _space_doc(space: Any) -> dict[str, Any]:
    """A gymnasium space as JSON (Box and Discrete: what the simulator has)."""
    import numpy as np
    from gymnasium import spaces

    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, spaces.Box):
        low, high = np.asarray(space.low, np.float64), np.asarray(space.high, np.float64)
        if not (np.isfinite(low).all() and np.isfinite(high).all()):
            raise ValueError("observation bounds must be finite to be written as JSON")
        # a uniform bound is one number; otherwise one per entry
        same = low.min() == low.max() and high.min() == high.max()
        return {"type": "Box", "shape": list(space.shape), "dtype": str(space.dtype),
                "low": float(low.flat[0]) if same else low.tolist(),
                "high": float(high.flat[0]) if same else high.tolist()}
    raise ValueError(f"policy spaces must be Box or Discrete, got {type(space).__name__}")


def _space(doc: Any, where: str) -> Any:
    import numpy as np
    from gymnasium import spaces

    try:
        if doc["type"] == "Discrete":
            return spaces.Discrete(int(doc["n"]), start=int(doc.get("start", 0)))
        if doc["type"] == "Box":
            shape = tuple(int(v) for v in doc["shape"])
            dtype = np.dtype(doc["dtype"])
            # a uniform bound was written as one number: broadcast it to the shape
            low = np.broadcast_to(np.asarray(doc["low"], dtype), shape).copy()
            high = np.broadcast_to(np.asarray(doc["high"], dtype), shape).copy()
            return spaces.Box(low=low, high=high, shape=shape, dtype=dtype)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{where}: bad space {doc!r} ({exc})") from None
    raise InputError(f"{where}: space type {doc.get('type')!r} is not Box or Discrete")


def policy_network(model: Any) -> dict[str, Any]:
    """The sidecar's ``network`` entry: what rebuilds ``model``'s SB3 policy.

    Parameters
    ----------
    model : stable_baselines3.PPO or its ``policy``
        An ``ActorCriticPolicy`` with a flat MLP (``MlpPolicy``).

    Returns
    -------
    dict
        ``library``, ``class``, ``observation_space``, ``action_space``, ``net_arch``,
        ``activation`` (lower-case torch name), ``ortho_init``,
        ``share_features_extractor``, ``normalize_images``.
    """
    pol = getattr(model, "policy", model)
    act = pol.activation_fn.__name__.lower()
    if act not in ACTIVATIONS:
        raise ValueError(f"activation {pol.activation_fn.__name__} is not one of {ACTIVATIONS}")
    arch = pol.net_arch
    # a subclass (the critic-input study's CriticInputPolicy) is named as what it is, so
    # that build_policy refuses it instead of rebuilding a plain policy around its weights
    return {"library": "stable-baselines3", "class": type(pol).__name__,
            "observation_space": _space_doc(pol.observation_space),
            "action_space": _space_doc(pol.action_space),
            "net_arch": dict(arch) if isinstance(arch, dict) else list(arch), "activation": act,
            "ortho_init": bool(pol.ortho_init),
            "share_features_extractor": bool(pol.share_features_extractor),
            "normalize_images": bool(pol.normalize_images)}


def build_policy(network: dict[str, Any], state_dict: dict[str, Any] | None = None,
                 *, where: str = "ego policy") -> Any:
    """Rebuild the SB3 ``ActorCriticPolicy`` a ``network`` entry describes (CPU, eval mode).

    Parameters
    ----------
    network : dict
        As written by :func:`policy_network`.
    state_dict : dict of str to torch.Tensor, optional
        Weights to load (strictly: every name and shape must match).
    where : str
        What is being built, for messages.

    Returns
    -------
    stable_baselines3.common.policies.ActorCriticPolicy
        ``predict(obs, deterministic=True)`` acts as the saved policy did.

    Raises
    ------
    InputError
        An unknown class or activation, bad spaces, or weights that do not fit.
    """
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    if network.get("library") != "stable-baselines3" or network.get("class") != "ActorCriticPolicy":
        raise InputError(f"{where}: network {network.get('library')}/{network.get('class')} is not an "
                         "SB3 ActorCriticPolicy; this isgmt cannot rebuild it")
    act = str(network.get("activation", "")).lower()
    if act not in _TORCH_ACTIVATIONS:
        raise InputError(f"{where}: activation {act!r} is not one of {', '.join(ACTIVATIONS)}")
    arch = network.get("net_arch")
    if not isinstance(arch, (list, dict)):
        raise InputError(f"{where}: net_arch {arch!r} is neither a list nor a dict")
    policy = ActorCriticPolicy(
        _space(network.get("observation_space", {}), where), _space(network.get("action_space", {}), where),
        lr_schedule=lambda _progress: 0.0, net_arch=arch,
        activation_fn=getattr(torch.nn, _TORCH_ACTIVATIONS[act]),
        ortho_init=bool(network.get("ortho_init", True)),
        share_features_extractor=bool(network.get("share_features_extractor", True)),
        normalize_images=bool(network.get("normalize_images", True)))
    if state_dict is not None:
        try:
            policy.load_state_dict(state_dict, strict=True)
        except RuntimeError as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InputError(f"{where}: weights do not fit the network of its sidecar ({first})") from None
    policy.set_training_mode(False)
    return policy


def save_policy(model: Any, path: str | os.PathLike[str], sidecar: dict[str, Any]) -> Path:
    """Save ``model``'s policy weights to ``path`` (``.pt``) and ``sidecar`` beside it (``.json``).

    Both files are written to temporaries first and renamed only when both are complete
    (:func:`isgmt_train.weights.save_weights`), so an interrupted save leaves any
    previous policy intact.

    Parameters
    ----------
    model : stable_baselines3.PPO or ActorCriticPolicy
    path : path-like
        Target ``.pt`` (another suffix is replaced by ``.pt``).
    sidecar : dict
        JSON-able metadata (SPEC §5). ``network`` is added here (:func:`policy_network`);
        the entries reserved by :func:`~isgmt_train.weights.save_weights` may not be given.

    Returns
    -------
    Path
        The ``.pt`` path.
    """
    from isgmt_train.weights import save_weights

    pol = getattr(model, "policy", model)
    return save_weights(path, pol.state_dict(), {**sidecar, "network": policy_network(pol)},
                        kind=POLICY_KIND)


def _import_hint(p: Path) -> str:
    return (f"--ego {p} is a stable-baselines3 .zip, whose pickled 'data' can run code when read; "
            f"convert it once with 'isgmt-train import-sb3 {p} --scenario NAME --out DIR' and pass DIR")


def load_policy(path: str | os.PathLike[str]) -> tuple[Any, dict[str, Any]]:
    """Load an ego policy (``ego.pt`` + ``ego.json``) without running anything from the files.

    Parameters
    ----------
    path : path-like
        The ``.pt`` or a folder holding ``ego.pt``.

    Returns
    -------
    (policy, sidecar) : (ActorCriticPolicy, dict)
        The SB3 policy rebuilt from the sidecar's ``network`` entry with the saved weights.

    Raises
    ------
    MissingInputError
        No such file, or its ``.json`` sidecar is missing.
    InputError
        An SB3 ``.zip`` (import it with :func:`import_sb3`), a sidecar that is not an
        isgmt ego sidecar or is newer, weights that do not match their hash or network.
    """
    from isgmt_train.weights import load_weights

    p = Path(path)
    if p.suffix.lower() == ".zip":
        raise InputError(_import_hint(p))
    if p.is_dir():
        if not (p / "ego.pt").is_file() and (p / "ego.zip").is_file():
            raise InputError(_import_hint(p / "ego.zip"))
        p = p / "ego.pt"
    if not p.is_file():
        raise MissingInputError(f"ego policy {path} not found; train one with 'isgmt-train gep|gis|nep|ceis'")
    state, meta = load_weights(p, kind=POLICY_KIND)
    return build_policy(meta["network"], state, where=f"ego policy {p}"), meta


def _zip_policy_weights(zpath: Path) -> dict[str, Any]:
    """``policy.pth`` of an SB3 zip, read weights-only (the pickled ``data`` is never opened)."""
    import torch

    try:
        with zipfile.ZipFile(zpath) as zf:
            if "policy.pth" not in zf.namelist():
                raise InputError(f"{zpath}: no policy.pth inside; not a stable-baselines3 model file")
            blob = zf.read("policy.pth")
    except zipfile.BadZipFile:
        raise InputError(f"{zpath}: not a zip file; not a stable-baselines3 model file") from None
    try:
        state = torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    except Exception as exc:  # UnpicklingError and friends: anything that is not plain tensors
        raise InputError(f"{zpath}: policy.pth is not a weights-only state dict ({type(exc).__name__}); "
                         "refused, it would need to run code") from None
    if not isinstance(state, dict) or not all(isinstance(k, str) and isinstance(v, torch.Tensor)
                                              for k, v in state.items()):
        raise InputError(f"{zpath}: policy.pth is not a state dict of tensors")
    return state


def _arch_from_state(state: dict[str, Any], zpath: Path) -> dict[str, list[int]]:
    """Hidden sizes of the policy and value MLPs, read from the weight shapes."""
    arch: dict[str, list[int]] = {}
    for net, key in (("policy_net", "pi"), ("value_net", "vf")):
        names = sorted((k for k in state if k.startswith(f"mlp_extractor.{net}.") and k.endswith(".weight")),
                       key=lambda k: int(k.split(".")[2]))
        arch[key] = [int(state[k].shape[0]) for k in names]
    if "action_net.weight" not in state or "value_net.weight" not in state:
        raise InputError(f"{zpath}: weights lack action_net/value_net; not an SB3 ActorCriticPolicy (PPO, A2C)")
    return arch


def import_sb3(zip_path: str | os.PathLike[str], out_dir: str | os.PathLike[str], *, scenario: str,
               activation: str = "tanh", social: str = "scripted",
               sim_options: dict[str, Any] | None = None) -> Path:
    """Convert an SB3 PPO ``.zip`` made elsewhere into ``out_dir/ego.pt`` + ``ego.json``.

    Only ``policy.pth`` is read, with ``weights_only=True``; the pickled ``data`` member
    (where SB3 keeps spaces and hyperparameters, and where a malicious file hides code)
    is never opened. The spaces come from ``scenario`` (the simulator's), the hidden sizes
    from the weight shapes; the activation cannot be read from weights and is given.
    A :class:`UserWarning` says so: check the imported policy before trusting numbers.

    Parameters
    ----------
    zip_path : path-like
        The SB3 ``.zip``.
    out_dir : path-like
        Folder of the converted policy.
    scenario : str
        Simulator scenario the policy drives (its observation and action spaces).
    activation : str, default "tanh"
        Hidden activation of the MLPs (SB3's default for PPO is tanh).
    social : str, default "scripted"
        Recorded in the sidecar as the social policy it was trained against.
    sim_options : dict, optional
        Extra :class:`~isgmt_train.sim.config.SimConfig` fields recorded for evaluation.

    Returns
    -------
    Path
        The written ``ego.pt``.

    Raises
    ------
    MissingInputError
        No such file.
    InputError
        Not a zip with a weights-only ``policy.pth``, or weights that do not fit the
        scenario's spaces.
    """
    import hashlib

    from isgmt_data.provenance import package_version
    from isgmt_train.sim.config import SimConfig, normalise_scenario
    from isgmt_train.sim.vector_env import observation_space

    zpath = Path(zip_path)
    if not zpath.is_file():
        raise MissingInputError(f"{zpath}: no such file")
    scenario = normalise_scenario(scenario)
    opts = dict(sim_options or {})
    state = _zip_policy_weights(zpath)
    arch = _arch_from_state(state, zpath)
    import gymnasium as gym

    cfg = SimConfig.from_kwargs(scenario=scenario, **opts)
    network = {"library": "stable-baselines3", "class": "ActorCriticPolicy",
               "observation_space": _space_doc(observation_space(cfg)),
               "action_space": _space_doc(gym.spaces.Discrete(len(cfg.ego_speeds))),
               "net_arch": arch, "activation": str(activation).lower(), "ortho_init": True,
               "share_features_extractor": True, "normalize_images": True}
    policy = build_policy(network, state, where=f"import of {zpath} for {scenario}")
    warnings.warn(f"imported {zpath.name} as weights only: network rebuilt with net_arch {arch}, "
                  f"activation {network['activation']} (not recorded in weights; SB3's PPO default is "
                  f"tanh) and the spaces of {scenario}; its training provenance is unknown",
                  UserWarning, stacklevel=2)
    side = {"scheme": None, "scenario": scenario, "social": social, "sim_options": opts,
            "imported_from": {"file": zpath.name, "sha256": hashlib.sha256(zpath.read_bytes()).hexdigest(),
                              "format": "stable-baselines3 zip (policy.pth only)"},
            "package_version": package_version()}
    return save_policy(policy, Path(out_dir) / "ego.pt", side)


#: ``--social`` value naming the shipped meta-policy of the run's scenario.
DEFAULT_SOCIAL = "default"


def _shipped_social(social: Any, scenario: str | None) -> Any:
    """``social`` with ``"default"`` (or ``default:argmax`` / ``:sampled``) replaced by the shipped policy's path."""
    if social is None:
        return social
    from isgmt_train.sim.learned_social import default_social_path, split_action_mode

    name, mode = split_action_mode(str(social).strip())
    if str(name).lower() != DEFAULT_SOCIAL:
        return social

    if scenario is None:
        raise InputError("--social default needs the scenario (the shipped policy is one per scenario)")
    path = default_social_path(scenario)
    if path is None:
        raise MissingInputError(f"--social default: no social policy is shipped for {scenario!r}; "
                                "pass 'scripted' or the path of a trained one")
    return path if mode is None else f"{path}:{'argmax' if mode else 'sampled'}"


def resolve_social(social: str | os.PathLike[str] | None, scenario: str | None = None) -> Any:
    """The simulator's ``social`` argument for ``--social``.

    ``"default"`` is the meta-policy shipped for ``scenario``
    (``isgmt_train/social/data/<scenario>/social.pt``, :func:`isgmt_train.sim.learned_social.default_social_path`).
    ``"scripted"`` (or None) is the simulator's β-dependent scripted model. A path is a
    trained social policy (``social.pt`` + ``social.json`` from ``isgmt-train social``,
    or a folder holding them), loaded weights-only with
    :func:`isgmt_train.sim.learned_social.load_social_policy`, so that training and
    evaluation read it the same way: sampled actions from the world streams, or the
    argmax with ``PATH:argmax`` (``docs/social.md`` measures why sampled is the default).

    Parameters
    ----------
    social : str, path-like or None
        ``"default"``, ``"scripted"`` (case-insensitive), None, or the path of a social
        policy file, optionally suffixed ``:argmax`` or ``:sampled``.
    scenario : str, optional
        The run's scenario (needed for ``"default"``).

    Returns
    -------
    str or LearnedSocial
        ``"scripted"``, or the loaded policy (its ``content_sha256`` names it).

    Raises
    ------
    MissingInputError
        The path does not exist, or its sidecar is missing.
    InputError
        Not an isgmt social policy (foreign, corrupt, an ego policy, another layout).
    """
    social = _shipped_social(social, scenario)
    if social is None or str(social).strip().lower() == "scripted":
        return "scripted"
    from isgmt_train.sim.learned_social import load_social_policy, split_action_mode

    path, _mode = split_action_mode(social)
    if not path.exists():
        raise MissingInputError(
            f"--social {social}: no such file; pass 'default', 'scripted' or the path of a trained social "
            "policy (social.pt from 'isgmt-train social', optionally with :argmax or :sampled)"
        )
    return load_social_policy(social)


def social_record(social: str | os.PathLike[str] | None, scenario: str | None = None) -> dict[str, Any]:
    """How an ego sidecar names the social policy its ego met (by content, not by path).

    Parameters
    ----------
    social : str, path-like or None
        As for :func:`resolve_social`.
    scenario : str, optional
        As for :func:`resolve_social`.

    Returns
    -------
    dict
        ``{"kind": "scripted"}``, or ``{"kind": "learned", "file": <name>,
        "content_sha256": <hash of the policy's weights and network>}`` (read from the
        policy's sidecar without loading its weights).

    Raises
    ------
    MissingInputError, InputError
        A path without a social policy file and sidecar (the weights themselves are
        checked where they are loaded, by :func:`resolve_social`).
    """
    resolved = _shipped_social(social, scenario)
    shipped, social = resolved is not social, resolved
    if social is None or str(social).strip().lower() == "scripted":
        return {"kind": "scripted"}
    from isgmt_train.sim.learned_social import social_policy_file, split_action_mode
    from isgmt_train.weights import read_sidecar

    path = social_policy_file(social)
    rec = {"kind": "learned", "file": path.name,
           "content_sha256": read_sidecar(path, kind="social")["content_sha256"],
           "actions": "argmax" if split_action_mode(social)[1] else "sampled"}
    if shipped:
        rec["shipped"] = True  # the package's default of the scenario at the time
    return rec
