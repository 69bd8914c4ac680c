"""``rlcourse lab``: open the course in JupyterLab on the first notebook.

    rlcourse lab [JUPYTERLAB OPTIONS AND PATHS ...]

Every argument goes to ``jupyter lab`` unchanged, wherever it stands (``--port 8890``,
``--no-browser``, ``--ip=0.0.0.0``, a notebook's path), except a ``--`` separator, which is
dropped. On top of them, ``rlcourse lab``

- serves the course folder and opens ``notebooks/00_start_here.ipynb`` unless a path is given;
- adds ``--allow-root`` when running as root (containers, cloud notebooks), and
  ``--no-browser`` where there is no display (a text-mode browser would take the terminal);
- copies the exercises into ``my-work/`` the first time (git ignores it; a student's file
  there is never overwritten), so that the student's work never conflicts with ``git pull``;
- serves the course's own notebooks (``notebooks/``, ``solutions/``, ``exercises/``) read-only
  (`CourseContentsManager`): they run as usual, but autosave never writes their outputs into
  the checkout, and "Save as" puts a copy in ``my-work/``. Instructors who edit them in the
  lab pass ``--CourseContentsManager.read_only_folders=[]``;
- prints the link to the notebook with its token once the server is up and, without a
  display, how to reach it over SSH.

Under CI (``CI`` set to anything but ``0``/``false``) it only reports that the course is
installed: the set-up command runs ``rlcourse lab`` last, and CI must not block on it.
"""

import getpass
import os
import shlex
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import quote

from rlcourse_machinery import exercises
from rlcourse.errors import UsageError

FIRST_NOTEBOOK = "notebooks/00_start_here.ipynb"
READ_ONLY_FOLDERS = ("notebooks", "solutions", "exercises")
CONTENTS_MANAGER = "rlcourse_machinery.lab.CourseContentsManager"


def under_ci(environ=os.environ) -> bool:
    return environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def has_display(environ=os.environ, platform=sys.platform) -> bool:
    """False on a Linux/BSD machine with neither X11 nor Wayland (a server, a container)."""
    if platform.startswith(("win", "darwin", "cygwin")):
        return True
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def _option_given(args, *names) -> bool:
    """Whether one of the options `names` is among `args` (``--x``, ``--x=v``, ``--X.y=v``)."""
    return any(arg == name or arg.startswith(name + "=") for arg in args for name in names)


def _is_path(arg: str, cwd: Path) -> bool:
    """A positional argument that names a file or folder (not an option's value like 8890)."""
    return not arg.startswith("-") and (arg.endswith(".ipynb") or (cwd / arg).exists())


def jupyter_command(args, root: Path, cwd: Path, *, as_root: bool, display: bool):
    """The ``jupyter lab`` command line for ``rlcourse lab ARGS``, and the notebook it opens.

    Returns ``(command, notebook)``: `notebook` is the path (relative to `root`, with /)
    the printed link points at, or None when the student asked for a folder or a file
    outside the course.
    """
    args = list(args)
    if "--" in args:
        args.remove("--")
    paths = [arg for arg in args if _is_path(arg, cwd)]
    command = [sys.executable, "-m", "jupyterlab"]
    if not _option_given(args, "--notebook-dir", "--ServerApp.root_dir", "--root-dir"):
        command.append(f"--ServerApp.root_dir={root}")
    if not _option_given(args, "--ServerApp.contents_manager_class"):
        command.append(f"--ServerApp.contents_manager_class={CONTENTS_MANAGER}")
    if as_root and not _option_given(args, "--allow-root", "--ServerApp.allow_root"):
        command.append("--allow-root")
    if not display and not _option_given(args, "--no-browser", "--browser",
                                         "--ServerApp.open_browser", "--ServerApp.browser"):
        command.append("--no-browser")
    # a path is given to jupyter as an absolute path, so it means what it meant where the
    # student typed it, whatever folder the server runs in
    command += [str((cwd / arg).resolve()) if arg in paths else arg for arg in args]
    if not paths:
        command.append(str(root / FIRST_NOTEBOOK))
        return command, FIRST_NOTEBOOK
    target = (cwd / paths[0]).resolve()  # jupyter opens the first path it is given
    try:
        notebook = target.relative_to(root.resolve()).as_posix()
    except ValueError:  # a file elsewhere becomes the server's only file: no course link
        notebook = None
    return command, notebook if target.is_file() else None


def deep_link(server: dict, notebook) -> str:
    """The link to `notebook` on a running server (its ``jpserver-*.json`` information)."""
    url = server["url"].rstrip("/")
    link = f"{url}/lab/tree/{quote(notebook)}" if notebook else f"{url}/lab"
    return f"{link}?token={server['token']}" if server.get("token") else link


