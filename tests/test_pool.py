"""When a spawned worker pool can start (isgmt_data._pool)."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _can_spawn(how: str) -> str:
    code = f"import sys; sys.path.insert(0, {str(REPO)!r}); from isgmt_data._pool import can_spawn; print(can_spawn())"
    if how == "stdin":
        return subprocess.run([sys.executable, "-"], input=code, capture_output=True, text=True).stdout.strip()
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip()


def test_a_script_from_stdin_cannot_spawn_but_python_c_can():
    assert _can_spawn("stdin") == "False"
    assert _can_spawn("-c") == "True"
