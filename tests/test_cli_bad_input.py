"""Bad command lines fail before any work: exit status 2, one line naming the argument, the
value and the fix, and nothing written or left behind (no run folder, no ``*.tmp``).

Each case runs in a fresh empty folder holding ``afile`` (a file), ``adir/`` (a folder) and
``out/`` (a folder for the commands that need an ``--out``).
"""

import os
import tempfile
from pathlib import Path

import pytest

from rlcourse_machinery.cli import main
from rlcourse_machinery.train._runs import PACKAGE_DATA

HUGE = "99999999999999999999"

# (command line, the argument the message must name, a word of the fix or problem)
CASES = [
    (["bench", "testbed", "--seed", "-1"], "--seed", "0 to 4294967295"),
    (["bench", "testbed", "--seed", HUGE], "--seed", HUGE),
    (["bench", "testbed", "--seed", "1.5"], "--seed", "'1.5'"),
    (["bench", "testbed", "--runs", "0"], "--runs", ">= 1"),
    (["bench", "testbed", "--steps", "-5"], "--steps", ">= 1"),
    (["bench", "cliff", "--alpha", "-1"], "--alpha", "(0, 1]"),
    (["bench", "cliff", "--alpha", "nan"], "--alpha", "nan"),
    (["bench", "cliff", "--alpha", "1.5"], "--alpha", "(0, 1]"),
    (["bench", "cliff", "--epsilon", "-0.1"], "--epsilon", "[0, 1]"),
    (["bench", "cliff", "--epsilon", "inf"], "--epsilon", "inf"),
    (["bench", "cliff", "--runs", "0"], "--runs", ">= 1"),
    (["bench", "cliff", "--seed", "-1"], "--seed", "0 to 4294967295"),
    (["bench", "frozenlake", "--episodes-scale", "0"], "--episodes-scale", "0"),
    (["bench", "frozenlake", "--episodes-scale", "-1"], "--episodes-scale", "-1"),
    (["bench", "frozenlake", "--save", "adir"], "--save", "is a folder"),
    (["bench", "frozenlake", "--save", "tables.txt"], "--save", ".npz"),
    (["bench", "frozenlake", "--save", "afile/tables.npz"], "--save", "afile is a file"),
    (["bench", "frozenlake", "--save", "/proc/tables.npz"], "--save", "system folder"),
    (["bench", "frozenlake", "--seed", HUGE], "--seed", HUGE),
    (["bench", "jack", "--repeat", "0"], "--repeat", ">= 1"),
    (["bench", "grading", "--copies", "0"], "--copies", ">= 1"),
    (["bench", "reinforce-cartpole", "--save", "adir"], "--save", "is a folder"),
    (["bench", "reinforce-cartpole", "--save", "/proc/x.json"], "--save", "system folder"),
    (["bench", "reinforce-cartpole", "--seeds", "0", "-1"], "--seeds", "0 to 4294967295"),
    (["bench", "reinforce-cartpole", "--eval-every", "7"], "--eval-every", "multiple"),
    (["bench", "dqn-cartpole", "--seeds", "1", "1"], "--seeds", "repeated"),
    (["bench", "dqn-cartpole", "--steps", "0"], "--steps", ">= 1"),
    (["bench", "a2c-cartpole", "--seeds", HUGE], "--seeds", HUGE),
    (["bench", "a2c-cartpole", "--threshold", "nan"], "--threshold", "nan"),
    (["train", "cartpole", "--algo", "dqn", "--out", "afile/sub"], "--out", "afile is a file"),
    (["train", "cartpole", "--algo", "dqn", "--out", "/proc/x"], "--out", "system folder"),
    (["train", "cartpole", "--algo", "dqn", "--out", "afile"], "--out", "is a file"),
    (["train", "cartpole", "--algo", "dqn", "--out", "out", "--run-dir", "afile"], "--run-dir",
     "is a file"),
    (["train", "cartpole", "--algo", "dqn", "--out", "out", "--seeds", "-1"], "--seeds",
     "0 to 4294967295"),
    (["train", "cartpole", "--algo", "dqn", "--out", "out", "--steps", "1.5"], "--steps",
     "'1.5'"),
    (["train", "cartpole", "--algo", "a2c", "--variant", "no-replay", "--out", "out"],
     "--variant", "--algo dqn"),
    (["train", "cartpole", "--algo", "dqn", "--out", str(PACKAGE_DATA / "cartpole")], "--out",
     "--publish"),
    (["train", "cartpole", "--algo", "dqn"], "--out", "required"),
    (["train", "dqn-grids", "--env", "robot", "--steps", "100", "--out", "out"], "--steps",
     "at least 500"),
    (["train", "moving-obstacles", "--eval-every", "0", "--out", "out"], "--eval-every", ">= 1"),
    (["train", "reinforce-frozenlake", "--seeds", "3", "3", "--out", "out"], "--seeds",
     "repeated"),
    (["train", "reinforce-frozenlake", "--episodes", "70", "--out", "out"], "--episodes",
     "multiple of 50"),
    (["train", "reinforce-frozenlake", "--lrs", "0", "--out", "out"], "--lrs", "0"),
    (["train", "reinforce-soccer", "--episodes", "0", "--out", "out"], "--episodes", ">= 1"),
    (["train", "reinforce-cartpole-variants", "--out", "afile"], "--out", "is a file"),
    (["train", "sarsa-schedules", "--episodes-scale", "0", "--out", "out"], "--episodes-scale",
     "0"),
    (["train", "sarsa-schedules", "--out", "adir"], "--out", "sarsa_schedules.json is a folder"),
    (["exercises", "build", "--solutions", "missing"], "--solutions", "does not exist"),
    (["exercises", "check", "--out", "missing"], "--out", "does not exist"),
    (["exercises", "build", "--out", "afile"], "--out", "is a file"),
    (["--bogus"], "--bogus", "unrecognized"),
    (["doctor", "--bogus"], "rlcourse doctor", "--bogus"),
    (["bench", "--bogus"], "rlcourse bench", "--bogus"),
    (["train"], "NAME", "cartpole"),
    ([], "COMMAND", "doctor"),
]


