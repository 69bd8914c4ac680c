"""Set up the course and open it: the README's first command.

    python3 tools/setup.py [LAB OPTIONS ...]

Needs only Python 3.10+ (it does not need rlcourse installed). It installs into the
Python that runs it; where that is the operating system's own Python, which pip may not
change (Debian, Ubuntu), it makes a virtual environment `.venv` in the course folder and
continues in it. In order:

1. PyTorch: an installed torch is kept. Otherwise the version CI tested is installed; on
   Linux without an NVIDIA driver from PyTorch's CPU wheel index (a plain `pip install torch`
   there downloads several GB of CUDA libraries the course never uses).
2. The course and its packages: `pip install -e ".[dev]" -c constraints.txt`, the exact
   versions CI tested, so that the notebooks' outputs match the stored ones. Where those
   cannot be installed (another Python version), it installs within pyproject.toml's ranges
   and says so.
3. `rlcourse doctor`: versions, FetchSlide, off-screen rendering; stops with its fixes if a
   check fails.
4. `rlcourse lab LAB OPTIONS`: JupyterLab on notebooks/00_start_here.ipynb (under CI, set by
   CI services, it only reports that the course is installed).

Maintainers: `python3 tools/setup.py --write-constraints` records the versions installed now
(run it in CI's environment after changing a dependency) into constraints.txt.
"""

import os
import platform
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONSTRAINTS = ROOT / "constraints.txt"
CPU_INDEX = "https://download.pytorch.org/whl/cpu"
NOT_PINNED = {"rlcourse", "pip", "setuptools", "wheel"}
MIN_PIP = (23, 2)


def say(text=""):
    print(f"[setup] {text}" if text else "", flush=True)


def fail(text):
    say(text)
    sys.exit(1)


def pip(*args, output=None):
    """`pip install ARGS`; its output is shown and, given a list `output`, kept there too."""
    command = [sys.executable, "-m", "pip", "install", *args]
    say("$ " + " ".join(["python", "-m", "pip", "install", *args]))
    if output is None:
        return subprocess.call(command, cwd=ROOT)
    process = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    for line in process.stdout:
        sys.stdout.write(line)
        output.append(line)
    return process.wait()


def unavailable(output):
    """Packages pip found no release of for this Python in the versions asked (its output)."""
    names, inside = set(), False
    for line in output:
        found = re.match(r"ERROR: No matching distribution found for ([A-Za-z0-9._-]+)", line)
        if found:
            names.add(normalise(found.group(1)))
        if "no matching distributions available for your environment" in line:
            inside = True
        elif inside and re.match(r"^\s{4}[A-Za-z0-9._-]+\s*$", line):
            names.add(normalise(line))
        elif inside and line.strip():
            inside = False
    return names


def pins(path=CONSTRAINTS):
    """``{name: version}`` from constraints.txt (names normalised as pip does)."""
    found = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, version = line.split("==")
            found[normalise(name)] = version.strip()
    return found


def normalise(name):
    return re.sub(r"[-_.]+", "-", name).lower().strip()


def has_nvidia_driver():
    return Path("/proc/driver/nvidia/version").exists() or shutil.which("nvidia-smi") is not None


def installed_version(name):
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def check_python():
    if sys.version_info < (3, 10):
        fail(f"the course needs Python 3.10 or newer; this is {platform.python_version()} "
             f"({sys.executable}). Install a newer Python (or `conda env create -f "
             "environment.yml`) and run this again with it.")


def check_pip():
    if subprocess.call([sys.executable, "-m", "pip", "--version"], stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL) != 0:
        fail(f"{sys.executable} has no pip: run `{sys.executable} -m ensurepip --upgrade` "
             "(Debian/Ubuntu: `apt-get install python3-pip python3-venv`), then this again.")


