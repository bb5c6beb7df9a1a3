"""``--resume`` / ``--overwrite`` of the training commands, and folders committed in one step."""

from __future__ import annotations

import json
import threading

import pytest

from isgmt_data.cli.common import commit_folder, staging_folder
from isgmt_train.cli import run

NAT = "normal:1.5,0.5"
TINY = ["--natural", NAT, "--timesteps", "512", "--n-envs", "8", "--seed", "1"]


@pytest.fixture(autouse=True)
def _one_torch_thread(one_torch_thread):
    """Every test here runs torch on one thread (fixture in tests/conftest.py)."""


def _error(capsys) -> str:
    err = [ln for ln in capsys.readouterr().err.splitlines() if "error:" in ln]
    assert len(err) == 1, err
    return err[0]


def test_finished_out_is_refused_unless_overwrite_or_resume(tmp_path, capsys):
    out = tmp_path / "gep"
    assert run(["gep", *TINY, "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["ego.json", "ego.pt", "training.png"]
    assert not (tmp_path / "gep.partial").exists()  # committed: no staging folder left
    before = (out / "ego.pt").read_bytes()
    capsys.readouterr()
    assert run(["gep", *TINY, "--out", str(out)]) == 2
    assert "holds a finished run; pass --overwrite" in _error(capsys)
    assert run(["gep", *TINY, "--out", str(out), "--resume"]) == 0
    assert "nothing to resume" in capsys.readouterr().out
    assert run(["gep", *TINY, "--out", str(out), "--resume", "--overwrite"]) == 2
    assert "exclude each other" in _error(capsys)
    assert run(["gep", *TINY[:-1], "2", "--out", str(out), "--overwrite"]) == 0
    assert (out / "ego.pt").read_bytes() != before  # seed 2 replaced seed 1
    assert json.loads((out / "ego.json").read_text())["seed"] == 2


def test_an_interrupted_run_must_be_resumed_or_overwritten(tmp_path, capsys):
    out = tmp_path / "gep"
    (tmp_path / "gep.partial").mkdir()  # what an interrupted run leaves
    assert run(["gep", *TINY, "--out", str(out)]) == 2
    assert "interrupted run is kept in" in _error(capsys) and not out.exists()
    assert run(["gep", *TINY, "--out", str(out), "--resume"]) == 0  # no checkpoint yet: starts
    assert (out / "ego.pt").is_file() and not (tmp_path / "gep.partial").exists()
    assert not (out / "checkpoint.pt").exists()


def _read_all(target, names):
    """Read the files of the folder at ``target`` through one handle of it (as a reader that
    opened the folder once, or cd'ed into it): one snapshot of the folder."""
    import os

    fd = os.open(target, os.O_RDONLY | os.O_DIRECTORY)
    try:
        out = set()
        for n in names:
            f = os.open(n, os.O_RDONLY, dir_fd=fd)
            try:
                out.add(os.read(f, 100).decode())
            finally:
                os.close(f)
        return out
    finally:
        os.close(fd)


def test_commit_folder_readers_see_old_or_new_never_a_mix(tmp_path):
    """A reader reading the target's three files while it is replaced 200 times."""
    import os

    target = tmp_path / "out"
    names = ("a.txt", "b.txt", "c.txt")

    def write(version: int) -> None:
        staging = staging_folder(target)
        for name in names:
            (staging / name).write_text(str(version))
        commit_folder(staging, target)

    write(0)
    seen: list[set[str]] = []
    gone = [0]
    stop = threading.Event()

    def reader() -> None:
        while not stop.is_set():
            try:
                seen.append(_read_all(target, names))
            except FileNotFoundError:  # the handle was of an old folder, removed under it
                gone[0] += 1

    t = threading.Thread(target=reader)
    t.start()
    for v in range(1, 201):
        write(v)
        os.sched_yield()
    stop.set()
    t.join()
    assert (target / "a.txt").read_text() == "200"
    assert len(seen) > 50 and all(len(s) == 1 for s in seen)  # one version per read: never mixed
    assert len({next(iter(s)) for s in seen}) > 1  # the reader did see the folder change
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging or old folder left


def test_staging_with_carry_over_keeps_other_files(tmp_path):
    target = tmp_path / "pol"
    target.mkdir()
    (target / "ego.pt").write_bytes(b"weights")
    (target / "report.json").write_text("old")
    staging = staging_folder(target, carry_over=True)
    (staging / "report.json").unlink()
    (staging / "report.json").write_text("new")
    assert (target / "report.json").read_text() == "old"  # the link was replaced, not written through
    commit_folder(staging, target)
    assert (target / "ego.pt").read_bytes() == b"weights" and (target / "report.json").read_text() == "new"


@pytest.mark.parametrize("exists", [True, False])
def test_a_signal_during_the_commit_arrives_after_it(tmp_path, monkeypatch, exists):
    """SIGINT in the middle of commit_folder: the new folder is in place and named as kept
    before the interruption is raised, and the hint about the old output is gone."""
    import os
    import signal

    from isgmt_data.cli import common

    target = tmp_path / "out"
    if exists:
        target.mkdir()
        (target / "a.txt").write_text("old")
    staging = staging_folder(target)
    (staging / "a.txt").write_text("new")
    sent = []

    def signal_once() -> None:
        if not sent:  # one signal: a second one kills at once, by design
            sent.append(True)
            os.kill(os.getpid(), signal.SIGINT)  # arrives while the swap is under way

    rename, exchange = os.rename, common._exchange
    monkeypatch.setattr(common.os, "rename", lambda a, b: (signal_once(), rename(a, b))[1])
    # the swap of renameat2, where there is one, is the first step of replacing a folder
    monkeypatch.setattr(common, "_exchange", lambda a, b: (signal_once(), exchange(a, b))[1])
    common._kept.clear()
    common._hints.clear()
    common.interrupt_hint("--out is unchanged", until_committed=target)
    common.interrupt_hint("another hint")
    previous = common._install_interrupt_handlers()
    try:
        with pytest.raises(common.Interrupted):
            commit_folder(staging, target)
        message = common.interruption_message("prog", signal.SIGINT)
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
        common._kept.clear()
        common._hints.clear()
    assert (target / "a.txt").read_text() == "new" and not staging.exists()
    assert message == f"prog: interrupted (SIGINT); kept {target}; another hint"
