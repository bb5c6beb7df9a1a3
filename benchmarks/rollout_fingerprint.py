"""Fingerprint of fixed-seed simulator rollouts: one hash per run, to compare two checkouts.

A change that is meant to leave the simulator's numbers alone (a refactor, a speed-up)
must leave these hashes alone. The script runs, for both scenarios:

- the gymnasium vector env (256 worlds, 300 steps, a fixed pseudo-random action
  sequence, mostly fast) with scenario-level β and with per-vehicle β (both with a short
  time limit, 14 s / 32 s, so that episodes end in all three ways within the run), and with
  ``action_repeat=3`` (the default 50 s limit);
- the multi-agent view (256 worlds, 300 steps, fixed social actions, a fixed ego
  action);

and hashes (SHA-256) every observation, reward, termination, truncation and info array
in order, plus the outcome counts, which are also printed so a difference can be read.
Run it in two checkouts and compare::

    PYTHONPATH=/path/to/checkout python benchmarks/rollout_fingerprint.py [--json out.json]
"""

from __future__ import annotations

import argparse
import hashlib
import json

import numpy as np

N_WORLDS = 256
N_STEPS = 300
SEED = 20261216


def _feed(h, value) -> None:
    """Add an array (or an object array of arrays / strings) to the hash, with its dtype and shape."""
    a = np.asarray(value)
    if a.dtype == object:
        for item in a.ravel():
            if item is None:
                h.update(b"<none>")
            elif isinstance(item, str):
                h.update(item.encode())
            else:
                _feed(h, item)
        return
    a = np.ascontiguousarray(a)
    h.update(f"{a.dtype.str}{a.shape}".encode())
    h.update(a.tobytes())


def _feed_step(h, parts, infos: dict) -> None:
    """Hash one step's arrays and its infos (keys in sorted order, each with its name)."""
    for part in parts:
        _feed(h, part)
    for key in sorted(infos):
        h.update(key.encode())
        _feed(h, infos[key])


def vector_env_run(scenario: str, **options) -> dict:
    """One vector-env rollout; returns its hash and outcome counts."""
    from isgmt_train.sim import make_vector_env

    env = make_vector_env(scenario, N_WORLDS, seed=SEED, beta="uniform:-1,3", **options)
    obs, _ = env.reset()
    rng = np.random.default_rng(SEED)
    # mostly fast, so that episodes end in all three ways within the run
    n = len(env.config.ego_speeds)
    weights = np.arange(1, n + 1, dtype=float) ** 2
    actions = rng.choice(n, size=(N_STEPS, N_WORLDS), p=weights / weights.sum())
    h = hashlib.sha256()
    _feed(h, obs)
    counts: dict[str, int] = {}
    for k in range(N_STEPS):
        obs, rew, term, trunc, infos = env.step(actions[k])
        _feed_step(h, (obs, rew, term, trunc), infos)
        if "outcome" in infos:
            for name in infos["outcome"][infos["_outcome"]]:
                counts[str(name)] = counts.get(str(name), 0) + 1
    st = env.state
    for name in st.array_fields():  # the final state as well (values in field order: names may change)
        _feed(h, getattr(st, name))
    return {"hash": h.hexdigest(), "outcomes": dict(sorted(counts.items()))}


def multiagent_run(scenario: str) -> dict:
    """One multi-agent rollout; returns its hash and outcome counts (by code)."""
    from isgmt_train.sim import make_multiagent_env

    env = make_multiagent_env(scenario, num_envs=N_WORLDS, seed=SEED, ego_policy=2)
    obs, present = env.reset()
    rng = np.random.default_rng(SEED + 1)
    n_speeds = len(env.config.social_speeds)
    actions = rng.integers(0, n_speeds, size=(N_STEPS, N_WORLDS, env.n_agents))
    h = hashlib.sha256()
    _feed(h, obs)
    _feed(h, present)
    counts: dict[str, int] = {}
    for k in range(N_STEPS):
        obs, rew, agent_done, present, infos = env.step(actions[k])
        _feed_step(h, (obs, rew, agent_done, present), infos)
        codes = np.asarray(infos["outcome"])[np.asarray(infos["world_done"])]
        for c in codes.tolist():
            counts[str(c)] = counts.get(str(c), 0) + 1
    return {"hash": h.hexdigest(), "outcomes": dict(sorted(counts.items()))}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", default=None, help="also write the fingerprints to this JSON file")
    args = p.parse_args(argv)
    out: dict[str, dict] = {}
    for scen, limit in (("t-intersection", 14.0), ("roundabout", 32.0)):
        out[f"{scen} vector scenario-beta"] = vector_env_run(scen, time_limit=limit)
        out[f"{scen} vector vehicle-beta"] = vector_env_run(scen, time_limit=limit, beta_mode="vehicle")
        out[f"{scen} vector action_repeat=3"] = vector_env_run(scen, action_repeat=3)
        out[f"{scen} multiagent"] = multiagent_run(scen)
    total = hashlib.sha256("".join(v["hash"] for v in out.values()).encode()).hexdigest()
    for name, v in out.items():
        print(f"{name:<42} {v['hash'][:16]}  {v['outcomes']}")
    print(f"{'all':<42} {total[:16]}")
    result = {"runs": out, "all": total, "n_worlds": N_WORLDS, "n_steps": N_STEPS, "seed": SEED}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
    return result


if __name__ == "__main__":
    main()
