"""Simulator throughput: isgmt's batched worlds against highway-env, in one run.

Measures, on this machine and in this process:

- highway-env ``intersection-v0`` and ``roundabout-v0`` with random actions (one policy
  step = 1 s simulated: 15 Hz physics, 1 Hz policy);
- isgmt ``t-intersection`` and ``roundabout`` with the scripted social model at
  ``num_envs`` = 1, 256, 1024, 4096 and random ego actions, through the gymnasium
  vector env with autoreset (one step = 0.1 s simulated in every world: the policy acts
  at every 0.1 s physics step), the median of three timed blocks. These default rows
  are what the 1000x target refers to;
- the same with ``action_repeat=10`` (extra rows, labelled ``policy 1 Hz``): the policy
  acts once per simulated second over ten 0.1 s physics steps, like highway-env's 1 Hz
  policy over 15 Hz physics, so per-policy-step overhead (observation, autoreset, infos)
  is amortised over ten physics steps. Never the headline number;
- the learned social model (``social=`` a :class:`~isgmt_train.sim.learned_social.LearnedSocial`
  MLP of the shipped size, batched over the present social slots, sampled actions: the
  default) at 1024 worlds on the T-intersection, beside the scripted model's row of the
  same run (label ``learned social``; target ≥ 100k env steps/s, issue 11); with
  ``--social-only`` also its argmax row. The shipped default policy when it exists, else
  a random MLP of the default size (throughput does not depend on the weights);
- stable-baselines3 PPO on the isgmt ego task (``Sb3VecEnv``), end to end.

Prints env steps/s, simulated seconds per wall second, and the ratio to the highway-env
scenario of the same kind. Usage::

    python benchmarks/bench_sim.py            # full run (~2-3 min)
    python benchmarks/bench_sim.py --quick    # smaller counts
    python benchmarks/bench_sim.py --json out.json
    python benchmarks/bench_sim.py --social-only   # the scripted and learned social rows only
    python benchmarks/bench_sim.py --diverge-leaders   # scripted rows with SimConfig.diverge_leaders off / on
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np

TARGET_RATIO = 1000.0
TARGET_PPO = 10_000.0
TARGET_LEARNED_SOCIAL = 100_000.0


def first_steps() -> float:
    """Wall time [s] of the first reset and step of both scenarios in this process.

    That is loading the simulator's cached compiled kernels (or compiling them, on the
    first run after an install or a change of ``isgmt_train/sim/_kernels.py``).
    """
    from isgmt_train.sim import make_vector_env

    t0 = time.perf_counter()
    for scen in ("t-intersection", "roundabout"):
        env = make_vector_env(scen, 4, seed=0)
        env.reset()
        env.step(np.zeros(4, np.int64))
    return time.perf_counter() - t0


def bench_highway(env_id: str, steps: int, seed: int = 0) -> dict:
    """Random-action steps of a highway-env environment (1 policy step = 1 s simulated)."""
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers the envs)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(env_id)
        env.reset(seed=seed)
        env.action_space.seed(seed)
        sim_per_step = 1.0 / env.unwrapped.config["policy_frequency"]
        t0 = time.perf_counter()
        for _ in range(steps):
            _, _, te, tr, _ = env.step(env.action_space.sample())
            if te or tr:
                env.reset()
        wall = time.perf_counter() - t0
    env.close()
    sps = steps / wall
    return {"env": env_id, "num_envs": 1, "steps_per_s": sps, "sim_s_per_s": sps * sim_per_step,
            "steps": steps, "wall_s": wall}


def learned_social_policy(scenario: str = "t-intersection", seed: int = 0):
    """The shipped default social policy of ``scenario``, or a random MLP of its default size."""
    from isgmt_train.sim.learned_social import load_social_policy

    try:
        from isgmt_train.sim.learned_social import default_social_path

        path = default_social_path(scenario)
        if path is not None:
            return load_social_policy(path), "shipped default"
    except ImportError:
        pass
    from isgmt_train.social.train import DEFAULT_HIDDEN

    return random_social_mlp(DEFAULT_HIDDEN, seed), "random MLP"


def random_social_mlp(hidden, seed: int = 0):
    """A :class:`LearnedSocial` with random weights of the given hidden widths (throughput does not depend on them)."""
    from isgmt_train.sim.learned_social import LearnedSocial, network_spec
    from isgmt_train.sim.multiagent import AGENT_OBS_DIM

    rng = np.random.default_rng(seed)
    sizes = [AGENT_OBS_DIM, *hidden, 3]
    layers = [(rng.normal(0, 1 / np.sqrt(a), (b, a)), np.zeros(b)) for a, b in zip(sizes[:-1], sizes[1:], strict=True)]
    return LearnedSocial(layers, network_spec(tuple(hidden), 3))


def bench_isgmt(scenario: str, num_envs: int, steps: int, seed: int = 0, action_repeat: int = 1,
                blocks: int = 3, social=None, social_label: str = "", **sim_options) -> dict:
    """Random ego actions over ``num_envs`` batched worlds (vector env with autoreset).

    ``action_repeat`` physics steps of 0.1 s per policy step (1: the default rows). The
    ``steps`` are timed in ``blocks`` consecutive blocks and the median block's rate is
    reported (``block_steps_per_s`` lists all): one block of a fast row lasts a few
    tenths of a second, short enough for a neighbour's burst of load on a shared machine
    to halve it. ``sim_options``: further ``SimConfig`` keywords (named in the label).
    """
    from isgmt_train.sim import make_vector_env

    env = make_vector_env(scenario, num_envs, seed=seed, beta="uniform:-1,3", action_repeat=action_repeat,
                          social=social if social is not None else "scripted", **sim_options)
    env.reset()
    rng = np.random.default_rng(seed)
    acts = rng.integers(0, 3, size=(blocks * steps + 5, num_envs))
    for k in range(5):  # warm-up (layout cache, first allocations)
        env.step(acts[k])
    ends = 0
    rates, wall = [], 0.0
    for b in range(blocks):
        t0 = time.perf_counter()
        for k in range(steps):
            _, _, te, tr, _ = env.step(acts[5 + b * steps + k])
            ends += int((te | tr).sum())
        dt_wall = time.perf_counter() - t0
        wall += dt_wall
        rates.append(steps * num_envs / dt_wall)
    sps = float(np.median(rates))
    dt = env.config.dt * env.config.action_repeat
    label = f"isgmt {scenario}" + ("" if action_repeat == 1 else f" (policy {1 / dt:g} Hz)")
    if social is not None:
        label += f" learned social ({social_label})"
    for k, val in sorted(sim_options.items()):
        label += f" {k}={val}"
    return {"env": label, "num_envs": num_envs, "steps_per_s": sps, "sim_s_per_s": sps * dt,
            "steps": blocks * steps * num_envs, "wall_s": wall, "episodes": ends,
            "block_steps_per_s": rates, "action_repeat": action_repeat, "policy_dt_s": dt}


def bench_ppo(scenario: str, num_envs: int, total: int, seed: int = 0, torch_threads: int = 1) -> dict:
    """End-to-end SB3 PPO env steps per second on the batched ego task.

    torch runs with ``torch_threads`` intra-op threads (default 1): on a small shared
    box the simulator already keeps one core busy, and torch's spinning worker threads
    then slow every small matmul down by 10-30x (measured here: 5.9k vs 30k steps/s).
    """
    import torch
    from stable_baselines3 import PPO

    from isgmt_train.sim.sb3 import make_sb3_env

    torch.set_num_threads(torch_threads)
    env = make_sb3_env(scenario, num_envs=num_envs, seed=seed, beta="uniform:-1,3")
    n_steps, batch, epochs = 32, 8192, 2
    model = PPO("MlpPolicy", env, n_steps=n_steps, batch_size=batch, n_epochs=epochs,
                learning_rate=3e-4, seed=seed, device="cpu", verbose=0,
                policy_kwargs={"net_arch": [64, 64]})
    model.learn(total_timesteps=num_envs * n_steps)  # warm-up: one rollout + update
    start = model.num_timesteps
    t0 = time.perf_counter()
    model.learn(total_timesteps=total, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    done = model.num_timesteps - start
    return {"env": f"SB3 PPO on isgmt {scenario}", "num_envs": num_envs, "steps_per_s": done / wall,
            "sim_s_per_s": done / wall * env.config.dt, "steps": done, "wall_s": wall,
            "ppo": {"n_steps": n_steps, "batch_size": batch, "n_epochs": epochs,
                    "net_arch": [64, 64], "torch_threads": torch_threads}}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="smaller step counts")
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    p.add_argument("--no-ppo", action="store_true", help="skip the SB3 PPO measurement")
    p.add_argument("--social-only", action="store_true",
                   help="only the scripted and learned social rows (T-intersection, 1024 worlds)")
    p.add_argument("--diverge-leaders", action="store_true",
                   help="only the scripted rows at 1024 and 4096 worlds, SimConfig.diverge_leaders off and on")
    args = p.parse_args(argv)
    first = first_steps()
    if args.social_only:
        return social_rows(args, first)
    if args.diverge_leaders:
        return diverge_rows(args, first)
    q = args.quick
    hw_steps = 60 if q else 200
    world_steps = {1: 300 if q else 1000, 256: 60 if q else 200, 1024: 30 if q else 100, 4096: 10 if q else 40}
    # action_repeat=10 rows: each policy step is ten physics steps, so a tenth of the steps
    repeat_steps = {n: max(k // 10, 3) for n, k in world_steps.items() if n > 1}

    rows = []
    base = {}
    for env_id, scen in (("intersection-v0", "t-intersection"), ("roundabout-v0", "roundabout")):
        r = bench_highway(env_id, hw_steps)
        base[scen] = r["sim_s_per_s"]
        rows.append(r | {"ratio": 1.0, "baseline": env_id})
        for n, steps in world_steps.items():
            r = bench_isgmt(scen, n, steps)
            rows.append(r | {"ratio": r["sim_s_per_s"] / base[scen], "baseline": env_id})
        for n, steps in repeat_steps.items():
            r = bench_isgmt(scen, n, steps, action_repeat=10)
            rows.append(r | {"ratio": r["sim_s_per_s"] / base[scen], "baseline": env_id})
    pol, how = learned_social_policy("t-intersection")
    r = bench_isgmt("t-intersection", 1024, world_steps[1024], social=pol, social_label=how)
    rows.append(r | {"ratio": r["sim_s_per_s"] / base["t-intersection"], "baseline": "intersection-v0"})
    if not args.no_ppo:
        n_ppo = 1024 if not q else 256
        r = bench_ppo("t-intersection", n_ppo, n_ppo * 32 * (6 if not q else 3))
        rows.append(r | {"ratio": None, "baseline": None})

    print(f"isgmt step kernels: numba, single-threaded; first reset + step of both scenarios "
          f"(cached kernels loaded, or compiled) {first:.1f} s")
    print(f"{'environment':<46}{'worlds':>7}{'env steps/s':>14}{'sim s / wall s':>16}{'ratio':>10}")
    for r in rows:
        ratio = "" if r["ratio"] is None else f"{r['ratio']:.0f}x"
        print(f"{r['env']:<46}{r['num_envs']:>7}{r['steps_per_s']:>14,.0f}{r['sim_s_per_s']:>16,.1f}{ratio:>10}")
    print("(env steps = policy steps; 'policy 1 Hz' rows: action_repeat=10, ten 0.1 s physics steps each)")
    print()
    for scen in base:
        r = next(x for x in rows if x["env"] == f"isgmt {scen}" and x["num_envs"] == 1024)
        ok = "meets" if r["ratio"] >= TARGET_RATIO else "MISSES"
        print(f"{scen} at 1024 worlds, policy every 0.1 s step (the target's setting): {r['ratio']:.0f}x "
              f"highway-env ({r['sim_s_per_s']:,.0f} vs {base[scen]:.1f} simulated s per wall s) "
              f"-> {ok} the {TARGET_RATIO:.0f}x target")
        ar = [x for x in rows if x["env"].startswith(f"isgmt {scen} (") and x["num_envs"] == 1024]
        if ar:
            print(f"  for reference, action_repeat=10 (policy 1 Hz): {ar[0]['ratio']:.0f}x "
                  f"({ar[0]['sim_s_per_s']:,.0f} simulated s per wall s)")
    _print_learned(rows)
    ppo = [x for x in rows if x["env"].startswith("SB3")]
    if ppo:
        r = ppo[0]
        ok = "meets" if r["steps_per_s"] >= TARGET_PPO else "MISSES"
        print(f"SB3 PPO end to end at {r['num_envs']} worlds: {r['steps_per_s']:,.0f} env steps/s "
              f"-> {ok} the {TARGET_PPO:,.0f} target")
    out = {"rows": rows, "baseline_sim_s_per_s": base, "first_steps_s": first}
    if args.json:
        from isgmt_data._atomic import write_text_atomic

        write_text_atomic(args.json, json.dumps(out, indent=2))
    return out


def _print_learned(rows) -> None:
    scripted = next((x for x in rows if x["env"] == "isgmt t-intersection" and x["num_envs"] == 1024), None)
    learned = next((x for x in rows if "learned social" in x["env"] and "argmax" not in x["env"]), None)
    if learned is None:
        return
    ok = "meets" if learned["steps_per_s"] >= TARGET_LEARNED_SOCIAL else "MISSES"
    rel = f", {learned['steps_per_s'] / scripted['steps_per_s']:.2f}x the scripted row" if scripted else ""
    print(f"learned social at 1024 worlds: {learned['steps_per_s']:,.0f} env steps/s{rel} "
          f"-> {ok} the {TARGET_LEARNED_SOCIAL:,.0f} target")


def social_rows(args, first: float) -> dict:
    """The scripted and the learned social model's rows, alternated (T-intersection, 1024 worlds)."""
    steps = 30 if args.quick else 100
    import copy

    pol, how = learned_social_policy("t-intersection")
    argmax = copy.copy(pol)
    argmax.deterministic = True
    rows = []
    for _ in range(3):  # alternate so a neighbour's burst of load hits all alike
        rows.append(bench_isgmt("t-intersection", 1024, steps))
        rows.append(bench_isgmt("t-intersection", 1024, steps, social=pol, social_label=how))
        rows.append(bench_isgmt("t-intersection", 1024, steps, social=argmax, social_label=f"{how}, argmax"))
    out_rows = []
    for label in {r["env"]: None for r in rows}:
        rs = [r for r in rows if r["env"] == label]
        best = max(rs, key=lambda r: r["steps_per_s"])
        out_rows.append(best | {"repeats_steps_per_s": [r["steps_per_s"] for r in rs]})
    print(f"{'environment':<60}{'worlds':>7}{'env steps/s':>14}")
    for r in out_rows:
        print(f"{r['env']:<60}{r['num_envs']:>7}{r['steps_per_s']:>14,.0f}")
    _print_learned(out_rows)
    import os

    out = {"rows": out_rows, "first_steps_s": first, "policy": how, "load_average": list(os.getloadavg())}
    if args.json:
        from isgmt_data._atomic import write_text_atomic

        write_text_atomic(args.json, json.dumps(out, indent=2))
    return out


