"""pyproject.toml and environment.yml install the same things; the README's commands hold."""

import json
import re
import sys
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

try:
    import tomllib  # Python 3.11+
except ModuleNotFoundError:  # Python 3.10: pytest itself depends on tomli there
    import tomli as tomllib

from rlcourse_machinery.exercises import KERNELSPEC

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted(path for folder in ("notebooks", "solutions", "exercises")
                   for path in (ROOT / folder).glob("[0-9][0-9]_*.ipynb"))


def pip_section(text):
    lines, inside = [], False
    for line in text.splitlines():
        if re.match(r"^\s*- pip:\s*$", line):
            inside = True
        elif inside and re.match(r"^\s+- ", line):
            lines.append(line.split("- ", 1)[1].strip())
        elif inside and line.strip() and not line.startswith(" "):
            inside = False
    return lines


def test_environment_yml_lists_exactly_the_pyproject_dependencies():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    wanted = project["dependencies"] + project["optional-dependencies"]["dev"]
    listed = pip_section((ROOT / "environment.yml").read_text())
    assert "-e ." in listed, "environment.yml must install the course package itself"
    assert "-c constraints.txt" in listed, "environment.yml must install CI's versions"
    assert sorted(x for x in listed if x not in ("-e .", "-c constraints.txt")) == sorted(wanted)


# --- constraints.txt: the exact versions CI tested -------------------------------------------

def constraints():
    text = (ROOT / "constraints.txt").read_text()
    pins = {}
    for line in text.splitlines():
        if line.strip() and not line.startswith("#"):
            name, version = line.split("==")
            pins[canonicalize_name(name)] = version
    python = re.search(r"^# python (\d+\.\d+)$", text, re.M)
    return pins, python and python.group(1)


def project_requirements():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return [Requirement(r) for r in project["dependencies"] + project["optional-dependencies"]["dev"]]


def test_constraints_pin_every_dependency_within_pyproject_ranges():
    pins, _ = constraints()
    for requirement in project_requirements():
        if requirement.marker is not None and not requirement.marker.evaluate():
            continue
        name = canonicalize_name(requirement.name)
        assert name in pins, f"constraints.txt does not pin {name}: python3 tools/setup.py --write-constraints"
        assert requirement.specifier.contains(pins[name], prereleases=True), \
            f"constraints.txt pins {name}=={pins[name]}, outside pyproject.toml's {requirement}"


def test_constraints_are_recorded_for_the_python_of_environment_yml():
    _, python = constraints()
    conda_python = re.search(r"^\s*- python=(\d+\.\d+)\s*$", (ROOT / "environment.yml").read_text(), re.M)
    assert python and conda_python and python == conda_python.group(1)


def test_constraints_pin_exact_public_versions():
    pins, _ = constraints()
    assert "rlcourse" not in pins and len(pins) > 50  # the whole tree, not only the direct deps
    for name, version in pins.items():
        assert str(Version(version)) == version and Version(version).local is None, (name, version)


def test_installed_versions_are_the_recorded_ones():
    """What CI tested is what constraints.txt says (the set-up installs with it)."""
    pins, python = constraints()
    if f"{sys.version_info[0]}.{sys.version_info[1]}" != python:
        pytest.skip(f"constraints.txt records Python {python}'s versions; this is Python "
                    f"{sys.version_info[0]}.{sys.version_info[1]}")
    differ = []
    for name, version in pins.items():
        try:
            installed = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue  # a package of another platform, or pulled in only elsewhere
        if Version(installed).public != version:
            differ.append(f"{name} {installed} (recorded {version})")
    assert not differ, ("installed versions differ from constraints.txt: run "
                        "`python3 tools/setup.py`, or record new ones with "
                        "`python3 tools/setup.py --write-constraints`: " + ", ".join(differ))


def test_mujoco_is_pinned_below_3_12():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    [mujoco] = [d for d in project["dependencies"] if d.startswith("mujoco")]
    assert "<3.12" in mujoco


def test_readme_quick_start_is_two_commands_and_ci_runs_them():
    readme = (ROOT / "README.md").read_text()
    block = readme.split("## Quick start", 1)[1].split("```", 2)[1]
    commands = [line for line in block.splitlines()[1:] if line.strip() and not line.startswith("#")]
    assert len(commands) == 2, commands
    ci_lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    for command in commands:
        assert command.strip() in ci_lines, f".ci/run must run the README's {command!r}"
    assert commands[0] == "python3 tools/setup.py" and (ROOT / "tools" / "setup.py").is_file()


