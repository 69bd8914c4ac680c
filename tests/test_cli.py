"""The `rlcourse` command: help everywhere, usage errors exit 2, doctor, lab under CI."""

import os
import subprocess
import sys

import pytest

from rlcourse.cli import build_parser


def run(*args, env=None):
    return subprocess.run([sys.executable, "-m", "rlcourse.cli", *args], capture_output=True,
                          text=True, timeout=300, env=env)


def subcommands():
    parser = build_parser([])
    action = next(a for a in parser._actions if a.dest == "command")
    for name, sub in action.choices.items():
        yield (name,)
        for nested in sub._actions:
            if getattr(nested, "choices", None) and nested.dest == "name":
                for child in nested.choices:
                    yield (name, child)


@pytest.mark.parametrize("command", list(subcommands()), ids=" ".join)
def test_every_subcommand_has_help(command):
    with pytest.raises(SystemExit) as stop:
        build_parser(command).parse_args([*command, "--help"])
    assert stop.value.code == 0


def test_unknown_command_is_a_usage_error():
    assert run("fly").returncode == 2
    assert run("bench", "no-such-benchmark").returncode == 2


def test_doctor_passes_here():
    result = run("doctor")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "FetchSlide-v4 builds" in result.stdout and "headless render" in result.stdout


def test_doctor_fails_with_a_hint_when_rendering_cannot_work():
    env = dict(os.environ, MUJOCO_GL="no-such-backend")
    result = run("doctor", env=env)
    assert result.returncode == 1 and "fix:" in result.stdout


def test_lab_under_ci_reports_instead_of_blocking():
    result = run("lab", env=dict(os.environ, CI="true"))
    assert result.returncode == 0 and "not starting JupyterLab" in result.stdout


def test_lab_accepts_jupyterlab_options_before_a_path():
    """argparse must not see JupyterLab's options (it rejected --no-browser, --port 8890)."""
    result = run("lab", "--no-browser", "--port", "8890", "--ip=0.0.0.0",
                 "notebooks/00_start_here.ipynb", "--allow-root", env=dict(os.environ, CI="1"))
    assert result.returncode == 0 and "not starting JupyterLab" in result.stdout, result.stderr


def test_help_is_plain_text():
    result = run("--help")
    assert result.returncode == 0 and "`" not in result.stdout, result.stdout
    lab_help = run("lab", "--help").stdout
    assert "unchanged" in lab_help and "`" not in lab_help


def test_doctor_names_versions_ci_did_not_test(tmp_path):
    from rlcourse.doctor import untested_versions

    constraints = tmp_path / "constraints.txt"
    constraints.write_text("# python 3.11\nnumpy==0.0.1\nno-such-package==1.0\n")
    [(name, installed, tested)] = untested_versions(constraints)
    assert (name, tested) == ("numpy", "0.0.1") and installed != "0.0.1"