def pip_version():
    output = subprocess.run([sys.executable, "-m", "pip", "--version"], capture_output=True,
                            text=True).stdout
    match = re.match(r"pip (\d+)\.(\d+)", output)
    return (int(match.group(1)), int(match.group(2))) if match else (0, 0)


def upgrade_old_pip():
    """pip before 23.2 backtracks for many minutes over `-e .[dev] -c constraints.txt`
    (seen with Debian's pip 23.0.1; pip 23.2.1 resolves it at once): upgrade it first."""
    if pip_version() < MIN_PIP:
        say(f"pip {'.'.join(map(str, pip_version()))} is older than "
            f"{'.'.join(map(str, MIN_PIP))}: upgrading it first")
        if pip("--upgrade", "pip") != 0:
            say("could not upgrade pip; continuing with the old one")


def in_virtual_environment():
    return sys.prefix != getattr(sys, "base_prefix", sys.prefix) or bool(os.environ.get("CONDA_PREFIX"))


def externally_managed():
    """Whether pip may not install into this Python (PEP 668: Debian's and Ubuntu's python3)."""
    managed = Path(sysconfig.get_path("stdlib")) / "EXTERNALLY-MANAGED"
    return managed.exists() and not in_virtual_environment()


def rerun_in_venv(argv):
    """Make (or reuse) .venv in the course folder and run this script again with its Python."""
    venv = ROOT / ".venv"
    python = venv / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
    if not python.exists():
        say(f"This Python ({sys.executable}) belongs to the operating system, which does not "
            f"let pip install into it: making a virtual environment for the course in {venv}")
        if subprocess.call([sys.executable, "-m", "venv", str(venv)]) != 0 or not python.exists():
            fail("could not make the virtual environment. Debian/Ubuntu: `apt-get install "
                 "python3-venv`, then run this again.")
    say(f"Continuing with {python} (next time, `. .venv/bin/activate` first)")
    return subprocess.call([str(python), str(Path(__file__).resolve()), *argv], cwd=ROOT)


def install_torch(wanted):
    """Keep an installed torch; else install `wanted`, the CPU build where no GPU can use it.

    Returns the constraint line for torch that the course's install must use.
    """
    have = installed_version("torch")
    if have:
        say(f"PyTorch {have} is installed: keeping it.")
        return f"torch=={have}"
    cpu_only = sys.platform.startswith("linux") and not has_nvidia_driver()
    index = ["--index-url", CPU_INDEX] if cpu_only else []
    say(f"Installing PyTorch {wanted}" + (" (CPU build: there is no NVIDIA driver here)"
                                          if cpu_only else ""))
    if pip(f"torch=={wanted}", *index) != 0:
        say(f"PyTorch {wanted} is not available for Python {platform.python_version()} here: "
            "installing the newest PyTorch instead.")
        if pip("torch", *index) != 0:
            fail("could not install PyTorch. Install it yourself (https://pytorch.org, choose "
                 "the CPU build unless you have an NVIDIA GPU) and run this again.")
    return f"torch=={installed_version('torch')}"


def install_course(torch_line):
    """`pip install -e .[dev]` with CI's versions (torch pinned to the one installed).

    A pinned release that this Python cannot install (e.g. one that needs Python 3.11.5 on
    Debian's 3.11.2) is let go and the rest stays pinned; if pip still fails, the course is
    installed within pyproject.toml's ranges.
    """
    lines = [line for line in CONSTRAINTS.read_text(encoding="utf-8").splitlines()
             if not normalise(line.split("==")[0]) == "torch"]
    pinned = set(pins()) - {"torch"}
    released = []
    say("Installing the course with the versions CI tested (constraints.txt)")
    with tempfile.TemporaryDirectory() as folder:
        constraints = Path(folder) / "constraints.txt"
        for _ in range(6):
            kept = [line for line in lines if normalise(line.split("==")[0]) not in released]
            constraints.write_text("\n".join(kept + [torch_line]) + "\n", encoding="utf-8")
            output = []
            if pip("-e", ".[dev]", "-c", str(constraints), output=output) == 0:
                if released:
                    say(f"Installed the versions CI tested, except {', '.join(released)}: "
                        f"Python {platform.python_version()} cannot install CI's release "
                        "of these, so pip chose others.")
                return
            missing = sorted((unavailable(output) & pinned) - set(released))
            if not missing:
                break
            say(f"CI's release of {', '.join(missing)} does not install on Python "
                f"{platform.python_version()}: trying again without pinning "
                + ("it" if len(missing) == 1 else "them"))
            released += missing
    say(f"The versions CI tested (Python {recorded_python()}) do not install together on "
        f"Python {platform.python_version()}: installing within pyproject.toml's ranges "
        "instead. The course works; a few stored outputs may differ in the last digits.")
    if pip("-e", ".[dev]", torch_line) != 0:
        fail("installing the course failed: see pip's message above.")