def test_notebooks_are_small():
    for path in sorted(ROOT.glob("*/[0-9][0-9]_*.ipynb")):
        assert path.stat().st_size < 1_000_000, f"{path} is over 1 MB"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_notebook_has_kernel_metadata(path):
    """Without kernelspec/language_info, JupyterLab marks a notebook modified on opening."""
    metadata = json.loads(path.read_text(encoding="utf-8"))["metadata"]
    assert metadata.get("kernelspec") == KERNELSPEC, \
        f"{path}: run `python tools/execute_notebooks.py {path.relative_to(ROOT)}`"
    info = metadata.get("language_info", {})
    assert info.get("name") == "python" and info.get("file_extension") == ".py" \
        and re.fullmatch(r"3\.\d+\.\d+", info.get("version", "")), (path, info)


def test_there_are_notebooks_to_check():
    assert {p.parent.name for p in NOTEBOOKS} == {"notebooks", "solutions", "exercises"}


# --- the package's own map of its modules -------------------------------------------------

def test_the_plotting_docstring_lists_exactly_the_plotting_modules():
    import rlcourse.plotting as plotting

    listed = set(re.findall(r"^    (\w+)\.py  ", plotting.__doc__, re.M))
    present = {p.stem for p in Path(plotting.__file__).parent.glob("*.py")} - {"__init__"}
    assert listed == present, (f"rlcourse/plotting/__init__.py's docstring lists {sorted(listed)}, "
                               f"the folder holds {sorted(present)}")


# --- tools/setup.py, the README's first command ----------------------------------------------

@pytest.fixture
def setup_script(monkeypatch):
    """tools/setup.py as a module, with pip replaced by a recorder (nothing is installed)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("course_setup", ROOT / "tools" / "setup.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.calls = []

    def pip(*args, output=None):
        constraints = [Path(a).read_text() for a in args if a.endswith("constraints.txt")]
        module.calls.append((args, constraints))
        if output is not None and getattr(module, "pip_output", None):
            output.extend(module.pip_output.pop(0))
        return module.pip_status.pop(0) if getattr(module, "pip_status", None) else 0

    monkeypatch.setattr(module, "pip", pip)
    monkeypatch.setattr(module, "say", lambda text="": None)
    return module


def test_setup_installs_the_cpu_torch_on_linux_without_nvidia(setup_script, monkeypatch):
    monkeypatch.setattr(setup_script, "installed_version", lambda name: None)
    monkeypatch.setattr(setup_script, "has_nvidia_driver", lambda: False)
    monkeypatch.setattr(sys, "platform", "linux")
    setup_script.install_torch("2.13.0")
    [(args, _)] = setup_script.calls
    assert args == ("torch==2.13.0", "--index-url", "https://download.pytorch.org/whl/cpu")


def test_setup_uses_the_default_index_where_a_gpu_can_use_cuda(setup_script, monkeypatch):
    monkeypatch.setattr(setup_script, "installed_version", lambda name: None)
    monkeypatch.setattr(setup_script, "has_nvidia_driver", lambda: True)
    monkeypatch.setattr(sys, "platform", "linux")
    setup_script.install_torch("2.13.0")
    assert setup_script.calls[0][0] == ("torch==2.13.0",)


def test_setup_keeps_an_installed_torch_and_pins_the_course_to_it(setup_script, monkeypatch):
    monkeypatch.setattr(setup_script, "installed_version",
                        lambda name: "2.5.1+cu121" if name == "torch" else None)
    line = setup_script.install_torch("2.13.0")
    assert line == "torch==2.5.1+cu121" and setup_script.calls == []
    setup_script.install_course(line)
    [(args, [constraints])] = setup_script.calls
    assert args[:2] == ("-e", ".[dev]")
    assert "torch==2.5.1+cu121" in constraints.splitlines()  # never replaced by 2.13.0
    assert "torch==2.13.0" not in constraints and "numpy==" in constraints


def test_setup_falls_back_to_the_ranges_when_the_pins_do_not_install(setup_script):
    setup_script.pip_status = [1, 0]
    setup_script.install_course("torch==2.13.0")
    (first, _), (second, constraints) = setup_script.calls
    assert "-c" in first and second == ("-e", ".[dev]", "torch==2.13.0") and constraints == []


# what pip 26 printed on Debian's Python 3.11.2 (soupsieve 4.1.5 needs Python >= 3.11.5)
PIP_NO_RELEASE = """ERROR: Cannot install nbconvert because these package versions have conflicting dependencies.

