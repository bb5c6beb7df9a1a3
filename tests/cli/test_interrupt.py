"""SIGINT and SIGTERM stop every command with one line on stderr and exit code 130."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from isgmt_data.cli import common

REPO = Path(__file__).resolve().parents[2]
needs_proc = pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc")


def _catches(pid: int, sig: int) -> bool:
    """Whether process ``pid`` has a handler for ``sig`` (Linux: SigCgt in /proc)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    mask = int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt")), 16)
    return bool(mask >> (sig - 1) & 1)


def _start(args: list[str], cwd: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    code = "import sys; from isgmt_data.cli import main; main(sys.argv[1:])"
    proc = subprocess.Popen([sys.executable, "-c", code, *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # wait for run_app's handlers (SIGTERM is caught only by them), not a fixed sleep
    deadline = time.monotonic() + 120
    while not _catches(proc.pid, signal.SIGTERM):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the command never installed its signal handlers"
        time.sleep(0.05)
    time.sleep(0.5)  # into the work itself
    return proc


@needs_proc
@pytest.mark.parametrize("sig, debug", [(signal.SIGINT, False), (signal.SIGTERM, False),
                                        (signal.SIGINT, True)])
def test_signal_prints_one_line_and_exits_130(tmp_path, sig, debug):
    args = ["synth", "--out", str(tmp_path / "ds"), "--recordings", "3", "--duration", "3600"]
    proc = _start(args + (["--debug"] if debug else []), tmp_path)
    proc.send_signal(sig)
    _out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    last = err.strip().splitlines()[-1]
    assert last == f"isgmt-data: interrupted ({signal.Signals(sig).name}); nothing written", err
    if debug:
        assert "Traceback" in err
    else:
        assert "Traceback" not in err
    assert not list(tmp_path.rglob("*.tmp"))


def test_message_names_what_was_kept(tmp_path):
    common._kept.clear()
    common._watched.clear()
    common._hints.clear()
    common.watch_folder(tmp_path)
    (tmp_path / "iter_1").mkdir()
    (tmp_path / "iter_1" / "ego.pt").write_bytes(b"x")
    (tmp_path / ".ego.json.123.tmp").write_bytes(b"half")
    common.keep("kde.pkl")
    msg = common.interruption_message("prog", signal.SIGTERM)
    common._kept.clear()
    common._watched.clear()
    assert msg == (f"prog: interrupted (SIGTERM); kept kde.pkl; 1 complete file(s) in {tmp_path} "
                   "(iter_1/ego.pt); the set is incomplete")
    assert "\n" not in msg


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_an_interrupt_swallowed_in_a_callback_stops_at_the_next_progress_update(capsys):
    """SIGINT inside a __del__ (or an import lock's callback) is only "ignored" there by
    Python; the command must still stop, at its next progress update (seen in CI: synth
    ran on for minutes after a SIGINT that landed in an import)."""
    app = common.new_app("test")
    reached = []

    @app.command("work")
    def work() -> None:
        class Dropper:
            def __del__(self):
                signal.raise_signal(signal.SIGINT)  # the handler's Interrupted is ignored here

        Dropper()
        reached.append("after the swallowed signal")
        with common.progress() as bar:
            task = bar.add_task("work", total=3)
            bar.advance(task)
            reached.append("after the update")

    @app.command("other")
    def other() -> None:
        """A second command, so that 'work' is a subcommand."""

    assert common.run_app(app, ["work"], "prog") == 130
    assert reached == ["after the swallowed signal"]
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1] == "prog: interrupted (SIGINT); nothing written"
    assert common.run_app(app, ["other"], "prog") == 0  # the next command starts clean
