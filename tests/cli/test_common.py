"""Shared CLI behaviour: one-line errors with exit code 2, --debug tracebacks, atomic output."""

import pytest
import typer

from isgmt_data._atomic import atomic_path, write_text_atomic
from isgmt_data.cli.common import new_app, run_app
from isgmt_data.errors import InputError


@pytest.fixture()
def app():
    app = new_app("test app")

    @app.command()
    def square(n: int = typer.Option(2, help="a number")) -> None:
        """Print n²."""
        if n < 0:
            raise InputError(f"--n must be >= 0, got {n}; pass a non-negative number")
        print(n * n)

    @app.command()
    def missing() -> None:
        """Open a file that is not there."""
        open("/nonexistent/isgmt/file.csv")

    return app


def test_success_exit_zero(app, capsys):
    assert run_app(app, ["square", "--n", "3"], "prog") == 0
    assert capsys.readouterr().out.strip() == "9"


def test_user_error_is_one_line_exit_2(app, capsys):
    assert run_app(app, ["square", "--n", "-1"], "prog") == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("prog: error: --n must be >= 0")
    assert "\n" not in err and "Traceback" not in err


def test_bad_argument_is_one_line_exit_2(app, capsys):
    assert run_app(app, ["square", "--n", "abc"], "prog") == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--n" in err
    assert run_app(app, ["nosuchcommand"], "prog") == 2


def test_missing_file_is_exit_2(app, capsys):
    assert run_app(app, ["missing"], "prog") == 2
    assert "/nonexistent/isgmt/file.csv" in capsys.readouterr().err


def test_debug_shows_traceback(app):
    with pytest.raises(InputError):
        run_app(app, ["square", "--n", "-1", "--debug"], "prog")


def test_help_exits_zero(app, capsys):
    assert run_app(app, ["square", "--help"], "prog") == 0
    assert "a number" in capsys.readouterr().out


def test_atomic_write_keeps_previous_file_on_failure(tmp_path):
    target = tmp_path / "out.txt"
    write_text_atomic(target, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_entry_points_show_help(capsys):
    from isgmt_data.cli import run as run_data
    from isgmt_train.cli import run as run_train

    assert run_data(["--help"]) == 0
    assert "betas.parquet" in capsys.readouterr().out
    assert run_train(["--help"]) == 0
    assert "importance sampling" in capsys.readouterr().out


def test_atomic_write_has_ordinary_permissions(tmp_path):
    import os
    import stat

    target = tmp_path / "plain.txt"
    write_text_atomic(target, "x")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask


def test_a_listed_command_module_that_does_not_exist_fails_loudly():
    from isgmt_data.cli.common import register_commands

    with pytest.raises(ModuleNotFoundError, match="no_such_command"):
        register_commands("isgmt_data.cli", ("inspect", "no_such_command"))


def test_no_arguments_show_the_help_and_exit_2(capsys):
    """No arguments: the help, exit 2 (click's usage-error code), no empty 'error:' line."""
    from isgmt_data.cli import run as run_data
    from isgmt_train.cli import run as run_train

    for run in (run_data, run_train):
        assert run([]) == 2
        out, err = capsys.readouterr()
        assert "Usage:" in out + err and "Commands" in out + err
        assert "error:" not in err


def test_progress_never_passes_its_total():
    from isgmt_data.cli.common import progress

    with progress(disable=True) as bar:
        task = bar.add_task("steps", total=900_000)
        bar.update(task, completed=906_208)
        assert bar.tasks[0].completed == 900_000
        bar.advance(task, 5)
        assert bar.tasks[0].completed == 900_000


def test_closed_stdout_loses_no_output(tmp_path):
    """``fit-kde --plot kde.png | head -1``: the reader goes away, the plot is still written."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parents[1] / "density"))
    from betas_factory import make_betas_table, write_betas

    write_betas(tmp_path / "betas.parquet", make_betas_table(200, seed=0))
    repo = Path(__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(repo))
    code = "import sys; from isgmt_data.cli import main; main(sys.argv[1:])"
    proc = subprocess.Popen([sys.executable, "-c", code, "fit-kde", "--plot", "kde.png"], cwd=tmp_path,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader has gone before the first line
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=300) == 0, err
    assert (tmp_path / "kde.pkl").is_file() and (tmp_path / "kde.png").is_file()
    assert "Traceback" not in err and "BrokenPipe" not in err
