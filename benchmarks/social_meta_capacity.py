"""Can the meta network represent the guides? (issue 11: roundabout guide reproduction)

The shipped roundabout meta-policy's KL to its guides (0.005–0.008 nats) is above the
neighbouring guides' KL (0.002–0.004) and neither c nor a distillation start moves it.
This probe separates the network from the training: it takes the shipped guides,
collects states visited by the shipped meta-policy, and fits fresh meta networks of
several widths to the guides by eq. 3's KL term alone (no PPO), then measures the
guide-reproduction check on the check's own states.

It also reports the floor that eq. 3 itself puts on the check: with d = 0.5 the window
at β just above β̄_k holds guides k and k+1, just below it k−1 and k, so the loss's
minimiser near β̄_k is a mix of neighbours, not π*_β̄k.

Usage::

    python benchmarks/social_meta_capacity.py [--scenario roundabout] [--widths 32,64,128]
        [--epochs 40] [--json benchmarks/social_meta_capacity.json]
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from isgmt_train.sim.learned_social import default_social_path
from isgmt_train.social.guides import BETA_BARS, DiscreteBetas
from isgmt_train.social.meta import MetaPolicy, distil_guides
from isgmt_train.social.run import guide_kl_table, load_trained, visited_states
from isgmt_train.weights import load_weights


def load_shipped(scenario: str):
    return load_trained(default_social_path(scenario))


def check(guides, log_probs_at, x: torch.Tensor) -> dict:
    """Per β̄: KL(π*_k ‖ q_k) (``log_probs_at(x_k, k)``: log q_k) and the neighbours' KL (run.guide_kl_table)."""
    rows = guide_kl_table(guides, x, log_probs_at)
    out = {"kl": [r["kl_meta"] for r in rows], "kl_neighbours": [r["kl_neighbours"] for r in rows]}
    out["below_neighbours"] = int(sum(a < b for a, b in zip(out["kl"], out["kl_neighbours"], strict=True)))
    return out


def eq3_floor(guides, side: str):
    """q_k = the eq. 3 minimiser just above (side '+') / below ('-') β̄_k, or the two-sided average ('avg')."""
    def at(xk, k):
        n = len(BETA_BARS)
        up = [j for j in (k, k + 1) if j < n]
        dn = [j for j in (k - 1, k) if j >= 0]
        sets = {"+": [up], "-": [dn], "avg": [up, dn]}[side]
        mix = sum(torch.stack([guides.log_probs_at(xk, j).exp() for j in st]).mean(0) for st in sets) / len(sets)
        return torch.log(mix.clamp_min(1e-12))
    return at


def meta_at(meta):
    return lambda xk, k: torch.log_softmax(meta.policy(xk), -1)


def widened(meta: MetaPolicy, width: int, seed: int) -> MetaPolicy:
    """A ``width``-wide copy of ``meta``'s actor computing the same function (net2net-style).

    The new hidden units get small random incoming weights, and no old unit (nor the
    logits) reads them at the start, so the logits are unchanged and training can use
    them from the first step.
    """
    torch.manual_seed(seed)
    wide = MetaPolicy((width,) * len(meta.actor.hidden))
    with torch.no_grad():
        for a, b in zip(meta.actor.layers, wide.actor.layers, strict=True):
            n_out, n_in = a.weight.shape
            b.weight.mul_(0.1)
            b.bias.zero_()
            b.weight[:n_out, :n_in] = a.weight
            b.weight[:n_out, n_in:] = 0.0
            b.bias[:n_out] = a.bias
    return wide


