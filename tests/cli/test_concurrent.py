"""Two runs on one output: the second is refused with one line naming the first (issue 12).

The lock is an OS lock (``fcntl.flock``) held by a real process: these tests start that
process, kill it with SIGKILL, and show that no stale lock is left behind.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from isgmt_data._atomic import lock_file, output_lock
from isgmt_data.cli import run as run_data
from isgmt_data.cli.common import leftovers
from isgmt_data.errors import InputError
from isgmt_train.cli import run as run_train

REPO = Path(__file__).resolve().parents[2]
NAT = "normal:1.5,0.5"
ENV = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def _wait_for_holder(target: Path, proc: subprocess.Popen, timeout: float = 180) -> dict:
    """Wait until ``proc`` holds the lock of ``target``; return what the lock file says."""
    deadline = time.monotonic() + timeout
    path = lock_file(target)
    while True:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the first run never took its lock"
        try:
            doc = json.loads(path.read_text())
            if doc["pid"] == proc.pid:
                return doc
        except (FileNotFoundError, ValueError, KeyError):
            pass
        time.sleep(0.05)


def _hold(target: Path, fork_child: bool = False) -> subprocess.Popen:
    """A process that takes the lock of ``target`` and sleeps (optionally after forking)."""
    code = textwrap.dedent(f"""
        import os, sys, time
        from isgmt_data._atomic import output_lock
        with output_lock({str(target)!r}):
            if {fork_child!r} and os.fork() == 0:
                print("ready", flush=True)  # after fork() returned here: its hooks have run
                time.sleep(600)  # a worker that outlives its parent
                os._exit(0)
            print("ready", flush=True)
            time.sleep(600)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    _wait_for_holder(target, proc)
    # the lock shows before the fork: a holder killed before its child exists, or before
    # the child's at-fork hook has let go of the lock, would not test the child
    for _ in range(2 if fork_child else 1):
        assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
    return proc