def ssh_hint(port: int) -> str:
    try:
        user = getpass.getuser()
    except Exception:  # no user name in a bare container: a placeholder reads as one
        user = "you"
    return (f"No display here: on your own computer run `ssh -L {port}:localhost:{port} "
            f"{user}@{socket.gethostname()}` (the address you log in to), then open the link "
            "there.")


def _find_server(pid: int, runtime_dir=None):
    """The information the server with process id `pid` wrote to Jupyter's runtime folder."""
    from jupyter_server.serverapp import list_running_servers

    for server in list_running_servers(runtime_dir):
        if server.get("pid") == pid:
            return server
    return None


def run(args, root: Path, cwd: Path = None, out=sys.stdout) -> int:
    """``rlcourse lab ARGS``: set up my-work/, start JupyterLab, print the link, wait."""
    cwd = Path.cwd() if cwd is None else cwd
    if under_ci():
        print(f"CI is set: the course is installed; not starting JupyterLab in {root}. "
              "Run `rlcourse lab` on your own machine to open the notebooks.", file=out)
        return 0
    missing = [arg for arg in args if not arg.startswith("-") and arg.endswith(".ipynb")
               and not (cwd / arg).exists()]
    if missing:
        raise UsageError(f"no notebook at {exercises.shown(missing[0])} (looked in {cwd}): "
                         "name a notebook that exists, e.g. notebooks/00_start_here.ipynb, "
                         "or none to open the first lecture")
    copied, kept = exercises.start(root / "exercises", root / exercises.WORK_FOLDER)
    if copied:
        print(f"Copied {len(copied)} exercise notebook(s) into {exercises.WORK_FOLDER}/: "
              "work there (git ignores that folder).", file=out)
    display = has_display()
    as_root = hasattr(os, "geteuid") and os.geteuid() == 0
    command, notebook = jupyter_command(args, root, cwd, as_root=as_root, display=display)
    print("Starting JupyterLab: jupyter lab " + shlex.join(command[3:]), file=out, flush=True)
    process = subprocess.Popen(command, cwd=root)

    def forward(signum, frame):  # `kill rlcourse-lab` stops JupyterLab, not only us
        process.send_signal(signum)

    previous = signal.signal(signal.SIGTERM, forward)
    try:
        try:
            _announce(process, notebook, display, out)
        except KeyboardInterrupt:  # Ctrl-C reached JupyterLab too: it decides, we wait
            pass
        while True:
            try:
                return process.wait()
            except KeyboardInterrupt:  # JupyterLab asks to confirm; a second Ctrl-C stops it
                continue
    finally:
        signal.signal(signal.SIGTERM, previous)


def _announce(process, notebook, display, out, timeout=120):
    """Once the server is up, print the link to `notebook` (and the SSH hint)."""
    server, deadline = None, time.monotonic() + timeout
    while server is None and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.25)
        server = _find_server(process.pid)
    if server is None:
        return
    print("\nThe course is open at:\n\n    " + deep_link(server, notebook) + "\n", file=out)
    if not display:
        print(ssh_hint(server["port"]) + "\n", file=out)
    out.flush()


def _contents_manager_class():
    from jupyter_server.services.contents.largefilemanager import AsyncLargeFileManager
    from traitlets import List, Unicode

    class CourseContentsManager(AsyncLargeFileManager):
        """Jupyter's file manager, with the course's own notebooks read-only.

        JupyterLab runs a read-only notebook as usual but neither autosaves it nor saves it
        with Ctrl-S (it says "read-only, use Save as"), so the checkout stays as `git pull`
        left it and the student's work goes to my-work/.
        """

        read_only_folders = List(Unicode(), default_value=list(READ_ONLY_FOLDERS),
                                 help="folders (relative to the course) whose .ipynb files "
                                 "are served read-only").tag(config=True)

        def _read_only(self, path) -> bool:
            parts = path.strip("/").split("/")
            return len(parts) >= 2 and parts[0] in self.read_only_folders \
                and parts[-1].endswith(".ipynb")

        def is_writable(self, path):
            return not self._read_only(path) and super().is_writable(path)

        async def save(self, model, path=""):
            from tornado.web import HTTPError

            if self._read_only(path) and model.get("type") == "notebook" \
                    and os.path.exists(self._get_os_path(path)):
                raise HTTPError(403, f"{path} is one of the course's notebooks and is "
                                "read-only: use File > Save Notebook As... to keep a copy "
                                f"in {exercises.WORK_FOLDER}/")
            return await super().save(model, path)

    return CourseContentsManager


def __getattr__(name):  # the class is built on first use: `import rlcourse_machinery.lab` stays light
    if name == "CourseContentsManager":
        cls = _contents_manager_class()
        globals()[name] = cls
        return cls
    raise AttributeError(name)
