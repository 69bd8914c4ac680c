"""`rlcourse lab` without a browser: the jupyter command line, the printed link, my-work/,
and a real JupyterLab server that serves the course's notebooks read-only."""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_notebook

from rlcourse_machinery import lab

ROOT = Path("/course")


def command(args, as_root=False, display=True, cwd=ROOT):
    return lab.jupyter_command(args, ROOT, cwd, as_root=as_root, display=display)


def test_options_pass_unchanged_before_and_after_a_path(tmp_path):
    (tmp_path / "notebooks").mkdir()
    (tmp_path / "notebooks" / "01_bandits.ipynb").write_text("{}")
    args = ["--port", "8890", "--ip=0.0.0.0", "notebooks/01_bandits.ipynb", "--no-browser",
            "--ServerApp.token=abc"]
    cmd, notebook = lab.jupyter_command(args, tmp_path, tmp_path, as_root=False, display=True)
    passed = cmd[cmd.index("-m") + 2:]
    own = [a for a in passed if a.startswith("--ServerApp.root_dir")
           or a.startswith("--ServerApp.contents_manager_class")]
    assert [a for a in passed if a not in own] == \
        ["--port", "8890", "--ip=0.0.0.0", str(tmp_path / "notebooks" / "01_bandits.ipynb"),
         "--no-browser", "--ServerApp.token=abc"]
    assert notebook == "notebooks/01_bandits.ipynb"
    assert str(tmp_path / lab.FIRST_NOTEBOOK) not in cmd  # the student's path, not ours


def test_a_double_dash_is_dropped_and_the_first_notebook_is_opened_by_default():
    cmd, notebook = command(["--", "--allow-root"])
    assert "--" not in cmd and cmd.count("--allow-root") == 1
    assert cmd[-1] == str(ROOT / lab.FIRST_NOTEBOOK) and notebook == lab.FIRST_NOTEBOOK
    assert cmd[:3] == [sys.executable, "-m", "jupyterlab"]
    assert f"--ServerApp.root_dir={ROOT}" in cmd


def test_allow_root_only_as_root_and_never_twice():
    assert "--allow-root" in command([], as_root=True)[0]
    assert "--allow-root" not in command([], as_root=False)[0]
    assert command(["--allow-root"], as_root=True)[0].count("--allow-root") == 1
    assert "--allow-root" not in command(["--ServerApp.allow_root=False"], as_root=True)[0]


def test_no_browser_is_added_only_without_a_display():
    assert "--no-browser" in command([], display=False)[0]
    assert "--no-browser" not in command([], display=True)[0]
    assert "--no-browser" not in command(["--browser=firefox"], display=False)[0]
    assert lab.has_display({}, "linux") is False
    assert lab.has_display({"DISPLAY": ":0"}, "linux") and lab.has_display({}, "darwin")


def test_a_path_outside_the_course_or_a_folder_links_to_the_lab(tmp_path):
    (tmp_path / "elsewhere.ipynb").write_text("{}")
    assert command([str(tmp_path / "elsewhere.ipynb")], cwd=tmp_path)[1] is None
    assert command([str(tmp_path)], cwd=tmp_path)[1] is None


def test_link_and_ssh_hint():
    server = {"url": "http://localhost:8890/", "token": "abc", "port": 8890}
    assert lab.deep_link(server, "notebooks/00_start_here.ipynb") == \
        "http://localhost:8890/lab/tree/notebooks/00_start_here.ipynb?token=abc"
    assert lab.deep_link(dict(server, token=""), None) == "http://localhost:8890/lab"
    assert "ssh -L 8890:localhost:8890 " in lab.ssh_hint(8890)


@pytest.mark.parametrize("value, expected", [("true", True), ("1", True), ("", False),
                                             ("false", False), ("0", False)])
def test_ci_detection(value, expected):
    assert lab.under_ci({"CI": value}) is expected


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def small_course(root: Path):
    """A course folder with one lecture and one exercise (what `course_root` looks for)."""
    for folder in ("notebooks", "solutions", "exercises"):
        (root / folder).mkdir(parents=True)
    nbformat.write(new_notebook(cells=[new_code_cell("1 + 1")]), root / lab.FIRST_NOTEBOOK)
    nbformat.write(new_notebook(cells=[new_code_cell("x = 1")]),
                   root / "exercises" / "01_demo_exercise.ipynb")
    nbformat.write(new_notebook(cells=[new_code_cell("y = 2")]),
                   root / "exercises" / "02_demo_exercise.ipynb")
    (root / "my-work").mkdir()
    (root / "my-work" / "01_demo_exercise.ipynb").write_text("the student's work")