def _kill(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_lock_is_reentrant_and_removed_on_release(tmp_path):
    target = tmp_path / "out"
    with output_lock(target) as path:
        doc = json.loads(path.read_text())
        assert doc["pid"] == os.getpid() and doc["host"] and doc["started"].endswith("UTC")
        with output_lock(target):  # the same process: fine
            pass
        assert path.exists()
    assert not path.exists()


def test_a_held_lock_refuses_another_process_and_dies_with_it(tmp_path):
    target = tmp_path / "out"
    holder = _hold(target)
    try:
        with pytest.raises(InputError, match=rf"--out {target} is being written by another run "
                           rf"\(pid {holder.pid} on host .*\); wait for it to end"):
            with output_lock(target):
                pass
    finally:
        _kill(holder)
    assert lock_file(target).exists()  # SIGKILL: the file stays, the lock does not
    with output_lock(target):
        pass


def test_a_forked_worker_does_not_keep_the_lock(tmp_path):
    """Children forked while the lock is held drop it: the lock ends with its taker."""
    target = tmp_path / "out"
    holder = _hold(target, fork_child=True)
    try:
        _kill(holder)
        with output_lock(target):  # the forked child still sleeps
            pass
    finally:
        os.killpg(holder.pid, signal.SIGKILL)  # the orphaned child, by its session


def _commands(tmp: Path) -> list[tuple[str, list[str], Path]]:
    """(tool, argv, the output the command locks) for every command that writes."""
    (tmp / "x.zip").write_bytes(b"PK")
    (tmp / "betas.parquet").write_bytes(b"not read: the lock comes first")
    return [
        ("data", ["synth", "--out", str(tmp / "root")], tmp / "root"),
        ("data", ["synth", "--out", str(tmp)], tmp / "inD-dataset-v1.1"),  # a parent folder
        ("data", ["extract", "--dataset", "inD", "--location", "heckstrasse", "--root", str(tmp),
                  "--out", str(tmp / "b.parquet")], tmp / "b.parquet"),
        ("data", ["fit-kde", str(tmp / "betas.parquet"), "--out", str(tmp / "k.pkl")], tmp / "k.pkl"),
        ("data", ["fit-kde", str(tmp / "betas.parquet"), "--split", "train,test", "--out",
                  str(tmp / "parts")], tmp / "parts"),
        *[("train", [scheme, "--natural", NAT, "--out", str(tmp / "run")], tmp / "run")
          for scheme in ("gep", "gis", "nep", "ceis")],
        ("train", ["evaluate", "--ego", "scripted-careful", "--natural", NAT, "--out",
                   str(tmp / "ev")], tmp / "ev"),
        ("train", ["import-sb3", str(tmp / "x.zip"), "--scenario", "t-intersection", "--out",
                   str(tmp / "imp")], tmp / "imp"),
        ("train", ["experiment", "table1", "--budget", "small", "--out", str(tmp / "exp")], tmp / "exp"),
    ]


def test_every_writing_command_refuses_an_output_in_use(tmp_path, capsys):
    for tool, argv, target in _commands(tmp_path):
        holder = _hold(target)
        try:
            code = (run_data if tool == "data" else run_train)(argv)
            err = _one_error_line(capsys)
            assert code == 2, (argv, err)
            assert f"is being written by another run (pid {holder.pid} on host" in err, (argv, err)
            assert "wait for it to end, or choose another --out" in err
        finally:
            _kill(holder)
        assert not target.exists(), argv  # nothing was written


def _start(tool: str, args: list[str], cwd: Path) -> subprocess.Popen:
    pkg = "isgmt_data" if tool == "data" else "isgmt_train"
    code = f"import sys; from {pkg}.cli import main; main(sys.argv[1:])"
    return subprocess.Popen([sys.executable, "-c", code, *args], cwd=cwd, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize(
    ("tool", "args", "locked"),
    [
        ("data", ["synth", "--out", "ds", "--recordings", "3", "--duration", "3600"],
         "ds"),
        ("train", ["gep", "--natural", NAT, "--timesteps", "100000000", "--n-envs", "8",
                   "--out", "run"], "run"),
    ],
)
def test_two_real_runs_on_one_out(tmp_path, tool, args, locked):
    """Two processes of one command: the second exits 2 naming the first; the first is unharmed."""
    first = _start(tool, args, tmp_path)
    try:
        doc = _wait_for_holder(tmp_path / locked, first)
        assert doc["command"].endswith(" ".join(args))
        second = _start(tool, args, tmp_path)
        _out, err = second.communicate(timeout=300)
        assert second.returncode == 2, err
        line = err.strip()
        assert len(line.splitlines()) == 1 and "Traceback" not in line
        assert f"(pid {first.pid} on host {doc['host']}, since {doc['started']}: " in line
        assert first.poll() is None  # still working
    finally:
        _kill(first)
    with output_lock(tmp_path / locked):  # killed: no stale lock
        pass


def test_a_killed_evaluation_leaves_a_partial_folder_the_next_run_removes(tmp_path, capsys):
    """SIGKILL while the report is being written: --out is intact, the leftover is cleared."""
    out = tmp_path / "ev"
    out.mkdir()
    (out / "notes.txt").write_text("the user's file, kept by every commit")
    args = ["evaluate", "--ego", "scripted-careful", "--natural", NAT, "--episodes", "30",
            "--ce-episodes", "20", "--max-iter", "1", "--time-limit", "6", "--out", str(out)]
    marker = tmp_path / "report-written"
    code = textwrap.dedent(f"""
        import sys, time
        from pathlib import Path
        import isgmt_train.evaluation.report as report

        write = report.write_report

        def write_then_hang(*a, **k):
            path = write(*a, **k)
            Path({str(marker)!r}).write_text(str(path))
            time.sleep(600)  # killed here: the staging folder is complete but not committed

        report.write_report = write_then_hang
        from isgmt_train.cli import main
        main(sys.argv[1:])
    """)
    proc = subprocess.Popen([sys.executable, "-c", code, *args], env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while not marker.exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.1)
    finally:
        _kill(proc)
    stale = leftovers(out)
    assert len(stale) == 1 and stale[0].name.endswith(".partial")
    assert (stale[0] / "report.json").is_file()
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]  # --out unchanged
    assert run_train(args) == 0
    err = capsys.readouterr().err
    assert f"note: removed {stale[0]}, left by an interrupted run of --out {out}" in err
    assert leftovers(out) == [] and not lock_file(out).exists()
    assert (out / "report.json").is_file() and (out / "notes.txt").exists()