The conflict is caused by:
    beautifulsoup4 4.15.0 depends on soupsieve>=1.6.1
    The user requested (constraint) soupsieve==4.1.5

Additionally, some packages in these conflicts have no matching distributions available for your environment:
    soupsieve

To fix this you could try to:
""".splitlines(keepends=True)


def test_setup_lets_go_only_of_the_pins_this_python_cannot_install(setup_script):
    assert setup_script.unavailable(PIP_NO_RELEASE) == {"soupsieve"}
    assert setup_script.unavailable(["ERROR: No matching distribution found for Soup_Sieve==4.1.5\n"]) \
        == {"soup-sieve"}
    setup_script.pip_status, setup_script.pip_output = [1, 0], [PIP_NO_RELEASE]
    setup_script.install_course("torch==2.13.0")
    (_, [first]), (second, [constraints]) = setup_script.calls
    assert "soupsieve==" in first and "-c" in second
    assert "soupsieve==" not in constraints and "numpy==" in constraints  # the rest stays pinned


def test_setup_reads_the_recorded_torch(setup_script):
    assert setup_script.pins()["torch"] == constraints()[0]["torch"]
    assert setup_script.recorded_python() == constraints()[1]


def test_setup_upgrades_a_pip_too_old_to_resolve_the_constraints(setup_script, monkeypatch):
    monkeypatch.setattr(setup_script, "pip_version", lambda: (23, 0))
    setup_script.upgrade_old_pip()
    assert setup_script.calls[0][0] == ("--upgrade", "pip")
    setup_script.calls.clear()
    monkeypatch.setattr(setup_script, "pip_version", lambda: (24, 1))
    setup_script.upgrade_old_pip()
    assert setup_script.calls == []


# --- the import contract: the library never imports the course machinery ------------------------
def _lint_imports(root):
    """`lint-imports` on the packages under `root` (with its pyproject.toml's contracts)."""
    import os
    import subprocess

    env = {**os.environ, "PYTHONPATH": str(root)}
    return subprocess.run([sys.executable, "-c", "import sys; from importlinter.cli import "
                           "lint_imports_command; sys.exit(lint_imports_command())"],
                          cwd=root, env=env, capture_output=True, text=True, timeout=300)


def _copy_packages(tmp_path):
    import shutil

    for package in ("rlcourse", "rlcourse_machinery"):
        shutil.copytree(ROOT / package, tmp_path / package,
                        ignore=shutil.ignore_patterns("data", "__pycache__", "*.pt"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def test_the_import_contracts_hold():
    result = _lint_imports(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "2 kept, 0 broken" in result.stdout


@pytest.mark.parametrize("module, planted, broken", [
    ("rlcourse/dp.py", "from rlcourse_machinery.train import _runs",
     "rlcourse.dp -> rlcourse_machinery.train._runs"),
    ("rlcourse/deep/dqn.py", "import rlcourse_machinery.grading.checks",
     "rlcourse.deep.dqn -> rlcourse_machinery.grading.checks"),
    ("rlcourse_machinery/grading/protocol.py", "from rlcourse_machinery.grading import runner",
     "rlcourse_machinery.grading.protocol -> rlcourse_machinery.grading.runner")])
def test_a_planted_reverse_import_breaks_the_contract(tmp_path, module, planted, broken):
    root = _copy_packages(tmp_path)
    path = root / module
    path.write_text(path.read_text() + f"\n\ndef _planted():\n    {planted}\n")
    result = _lint_imports(root)
    assert result.returncode != 0 and "1 broken" in result.stdout
    assert broken in " ".join(result.stdout.split()), result.stdout


def test_files_with_module_fixtures_keep_their_tests_on_one_worker():
    """conftest.SHARED_FIXTURES lists every test file that builds a module- or session-scoped
    fixture (under xdist those tests are kept together, so the fixture is built once)."""
    import conftest

    defining = {path.name for path in (ROOT / "tests").glob("test_*.py")
                if re.search(r"scope=[\"'](module|session)[\"']", path.read_text())}
    assert defining == conftest.SHARED_FIXTURES
