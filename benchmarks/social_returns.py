"""Discounted social returns of scripted and learned social behaviour: what PPO's objective prefers.

The social stage's PPO maximises, per social vehicle, the γ-discounted sum (γ per 0.1 s
policy step) of the behaviour model's ``r1 + β·r2`` (SPEC §3) from the step it is first
seen until it leaves, collides, or its world resets (the ego's episode ended). This
script drives the *same* worlds (seed, ego, β) with several social behaviours and
reports, per vehicle, the mean discounted return from its first step, how its
trajectory ended (exit / collision with the ego / with another social vehicle / cut off
by the world's reset) and its undiscounted return. If the scripted model, which almost
never collides on the roundabout, earns a *higher* return than the learned policy under
the learned policy's own objective, the objective is right and the learner has not found
it; if colliding behaviour earns more, the reward or its termination makes collisions
cheap. Only vehicles that arrive at an entry during the run count (not the ones placed
mid-route at the reset), so every behaviour is scored on whole trajectories.

Behaviours: ``scripted`` (IDM + β-dependent gap acceptance), ``learned`` (a shipped or
given meta-policy, sampled), ``learned-argmax``, ``fast`` (action 2 = 9 m/s for every
vehicle: IDM car following without any gap acceptance), ``medium`` (action 1 = 4.5 m/s),
``rule`` (:class:`isgmt_train.social.imitation.GapRule`: a five-line rule on the learned policy's own observation and
speed actions — stop when a conflicting vehicle has priority or gets there first —,
which shows what the policy class can reach).

Usage::

    python benchmarks/social_returns.py --scenario roundabout --worlds 128 --steps 300 --betas=0,3 \
        --behaviours scripted,learned,fast,rule --json benchmarks/social_returns.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from isgmt_train.social.imitation import GapRule  # noqa: F401  (re-exported: benchmarks import it from here)

SEED = 4242
BETAS = (-1.0, 0.0, 1.0, 2.0, 3.0)
GAMMAS = (0.99, 0.999)


def social_returns(social, scenario: str, beta: float, ego: str, n_worlds: int, n_steps: int,
                   seed: int = SEED, slots=None) -> dict:
    """Per-vehicle outcome and return statistics of one social behaviour (see the module docstring).

    Parameters
    ----------
    social : "scripted", "fast", "medium" or LearnedSocial
    scenario : str
    beta : float
        β of every social vehicle (``beta_mode="scenario"``).
    ego : str
        A scripted ego's name.
    n_worlds, n_steps : int
        Worlds stepped together and policy steps (0.1 s each; worlds reset when the ego
        finishes).
    seed : int
    slots : array of bool (n_social,), optional
        Count only the vehicles in these social slots (a slot keeps its vehicle for the
        vehicle's whole trajectory): the returns of one group of vehicles.

    Returns
    -------
    dict
        ``vehicles`` (whole trajectories counted), the fractions ``exit``, ``collide_ego``,
        ``collide_social``, ``cut`` (by a world reset), ``return_g{γ}`` means over the
        vehicles, ``return_g{γ}_finished`` over the vehicles that exited or collided, and
        ``mean_steps`` (trajectory length, steps).
    """
    from isgmt_train.sim import core
    from isgmt_train.sim.config import SimConfig
    from isgmt_train.sim.outcomes import COLLISION
    from isgmt_train.sim.scenarios import layout_for
    from isgmt_train.sim.scripted_ego import scripted_ego

    cfg = SimConfig.from_kwargs(scenario=scenario, beta=float(beta), beta_mode="scenario")
    lay = layout_for(cfg)
    drive = scripted_ego(ego, cfg)
    st = core.reset(cfg, seed, n_worlds, layout=lay)
    W, S = n_worlds, cfg.n_social
    if isinstance(social, str) and social in ("fast", "medium"):
        const = np.full((W, S), 2 if social == "fast" else 1, np.int64)
        act = lambda state: const  # noqa: E731
    elif isinstance(social, str) and social == "scripted":
        act = lambda state: None  # noqa: E731
    else:
        act = lambda state: social  # noqa: E731  (decided inside core.step, once per policy step)
    ret = {g: np.zeros((W, S)) for g in GAMMAS}
    age = np.zeros((W, S), np.int64)
    counted = np.zeros((W, S), bool)  # the slot's vehicle arrived during the run
    ends = {k: [] for k in ("exit", "collide_ego", "collide_social", "cut")}
    rets = {g: {k: [] for k in ends} for g in GAMMAS}
    lens: list[np.ndarray] = []
    prev_valid = st.valid[:, 1:].copy()
    for _ in range(n_steps):
        obs = core.ego_observation(st)
        new, _, term, trunc, info = core.step(st, drive(obs), act(st))
        r = info["social_reward"]
        pres = info["social_present"]
        for g in GAMMAS:
            ret[g] += np.where(pres, g ** age * r, 0.0)
        age += pres
        done = term | trunc
        # a social vehicle that collided in a step where the ego collided is counted as an
        # ego collision (the step's contact may also be with another social vehicle; rare)
        ego_hit = info["social_collided"] & (info["outcome"] == COLLISION)[:, None] & ~info["deadlock"][:, None]
        kinds = {
            "exit": info["social_exited"] & ~info["social_collided"],
            "collide_ego": ego_hit,
            "collide_social": info["social_collided"] & ~ego_hit,
        }
        ended = info["social_exited"] | info["social_collided"]
        kinds["cut"] = done[:, None] & pres & ~ended
        for k, m in kinds.items():
            m = m & counted
            ends[k].append(int(m.sum()))
            for g in GAMMAS:
                rets[g][k].append(ret[g][m])
            lens.append(age[m])
        finished = ended | (done[:, None] & pres)
        st = core.reset_worlds(new, done)
        # slots that now hold a vehicle that was not there before start a trajectory:
        # arrivals at entries (counted) or a world reset's initial placements (not counted)
        now = st.valid[:, 1:]
        fresh = now & (finished | ~prev_valid)
        counted = np.where(fresh, ~done[:, None], counted & now)
        if slots is not None:
            counted &= np.asarray(slots, bool)[None, :]
        for g in GAMMAS:
            ret[g][fresh | ~now] = 0.0
        age[fresh | ~now] = 0
        prev_valid = now.copy()
    n = {k: sum(v) for k, v in ends.items()}
    total = sum(n.values())
    out = {"vehicles": total, **{k: n[k] / max(total, 1) for k in n}}
    all_len = np.concatenate(lens) if lens else np.zeros(0)
    out["mean_steps"] = float(all_len.mean()) if all_len.size else float("nan")
    for g in GAMMAS:
        every = np.concatenate([np.concatenate(v) for v in rets[g].values() if v])
        fin = np.concatenate([np.concatenate(rets[g][k]) for k in ("exit", "collide_ego", "collide_social")])
        out[f"return_g{g}"] = float(every.mean())
        out[f"return_g{g}_finished"] = float(fin.mean())
        for k in ends:
            vals = np.concatenate(rets[g][k])
            out[f"return_g{g}_{k}"] = float(vals.mean()) if vals.size else None
    return out


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="roundabout")
    p.add_argument("--ego", default="scripted-careful")
    p.add_argument("--policy", default=None, help="social policy file (default: the shipped one)")
    p.add_argument("--worlds", type=int, default=256)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--betas", default=",".join(str(b) for b in BETAS))
    p.add_argument("--behaviours", default="scripted,learned,learned-argmax,fast,medium,rule")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    from isgmt_train.sim.learned_social import default_social_path, load_social_policy

    path = args.policy or default_social_path(args.scenario)
    behaviours = {}
    for name in args.behaviours.split(","):
        if name == "learned":
            behaviours[name] = load_social_policy(path)
        elif name == "learned-argmax":
            behaviours[name] = load_social_policy(path, deterministic=True)
        elif name == "rule":
            behaviours[name] = GapRule()
        else:
            behaviours[name] = name
    betas = [float(b) for b in args.betas.split(",")]
    rows = []
    t0 = time.perf_counter()
    for beta in betas:
        for name, soc in behaviours.items():
            row = social_returns(soc, args.scenario, beta, args.ego, args.worlds, args.steps)
            rows.append({"behaviour": name, "beta": beta, **row})
            print(f"β={beta:+.1f} {name:15s} n={row['vehicles']:5d} exit {row['exit']:.3f} "
                  f"col-ego {row['collide_ego']:.3f} col-soc {row['collide_social']:.3f} cut {row['cut']:.3f} "
                  f"G.99 {row['return_g0.99']:+.3f} (finished {row['return_g0.99_finished']:+.3f}) "
                  f"G.999 {row['return_g0.999']:+.3f} steps {row['mean_steps']:.0f}", flush=True)
    out = {"scenario": args.scenario, "ego": args.ego, "policy": str(path), "worlds": args.worlds,
           "steps": args.steps, "seed": SEED, "gammas": list(GAMMAS), "rows": rows,
           "wall_s": time.perf_counter() - t0}
    if args.json:
        from isgmt_data._atomic import write_text_atomic

        write_text_atomic(args.json, json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