class Lab:
    """`rlcourse lab ARGS` in `root`, its stdout collected line by line."""

    def __init__(self, root, *args):
        env = {k: v for k, v in os.environ.items() if k not in ("CI", "DISPLAY", "WAYLAND_DISPLAY")}
        env["JUPYTER_RUNTIME_DIR"] = str(root / ".runtime")
        self.process = subprocess.Popen([sys.executable, "-m", "rlcourse_machinery.cli", "lab", *args],
                                        cwd=root, env=env, stdout=subprocess.PIPE,
                                        stderr=subprocess.DEVNULL, text=True,
                                        start_new_session=True)
        self.lines = []
        threading.Thread(target=lambda: self.lines.extend(self.process.stdout), daemon=True).start()

    def wait_for(self, text, timeout=120):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = [line for line in list(self.lines) if text in line]
            if found:
                return found[0].strip()
            assert self.process.poll() is None, "rlcourse lab exited:\n" + "".join(self.lines)
            time.sleep(0.2)
        raise AssertionError(f"no {text!r} in {timeout} s:\n" + "".join(self.lines))

    def stop(self):
        self.process.send_signal(signal.SIGTERM)  # rlcourse lab passes it on to JupyterLab
        return self.process.wait(timeout=60)


@pytest.mark.slow
def test_lab_serves_the_first_notebook_read_only_and_keeps_the_students_work(tmp_path):
    small_course(tmp_path)
    port = free_port()
    server = Lab(tmp_path, "--port", str(port), "--ServerApp.port_retries=0")
    try:
        link = server.wait_for("/lab/tree/")
        assert link.startswith(f"http://localhost:{port}/lab/tree/notebooks/00_start_here.ipynb"
                               "?token=")
        assert "ssh -L" in server.wait_for("ssh -L")  # no DISPLAY in its environment
        token = link.split("?token=")[1]
        with urllib.request.urlopen(link, timeout=30) as page:
            assert page.status == 200 and b"JupyterLab" in page.read()

        def contents(path, method="GET", body=None):
            request = urllib.request.Request(
                f"http://localhost:{port}/api/contents/{path}?token={token}", method=method,
                data=None if body is None else json.dumps(body).encode())
            with urllib.request.urlopen(request, timeout=30) as response:
                return json.load(response)

        assert contents(lab.FIRST_NOTEBOOK)["writable"] is False
        assert contents("my-work/02_demo_exercise.ipynb")["writable"] is True
        before = (tmp_path / lab.FIRST_NOTEBOOK).read_bytes()
        saved = {"type": "notebook", "format": "json",
                 "content": nbformat.v4.new_notebook(cells=[new_code_cell("edited")])}
        with pytest.raises(urllib.error.HTTPError):
            contents(lab.FIRST_NOTEBOOK, "PUT", saved)
        assert (tmp_path / lab.FIRST_NOTEBOOK).read_bytes() == before
        contents("my-work/02_demo_exercise.ipynb", "PUT", saved)  # the student's copy saves
    finally:
        assert server.stop() is not None
    assert (tmp_path / "my-work" / "01_demo_exercise.ipynb").read_text() == "the student's work"
    copy = nbformat.read(tmp_path / "my-work" / "02_demo_exercise.ipynb", as_version=4)
    assert copy.cells[0].source == "edited"


def test_exercises_start_copies_into_my_work(tmp_path):
    small_course(tmp_path)
    result = subprocess.run([sys.executable, "-m", "rlcourse_machinery.cli", "exercises", "start"],
                            cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "copied my-work/02_demo_exercise.ipynb" in result.stdout and "kept your 1" in result.stdout
    assert (tmp_path / "my-work" / "01_demo_exercise.ipynb").read_text() == "the student's work"


@pytest.mark.slow
def test_lab_runs_jupyterlab_from_this_python_without_its_bin_on_path(tmp_path):
    """`rlcourse lab` runs `python -m jupyterlab` with this Python: a PATH without the
    environment's bin folder (an environment not activated) must not read as "JupyterLab is
    not installed"."""
    small_course(tmp_path)
    empty = tmp_path / "empty-bin"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("CI", "DISPLAY", "WAYLAND_DISPLAY")}
    env.update(PATH=str(empty), JUPYTER_RUNTIME_DIR=str(tmp_path / ".runtime"))
    result = subprocess.run([sys.executable, "-m", "rlcourse_machinery.cli", "lab", "--version"],
                            cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "not installed" not in result.stdout + result.stderr
    import jupyterlab

    assert jupyterlab.__version__ in result.stdout
    assert lab.jupyter_command([], ROOT, ROOT, as_root=False, display=True)[0][:3] == [
        sys.executable, "-m", "jupyterlab"]


def test_a_notebook_that_does_not_exist_is_refused_before_anything_starts(tmp_path):
    small_course(tmp_path)
    before = sorted(p.name for p in (tmp_path / "my-work").iterdir())
    env = {k: v for k, v in os.environ.items() if k not in ("CI", "DISPLAY", "WAYLAND_DISPLAY")}
    result = subprocess.run([sys.executable, "-m", "rlcourse_machinery.cli", "lab", "--port", "1",
                             "notebooks/99_no_such.ipynb"], cwd=tmp_path, env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "no notebook at notebooks/99_no_such.ipynb" in result.stderr
    assert "Traceback" not in result.stderr and "Starting JupyterLab" not in result.stdout
    assert sorted(p.name for p in (tmp_path / "my-work").iterdir()) == before  # nothing copied
