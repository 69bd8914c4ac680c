"""`rlcourse doctor` names a wrong MUJOCO_GL instead of calling MuJoCo missing."""

import os
import subprocess
import sys

import pytest

from rlcourse import headless


def doctor(mujoco_gl):
    env = dict(os.environ, MUJOCO_GL=mujoco_gl)
    return subprocess.run([sys.executable, "-m", "rlcourse_machinery.cli", "doctor", "--no-render"],
                          capture_output=True, text=True, timeout=300, env=env)


@pytest.mark.slow
def test_a_value_mujoco_refuses_is_named_with_the_values_it_takes():
    result = doctor("nonsense")
    out = result.stdout
    assert result.returncode == 1, out + result.stderr
    assert "[FAIL] MUJOCO_GL: 'nonsense'" in out, out
    for backend in ("egl", "osmesa", "glfw"):
        assert backend in out
    # not the misleading diagnoses it gave before: mujoco is installed and fine
    assert "missing" not in out and "reinstall" not in out and "[ok] MUJOCO_GL" not in out, out
    assert "mujoco               3." in out, out


@pytest.mark.slow
def test_a_value_only_gymnasium_refuses_fails_the_check_too():
    """`import mujoco` accepts 'EGL' (it lower-cases), Gymnasium's renderer does not."""
    result = doctor("EGL")
    assert result.returncode == 1, result.stdout + result.stderr
    assert "[FAIL] MUJOCO_GL: 'EGL'" in result.stdout and "egl" in result.stdout


@pytest.mark.parametrize("value, problem, refused", [
    ("egl", False, False), ("osmesa", False, False), ("glfw", False, False),
    ("nonsense", True, True), ("", True, False), ("EGL", True, False), ("1", True, False),
])
def test_mujoco_gl_problem(value, problem, refused):
    message = headless.mujoco_gl_problem(value)
    assert (message is not None) == problem
    if message:
        assert "\n" not in message and f"MUJOCO_GL={value!r}" in message
        assert all(name in message for name in ("egl", "osmesa", "glfw"))
    if sys.platform.startswith("linux"):
        assert headless.mujoco_refuses_import(value) == refused


def test_jupytext_is_reported_because_it_stops_run_all_in_the_lab(monkeypatch):
    from rlcourse_machinery import doctor as module

    real = module._installed
    if real("jupytext") == "missing":           # this machine: no such check at all
        assert "no jupytext" not in {name for name, *_ in module.doctor(render=False).checks}
    monkeypatch.setattr(module, "_installed",
                        lambda name: "1.19.8" if name == "jupytext" else real(name))
    report = module.doctor(render=False)
    failed = [(name, detail, hint) for name, ok, detail, hint in report.checks if not ok]
    assert not report.ok
    assert any("jupytext 1.19.8" in detail and "uninstall jupytext" in hint
               for _, detail, hint in failed), failed
