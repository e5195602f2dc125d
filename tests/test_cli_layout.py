"""The package boundaries and the command-line dispatcher."""

import subprocess
import sys

import pytest

from drivesim_cli import SUBCOMMANDS, main


def _modules_loaded_by(import_stmt: str) -> set[str]:
    code = f"import sys; {import_stmt}; print(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return {m.split(".")[0] for m in out.stdout.split()}


@pytest.mark.parametrize(
    "package, forbidden",
    [
        ("drivesim", {"agents", "scenarios", "drivesim_cli"}),
        ("agents", {"drivesim", "scenarios", "drivesim_cli"}),
        ("scenarios", {"agents", "drivesim_cli"}),
    ],
)
def test_packages_keep_to_their_own_job(package, forbidden):
    loaded = _modules_loaded_by(f"import {package}")
    assert package in loaded
    assert not (loaded & forbidden), f"importing {package} pulled in {sorted(loaded & forbidden)}"


def test_help_lists_every_command(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for name in SUBCOMMANDS:
        assert name in out


def test_unknown_command_is_an_error(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["fly"])
    assert exit_info.value.code == 2
    assert "fly" in capsys.readouterr().err


def test_console_script_runs_as_module():
    out = subprocess.run([sys.executable, "-m", "drivesim_cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    assert "regress" in out.stdout