def diverge_rows(args, first: float) -> dict:
    """The scripted rows of both scenarios at 1024 and 4096 worlds, ``diverge_leaders`` off and on, alternated.

    Three repeats in alternation (a neighbour's burst of load hits both alike); each row
    reports its best repeat and all of them, and the on / off ratio of the best ones.
    """
    import os

    steps = {1024: 30 if args.quick else 100, 4096: 10 if args.quick else 40}
    rows = []
    for _ in range(3):
        for scen in ("t-intersection", "roundabout"):
            for n, k in steps.items():
                for on in (False, True):
                    r = bench_isgmt(scen, n, k, diverge_leaders=on)
                    rows.append(r | {"scenario": scen, "diverge_leaders": on})
    out_rows = []
    for label in {r["env"]: None for r in rows}:
        for n in steps:
            rs = [r for r in rows if r["env"] == label and r["num_envs"] == n]
            best = max(rs, key=lambda r: r["steps_per_s"])
            out_rows.append(best | {"repeats_steps_per_s": [r["steps_per_s"] for r in rs]})
    print(f"{'environment':<60}{'worlds':>7}{'env steps/s':>14}{'on / off':>10}")
    for r in out_rows:
        off = next(x for x in out_rows if x["scenario"] == r["scenario"] and x["num_envs"] == r["num_envs"]
                   and not x["diverge_leaders"])
        r["ratio_to_off"] = r["steps_per_s"] / off["steps_per_s"]
        print(f"{r['env']:<60}{r['num_envs']:>7}{r['steps_per_s']:>14,.0f}{r['ratio_to_off']:>10.3f}")
    out = {"rows": out_rows, "first_steps_s": first, "load_average": list(os.getloadavg())}
    if args.json:
        from isgmt_data._atomic import write_text_atomic

        write_text_atomic(args.json, json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