def tree(folder):
    """The names under `folder` (FetchSlide's shipped folder aside: a long run may publish
    there meanwhile)."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                  if "fetchslide" not in p.relative_to(folder).parts)


@pytest.fixture
def workspace(tmp_path, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    (work / "afile").write_text("a file\n")
    (work / "adir").mkdir()
    (work / "adir" / "sarsa_schedules.json").mkdir()        # a folder where a file goes
    (work / "out").mkdir()
    monkeypatch.chdir(work)
    # a temporary directory of its own, where a started run would make its run folder
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    return work


def run_folders():
    return sorted(Path(tempfile.gettempdir()).iterdir())


@pytest.mark.parametrize("argv, argument, hint", CASES, ids=[" ".join(c[0]) or "(nothing)"
                                                             for c in CASES])
def test_a_bad_command_line_fails_at_once_naming_the_argument(argv, argument, hint, workspace,
                                                              capsys):
    before, runs = tree(workspace), run_folders()
    data = tree(PACKAGE_DATA)
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err                   # one line, no usage block
    assert lines[0].startswith("rlcourse") and "error:" in lines[0], lines[0]
    assert argument in lines[0] and hint in lines[0], lines[0]
    assert "Traceback" not in captured.err and captured.out == ""
    assert "run folder" not in captured.err                 # no run was started
    assert tree(workspace) == before                        # nothing written, no *.tmp
    assert run_folders() == runs == [] and tree(PACKAGE_DATA) == data


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder anyway")
def test_a_read_only_folder_is_refused_before_any_work(workspace, capsys):
    locked = workspace / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        assert main(["train", "sarsa-schedules", "--out", str(locked / "sub")]) == 2
        assert "--out" in capsys.readouterr().err
        assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o755)


def test_a_folder_that_refuses_writes_is_found_before_any_work(workspace, capsys, monkeypatch):
    """A read-only mount (or, for a non-root user, a read-only folder) refuses the probe file
    even where the permission bits would let root write: the probe is what decides."""
    import errno

    from rlcourse import validate

    locked = workspace / "adir"
    original = tempfile.mkstemp

    def read_only(*args, dir=None, **kwargs):
        if Path(dir) == locked:
            raise OSError(errno.EROFS, os.strerror(errno.EROFS))
        return original(*args, dir=dir, **kwargs)

    monkeypatch.setattr(validate.tempfile, "mkstemp", read_only)
    before = tree(workspace)
    for argv, option in ((["train", "reinforce-soccer", "--out", "adir/new"], "--out"),
                         (["bench", "frozenlake", "--save", "adir/q.npz"], "--save"),
                         (["bench", "reinforce-cartpole", "--save", "adir/log.json"], "--save")):
        assert main(argv) == 2
        error = capsys.readouterr().err
        assert option in error and "Read-only file system" in error, error
    assert tree(workspace) == before
