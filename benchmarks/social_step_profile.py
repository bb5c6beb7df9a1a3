"""Where the learned social step spends its time: CPU time per call of each part, beside the scripted step.

T-intersection, 1024 worlds (β per vehicle ~ U(−1, 3)), the shipped T-intersection
policy, state after 30 warm-up steps of random ego actions. CPU time
(``time.process_time``) rather than wall time: on the shared 2-core machine the wall
time of a short call mostly measures the neighbours' load; CPU time still grows under
load (shared caches, SMT), so compare the rows of one run, not across runs. Usage::

    python benchmarks/social_step_profile.py [--reps 30] [--json benchmarks/social_step_profile.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np


def cpu_ms(f, reps: int) -> float:
    """Mean CPU milliseconds of ``f()`` over ``reps`` calls (after one warm-up call)."""
    f()
    t0 = time.process_time()
    for _ in range(reps):
        f()
    return (time.process_time() - t0) / reps * 1e3


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reps", type=int, default=30)
    p.add_argument("--worlds", type=int, default=1024)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    from isgmt_train.sim import core
    from isgmt_train.sim.config import SimConfig
    from isgmt_train.sim.dynamics import leaders
    from isgmt_train.sim.learned_social import (
        _scatter_present,
        default_social_path,
        load_social_policy,
        present_observations,
    )
    from isgmt_train.sim.scenarios import layout_for

    cfg = SimConfig.from_kwargs(scenario="t-intersection", beta="uniform:-1,3", beta_mode="vehicle")
    lay = layout_for(cfg)
    pol = load_social_policy(default_social_path("t-intersection"))
    n = args.worlds
    st = core.reset(cfg, 0, n, layout=lay)
    rng = np.random.default_rng(0)
    for _ in range(30):
        st, _, te, tr, _ = core.step(st, rng.integers(0, 3, n), pol)
        st = core.reset_worlds(st, te | tr)
    obs = present_observations(st)
    logits = pol.logits(obs)
    u = pol.uniforms(st)
    acts = np.zeros((n, cfg.n_social), np.int64)
    ego = rng.integers(0, 3, n)
    a = pol.decide(st)
    r = args.reps
    parts = {
        "leaders (inside the observations)": cpu_ms(lambda: leaders(st, cfg.vehicle_length), r),
        "present_observations": cpu_ms(lambda: present_observations(st), r),
        "logits (MLP)": cpu_ms(lambda: pol.logits(obs), r),
        "uniforms": cpu_ms(lambda: pol.uniforms(st), r),
        "sampling + scatter": cpu_ms(lambda: _scatter_present(st.valid, logits, u, True, acts), r),
        "decide (all of the above)": cpu_ms(lambda: pol.decide(st), r),
        "core.step, learned social": cpu_ms(lambda: core.step(st, ego, pol), r),
        "core.step, fixed social actions": cpu_ms(lambda: core.step(st, ego, a), r),
        "core.step, scripted social": cpu_ms(lambda: core.step(st, ego, None), r),
    }
    for k, v in parts.items():
        print(f"{k:<36}{v:8.2f} ms CPU")
    ratio = parts["core.step, scripted social"] / parts["core.step, learned social"]
    print(f"learned / scripted step rate: {ratio:.2f}x; present social vehicles: {len(obs)}")
    out = {"worlds": n, "present_vehicles": int(len(obs)), "cpu_ms": parts, "rate_ratio_learned_to_scripted": ratio,
           "reps": r, "load_average": list(os.getloadavg()), "policy": str(default_social_path("t-intersection"))}
    if args.json:
        from isgmt_data._atomic import write_text_atomic

        write_text_atomic(args.json, json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