def recorded_python():
    match = re.search(r"^# python (\d+\.\d+)", CONSTRAINTS.read_text(encoding="utf-8"), re.M)
    return match.group(1) if match else "?"


def write_constraints():
    """Record the installed versions of rlcourse[dev] and everything it pulls in."""
    from importlib import metadata

    from packaging.markers import default_environment
    from packaging.requirements import Requirement

    versions = {}

    def visit(name, extras):
        key = normalise(name)
        try:
            dist = metadata.distribution(name)
        except metadata.PackageNotFoundError:
            return
        if key in versions:
            return
        versions[key] = dist.version.split("+")[0]  # torch 2.13.0+cpu is pinned as 2.13.0
        for text in dist.requires or []:
            requirement = Requirement(text)
            wanted = requirement.marker is None or any(
                requirement.marker.evaluate(dict(default_environment(), extra=extra))
                for extra in ("", *extras))
            if wanted:
                visit(requirement.name, tuple(requirement.extras))

    visit("rlcourse", ("dev",))
    header = [
        "# The exact versions CI tested, which `python3 tools/setup.py` installs",
        "# (`pip install -e \".[dev]\" -c constraints.txt`), so that the notebooks' outputs",
        "# match the stored ones. Recorded in CI's environment by",
        "# `python3 tools/setup.py --write-constraints`; tests/test_packaging.py checks that",
        "# they agree with pyproject.toml and environment.yml.",
        f"# python {sys.version_info[0]}.{sys.version_info[1]}",
    ]
    body = [f"{name}=={version}" for name, version in sorted(versions.items())
            if name not in NOT_PINNED]
    CONSTRAINTS.write_text("\n".join(header + body) + "\n", encoding="utf-8")
    print(f"wrote {CONSTRAINTS} ({len(body)} packages)")


def main(argv):
    if argv[:1] == ["--write-constraints"]:
        write_constraints()
        return 0
    if argv[:1] in (["-h"], ["--help"]):
        print(__doc__)
        return 0
    check_python()
    if externally_managed():
        return rerun_in_venv(argv)
    check_pip()
    upgrade_old_pip()
    say(f"Python {platform.python_version()} at {sys.executable}")
    torch_line = install_torch(pins()["torch"])
    install_course(torch_line)
    say("Checking the installation: rlcourse doctor")
    if subprocess.call([sys.executable, "-m", "rlcourse_machinery.cli", "doctor"], cwd=ROOT) != 0:
        fail("set-up is not complete: apply the fixes above and run `python3 tools/setup.py` "
             "again (or start the course anyway with `rlcourse lab`).")
    scripts = Path(sysconfig.get_path("scripts"))
    on_path = shutil.which("rlcourse")
    command = "rlcourse" if on_path and Path(on_path).parent == scripts else scripts / "rlcourse"
    say(f"Set-up done. Next time, open the course with `{command} lab`.")
    return subprocess.call([sys.executable, "-m", "rlcourse_machinery.cli", "lab", *argv], cwd=ROOT)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