def distil(width: int, depth: int, guides, x_train: np.ndarray, d: float, epochs: int, seed: int,
           lr: float = 1e-3, minibatch: int = 4096, init=None) -> tuple[MetaPolicy, list[float]]:
    """A fresh (or ``init``'s copy of a) meta network fitted by eq. 3's KL term alone
    (:func:`~isgmt_train.social.meta.distil_guides`, cosine lr); the per-epoch mean losses."""
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    meta = MetaPolicy((width,) * depth)
    if init is not None:
        meta.actor.load_state_dict(init.actor.state_dict())
    hist = distil_guides(meta, guides, x_train, d, epochs, minibatch, lr, gen, lr_decay=True)
    return meta, [h["guide_kl"] for h in hist[1:]]  # entry 0 is the network before


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="roundabout")
    ap.add_argument("--widths", default="32,64,128")
    ap.add_argument("--depth", type=int, default=2)
    ap.add_argument("--epochs", type=int, default=40)
    ap.add_argument("--train-seeds", default="101,102,103")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--minibatch", type=int, default=4096)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--from-shipped-only", action="store_true", help="only the distillation that starts at the shipped meta")
    ap.add_argument("--save", default=None, help="write the last distilled meta-policy as DIR/social.pt (with the "
                    "shipped guides) and measure it like a trained one (run.reevaluate: behaviour table, checks)")
    ap.add_argument("--episodes", type=int, default=500, help="episodes per behaviour-table row with --save")
    ap.add_argument("--widen", type=int, default=0, help="also distil a net2net widening of the shipped meta to this width")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    meta, guides, side = load_shipped(args.scenario)
    opts = dict(side.get("sim_options") or {})
    t0 = time.perf_counter()
    # the check's own states (run.guide_reproduction) and the meta phase's β for fitting
    x_check = torch.from_numpy(visited_states(meta, args.scenario, DiscreteBetas(BETA_BARS), 12345, side["ego"], opts))
    x_train = np.concatenate([visited_states(meta, args.scenario, "uniform:-1,3", s, side["ego"], opts)
                              for s in map(int, args.train_seeds.split(","))])
    res = {"scenario": args.scenario, "check_states": len(x_check), "train_states": len(x_train),
           "d": side["d"], "epochs": args.epochs, "minibatch": args.minibatch, "lr": args.lr, "collect_s": time.perf_counter() - t0, "rows": {}}
    res["rows"]["shipped meta"] = check(guides, meta_at(meta), x_check)
    for s in ("+", "-", "avg"):
        res["rows"][f"eq. 3 minimiser ({s})"] = check(guides, eq3_floor(guides, s), x_check)
    print(json.dumps({k: v for k, v in res.items() if k != "rows"}), flush=True)
    for name, r in res["rows"].items():
        print(f"{name:28s} below {r['below_neighbours']}/9  kl " + " ".join(f"{v:.4f}" for v in r["kl"]), flush=True)
    print(f"{'neighbours':28s}             " + " ".join(f"{v:.4f}" for v in res["rows"]["shipped meta"]["kl_neighbours"]))
    runs = [] if args.from_shipped_only else [(f"distil {w}x{args.depth}", w, None) for w in map(int, args.widths.split(","))]
    runs.append((f"distil {meta.actor.hidden[0]}x{len(meta.actor.hidden)} from shipped", meta.actor.hidden[0], meta))
    if args.widen:
        runs = [r for r in runs if r[2] is None] + [(f"distil {args.widen}x{len(meta.actor.hidden)} widened from shipped",
                                                     args.widen, widened(meta, args.widen, 5))]
    for name, w, init in runs:
        t1 = time.perf_counter()
        m, hist = distil(w, args.depth if init is None else len(init.actor.hidden), guides, x_train, side["d"],
                         args.epochs, seed=7, init=init, lr=args.lr, minibatch=args.minibatch)
        r = check(guides, meta_at(m), x_check)
        r.update({"train_loss_first_last": [hist[0], hist[-1]], "wall_s": time.perf_counter() - t1, "width": w})
        res["rows"][name] = r
        print(f"{name:28s} below {r['below_neighbours']}/9  kl " + " ".join(f"{v:.4f}" for v in r["kl"])
              + f"  loss {hist[0]:.4f}->{hist[-1]:.4f}  {r['wall_s']:.0f}s", flush=True)
        if args.json:
            Path(args.json).write_text(json.dumps(res, indent=1))
    if args.save:
        res["saved"] = save_measured(m, side, args.scenario, Path(args.save), args.episodes, name)
        print(json.dumps(res["saved"]["checks"]), flush=True)
        if args.json:
            Path(args.json).write_text(json.dumps(res, indent=1))


def save_measured(meta, side: dict, scenario: str, out: Path, episodes: int, label: str) -> dict:
    """``meta`` as a social.pt beside the shipped guides, measured by :func:`run.reevaluate`."""
    import shutil

    from isgmt_train.social.run import reevaluate
    from isgmt_train.weights import save_weights

    out.mkdir(parents=True, exist_ok=True)
    shipped = default_social_path(scenario)
    g = shipped.parent / side["guides_file"]
    for f in (g, g.with_suffix(".json")):  # the weights and their sidecar
        shutil.copy(f, out / f.name)
    keep = {k: v for k, v in side.items() if k not in ("format", "schema", "kind", "weights_sha256", "content_sha256",
                                                       "behaviour_table", "guide_reproduction", "interpolation")}
    keep["network"] = meta.actor.spec()
    keep["hidden"] = list(meta.actor.hidden)
    keep["distilled_after_training"] = label
    path = save_weights(out / "social.pt", meta.actor.state_dict(), keep, kind="social")
    path = reevaluate(path, n_episodes=episodes)
    _, new = load_weights(path, kind="social")
    checks = dict(new["behaviour_table"]["checks"])
    g = new["guide_reproduction"]
    checks["guides_below_neighbours"] = sum(x["kl_meta"] < x["kl_neighbours"] for x in g)
    checks["interpolation_between"] = new["interpolation"]["between"]
    return {"path": str(path), "checks": checks, "content_sha256": new["content_sha256"]}


if __name__ == "__main__":
    main()
