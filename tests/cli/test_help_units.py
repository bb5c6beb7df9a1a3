"""Units in brackets survive in every command's --help (rich markup used to swallow them)."""

from __future__ import annotations

from typer.testing import CliRunner

from isgmt_data.cli import app as data_app
from isgmt_train.cli import app as train_app


def test_bracketed_units_and_extras_are_printed():
    runner = CliRunner()
    nep = runner.invoke(train_app, ["nep", "--help"])
    assert nep.exit_code == 0
    assert "time limit [s]" in " ".join(nep.output.split())
    exp = runner.invoke(train_app, ["experiment", "--help"])
    assert "isgmt[ray]" in exp.output
    inspect = runner.invoke(data_app, ["inspect", "--help"])
    assert inspect.exit_code == 0
    assert "durations [s]" in " ".join(inspect.output.split())
