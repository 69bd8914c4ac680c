"""``rlcourse doctor``: is this machine ready for the course?

Checks the versions of the course's packages, that Gymnasium-Robotics builds FetchSlide-v4
with the installed MuJoCo (gymnasium-robotics 1.4.2 fails with mujoco >= 3.12), and that a
frame renders without a display. Each failure comes with a hint that fixes it. It also says
whether the installed versions are the ones CI tested (constraints.txt): other versions work,
but some stored outputs may then differ in their last digits.
"""

import contextlib
import importlib
import io
import os
import re
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

from rlcourse import headless

CONSTRAINTS = Path(__file__).resolve().parent.parent / "constraints.txt"

PACKAGES = ["numpy", "torch", "gymnasium", "gymnasium_robotics", "mujoco", "matplotlib",
            "jupyterlab", "nbval"]


@dataclass
class Report:
    versions: dict = field(default_factory=dict)
    checks: list = field(default_factory=list)  # (name, ok, detail, hint)

    @property
    def ok(self) -> bool:
        return all(ok for _, ok, _, _ in self.checks)

    def add(self, name, ok, detail="", hint=""):
        self.checks.append((name, ok, detail, hint))

    def text(self) -> str:
        lines = ["rlcourse doctor", ""]
        lines += [f"  {name:20s} {version}" for name, version in self.versions.items()]
        lines.append("")
        for name, ok, detail, hint in self.checks:
            lines.append(f"  [{'ok' if ok else 'FAIL'}] {name}: {detail}")
            if not ok and hint:
                lines.append(f"         fix: {hint}")
        lines += ["", "All checks passed." if self.ok else "Some checks failed: see the fixes above."]
        return "\n".join(lines)


#: The packages whose import fails when MUJOCO_GL holds a value MuJoCo does not know.
NEEDS_MUJOCO_GL = ("mujoco", "gymnasium_robotics")
_DISTRIBUTIONS = {"gymnasium_robotics": "gymnasium-robotics"}


def _installed(module_name) -> str:
    """The installed distribution's version, read without importing it, or "missing"."""
    try:
        return metadata.version(_DISTRIBUTIONS.get(module_name, module_name))
    except metadata.PackageNotFoundError:
        return "missing"


def _version(module_name):
    try:
        with contextlib.redirect_stderr(io.StringIO()):  # gymnasium_robotics' import notice
            module = importlib.import_module(module_name)
    except Exception as error:  # an import can fail in many ways; report, don't crash
        return None, f"{type(error).__name__}: {error}"
    return getattr(module, "__version__", "unknown"), None


def untested_versions(constraints: Path = CONSTRAINTS):
    """``[(name, installed, tested)]`` for installed packages whose version CI did not test."""
    differ = []
    for line in constraints.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, tested = (part.strip() for part in line.split("=="))
        try:
            installed = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue  # not used on this platform
        if re.split(r"\+", installed)[0] != tested:
            differ.append((name, installed, tested))
    return differ


def doctor(render: bool = True) -> Report:
    """Run every check and return the report (nothing is printed)."""
    import rlcourse  # noqa: F401  (chooses the headless backend before MuJoCo is imported)

    report = Report()
    gl_problem = headless.mujoco_gl_problem()
    blocked = headless.mujoco_refuses_import()
    for name in PACKAGES:
        if blocked and name in NEEDS_MUJOCO_GL:
            # importing would only repeat MuJoCo's complaint about MUJOCO_GL
            report.versions[name] = f"{_installed(name)} (not imported: MUJOCO_GL is invalid)"
            continue
        version, error = _version(name)
        report.versions[name] = version or _installed(name)
        if error:
            report.add(f"import {name}", False, error,
                       'run `pip install -e ".[dev]"` in the course folder'
                       if report.versions[name] == "missing" else
                       headless.MUJOCO_GL_FIX if "MUJOCO_GL" in error else
                       f"{name} is installed but does not import: see the error; "
                       'reinstall it with `pip install --force-reinstall -e ".[dev]"` if the '
                       "error names a file of the package")
    if CONSTRAINTS.is_file():  # a checkout (pip install -e); an installed wheel has none
        differ = untested_versions()
        report.add("versions CI tested", True,
                   "all installed versions match constraints.txt" if not differ else
                   f"{len(differ)} differ (" + ", ".join(f"{n} {i}, CI tested {t}"
                                                        for n, i, t in differ[:4])
                   + (", ..." if len(differ) > 4 else "") + "): the course works, some stored "
                   "outputs may differ in the last digits; python3 tools/setup.py installs "
                   "CI's versions")
    jupytext_version = _installed("jupytext")
    if jupytext_version != "missing":
        report.add("no jupytext", False, f"jupytext {jupytext_version} is installed: with its "
                   "JupyterLab extension, Run All in `rlcourse lab` runs nothing (seen with "
                   "1.19.8: the course's notebooks are served read-only, and it breaks that)",
                   "pip uninstall jupytext (keep it in another environment if you need it)")
    mujoco_version = _installed("mujoco")
    if mujoco_version != "missing":
        major_minor = tuple(int(part) for part in re.findall(r"\d+", mujoco_version)[:2])
        report.add("mujoco version", (3, 3) <= major_minor < (3, 12), mujoco_version,
                   "gymnasium-robotics 1.4.2 needs mujoco 3.3-3.11: pip install 'mujoco>=3.3,<3.12'")
    if gl_problem:
        fix = headless.MUJOCO_GL_FIX
        if blocked:
            report.add("MUJOCO_GL", False, f"{os.environ['MUJOCO_GL']!r}: MuJoCo refuses to "
                       "import with it (FetchSlide and rendering not checked)", fix)
            return report
        report.add("MUJOCO_GL", False, f"{os.environ['MUJOCO_GL']!r}: Gymnasium cannot render "
                   "MuJoCo frames with it", fix)
        render = False
    else:
        report.add("MUJOCO_GL", True,
                   os.environ.get("MUJOCO_GL", "default (a display is available)"))
    try:
        from rlcourse.fetchslide import make_env

        env = make_env(render_mode="rgb_array" if render else None)
        observation, _ = env.reset(seed=0)
        shapes = {key: value.shape for key, value in observation.items()}
        report.add("FetchSlide-v4 builds", True, f"observation {shapes}, action {env.action_space.shape}")
    except Exception as error:
        report.add("FetchSlide-v4 builds", False, f"{type(error).__name__}: {error}",
                   "pin mujoco to 3.3-3.11 (pip install 'mujoco>=3.3,<3.12') and reinstall "
                   "gymnasium-robotics 1.4.2")
        return report
    if render:
        try:
            frame = env.render()
            ok = frame is not None and frame.ndim == 3 and float(frame.std()) > 0
            report.add("headless render", ok, f"frame {None if frame is None else frame.shape}",
                       "install Mesa's EGL (Debian: apt-get install libegl1 libgl1-mesa-dri) and "
                       "set MUJOCO_GL=egl before starting Python")
        except Exception as error:
            report.add("headless render", False, f"{type(error).__name__}: {error}",
                       "install Mesa's EGL (Debian: apt-get install libegl1 libgl1-mesa-dri) or "
                       "OSMesa and set MUJOCO_GL=egl (or osmesa) before starting Python")
    env.close()
    return report
