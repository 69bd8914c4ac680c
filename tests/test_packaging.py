"""pyproject.toml and environment.yml install the same things; the README's commands hold."""

import json
import re
from pathlib import Path

import pytest

try:
    import tomllib  # Python 3.11+
except ModuleNotFoundError:  # Python 3.10: pytest itself depends on tomli there
    import tomli as tomllib

from rlcourse.exercises import KERNELSPEC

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
    assert sorted(x for x in listed if x != "-e .") == sorted(wanted)


def test_mujoco_is_pinned_below_3_12():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    [mujoco] = [d for d in project["dependencies"] if d.startswith("mujoco")]
    assert "<3.12" in mujoco


def test_readme_quick_start_is_two_commands_and_ci_runs_them():
    readme = (ROOT / "README.md").read_text()
    block = readme.split("## Quick start", 1)[1].split("```", 2)[1]
    commands = [line for line in block.splitlines()[1:] if line.strip() and not line.startswith("#")]
    assert len(commands) == 2, commands
    ci = (ROOT / ".ci" / "run").read_text()
    setup, test = commands
    assert setup.split("&&")[0].strip() in ci and test.strip() in ci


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
