"""Fault injection: ``isgmt-train ceis`` killed with SIGKILL at random points, resumed after each.

The command runs in a child forked by a forkserver that has imported torch and SB3 already
(a child starts in milliseconds instead of the ~5 s of a fresh interpreter, and inherits no
threads of the pytest worker) and is killed
with SIGKILL, which no handler can catch: nothing is cleaned up. After every kill the
same command runs again with ``--resume``. Meanwhile a reader thread looks at ``--out``
(which holds an older finished run at first) over and over: every time, it must find the
old run whole or the new run whole. At the end, ``ego.pt``, every ``iter_k/ego.pt`` and
``ceis.json`` (timings aside) equal those of a run that was never stopped.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import shutil
import signal
import threading
import time

import numpy as np
import pytest

NAT = "normal:1.5,0.5"
KILLS = 24


def _argv(out, flag=None):
    # 8 rollouts of 512 env steps per round: a checkpoint after each
    argv = ["ceis", "--natural", NAT, "--timesteps", "4096", "--n-envs", "8", "--iterations", "2",
            "--pretrain-timesteps", "512", "--ce-episodes", "16", "--ce-final-episodes", "16",
            "--ce-max-iter", "1", "--check-episodes", "8", "--checkpoint-every", "1", "--seed", "0",
            "--time-limit", "5",
            "--out", str(out)]
    return argv + ([flag] if flag else [])


def _child(argv):
    import sys

    import torch

    torch.set_num_threads(1)
    sys.stdout = sys.stderr = open(os.devnull, "w")
    from isgmt_train.cli import run

    os._exit(run(argv))


def _spawn(argv):
    # forked from a clean forkserver that has imported torch and the CLI, not from the
    # pytest worker: a worker that has run torch's parallel ops (or any library's threads)
    # can leave a lock taken in a forked child, which then hangs (seen once in CI: a
    # child asleep on a futex for minutes)
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["torch", "stable_baselines3", "isgmt_train.cli"])
    p = ctx.Process(target=_child, args=(argv,))
    p.start()
    return p


def _content(doc):
    """ceis.json without timings and its folder."""
    if isinstance(doc, dict):
        return {k: _content(v) for k, v in doc.items()
                if k not in {"wall_time_s", "train_wall_s", "train_steps_per_s", "out_dir"}}
    if isinstance(doc, list):
        return [_content(v) for v in doc]
    return doc


def _read(fd, name):
    f = os.open(name, os.O_RDONLY, dir_fd=fd)
    try:
        chunks = []
        while b := os.read(f, 1 << 20):
            chunks.append(b)
        return b"".join(chunks)
    finally:
        os.close(f)


def _check_snapshot(out, old):
    """What a reader finds in ``out`` now: "old", "new" (each whole), "none"; raises if mixed or partial."""
    try:
        fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
    except FileNotFoundError:
        return "none"
    try:
        names = set(os.listdir(fd))
        assert not [n for n in names if n.endswith(".tmp")], names
        assert "checkpoint.pt" not in names, names
        doc = json.loads(_read(fd, "ceis.json"))
        if doc.get("old_run"):
            assert {n: _read(fd, n) for n in old if "/" not in n} == {n: b for n, b in old.items() if "/" not in n}
            return "old"
        for pt in ("ego.pt", "iter_1/ego.pt", "iter_2/ego.pt"):
            side = json.loads(_read(fd, pt[:-3] + ".json"))
            assert hashlib.sha256(_read(fd, pt)).hexdigest() == side["weights_sha256"], pt
        assert [h["k"] for h in doc["iterations"]] == [1, 2]
        return "new"
    except FileNotFoundError:
        return "gone"  # the folder this handle named was replaced and removed while reading
    finally:
        os.close(fd)


@pytest.mark.slow
def test_ceis_survives_sigkill_at_random_points(tmp_path):
    import stable_baselines3  # noqa: F401  (imported before forking: children start at once)
    import torch  # noqa: F401

    import isgmt_train.cli  # noqa: F401
    import isgmt_train.ego.ceis  # noqa: F401

    # the reference: never stopped (in a child too, so this process never starts torch threads)
    ref = tmp_path / "ref"
    p = _spawn(_argv(ref))
    p.join()
    assert p.exitcode == 0

    # --out holds an older finished run (marked), which the new one replaces
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    doc = json.loads((out / "ceis.json").read_text())
    (out / "ceis.json").write_text(json.dumps({**doc, "old_run": True}))
    old = {str(f.relative_to(out)): f.read_bytes() for f in out.rglob("*") if f.is_file()}

    seen: list[str] = []
    problems: list[str] = []
    stop = threading.Event()

    def reader():
        while not stop.is_set():
            try:
                seen.append(_check_snapshot(out, old))
            except Exception as exc:  # a half-written or mixed folder
                problems.append(repr(exc))
            time.sleep(0.005)

    t = threading.Thread(target=reader, daemon=True)
    t.start()
    rng = np.random.default_rng(12)
    partial = tmp_path / "out.partial"

    def mark():
        try:
            st = (partial / "checkpoint.pt").stat()
            return st.st_ino, st.st_mtime_ns
        except FileNotFoundError:
            return None

    def flag():
        # --overwrite until the new run has a staging folder; --resume after that
        return "--resume" if partial.exists() else "--overwrite"

    kills, finished, points = 0, False, []
    try:
        while kills < KILLS:
            before = mark()
            p = _spawn(_argv(out, flag()))
            if kills % 3 != 2:
                # at a random time: also early, before the child's first checkpoint
                p.join(timeout=float(rng.uniform(0.0, 1.0)))
            else:
                # at a random point in the stage after the child's first new checkpoint,
                # so that the run moves on through all its stages
                while p.is_alive() and mark() == before:
                    time.sleep(0.01)
                p.join(timeout=float(rng.uniform(0.0, 0.3)))
            if p.is_alive():
                os.kill(p.pid, signal.SIGKILL)
                p.join()
                assert p.exitcode == -signal.SIGKILL
                kills += 1
                points.append(mark())
            else:
                assert p.exitcode == 0
                finished = True
                break
        if not finished:
            p = _spawn(_argv(out, flag()))
            p.join()
            assert p.exitcode == 0
    finally:
        stop.set()
        t.join()

    assert kills >= 20, f"the run finished after {kills} kills; lower the kill delays"
    assert len(set(points) - {None}) >= 8  # the kills fell after many different checkpoints
    assert not problems, problems[:3]
    assert "old" in seen and _check_snapshot(out, old) == "new"
    assert not partial.exists()
    for pt in ("ego.pt", "iter_1/ego.pt", "iter_2/ego.pt"):
        assert (out / pt).read_bytes() == (ref / pt).read_bytes(), pt
    a, b = (json.loads((d / "ceis.json").read_text()) for d in (ref, out))
    assert _content(a) == _content(b)
    assert not [f for f in out.rglob("*") if f.name.endswith(".tmp") or f.name == "checkpoint.pt"]
