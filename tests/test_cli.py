"""The `rlcourse` command: help everywhere, usage errors exit 2, doctor, lab under CI."""

import os
import subprocess
import sys

import pytest

from rlcourse_machinery.cli import build_parser


def run(*args, env=None):
    return subprocess.run([sys.executable, "-m", "rlcourse_machinery.cli", *args], capture_output=True,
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


@pytest.mark.slow
def test_doctor_passes_here():
    result = run("doctor")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "FetchSlide-v4 builds" in result.stdout and "headless render" in result.stdout


@pytest.mark.slow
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
    from rlcourse_machinery.doctor import untested_versions

    constraints = tmp_path / "constraints.txt"
    constraints.write_text("# python 3.11\nnumpy==0.0.1\nno-such-package==1.0\n")
    [(name, installed, tested)] = untested_versions(constraints)
    assert (name, tested) == ("numpy", "0.0.1") and installed != "0.0.1"


# --- one convention across the commands (rlcourse_machinery.arguments) -----------------------------------

def plugin_parsers():
    """``(COMMAND NAME, its parser)`` for every bench and train command, options added."""
    from rlcourse_machinery.cli import _plugins

    from rlcourse_machinery.commands import GENERIC

    for group in ("bench", "train"):
        for name in _plugins(group):
            if group == "train" and name in GENERIC:   # tyro's: tests/test_train_agents.py
                continue
            yield f"{group} {name}", build_parser([group, name]).commands[(group, name)]


#: spellings of ideas that have one name: --steps, --seeds, --out DIR, --save FILE
RETIRED = {"--timesteps", "--total-timesteps", "--total-steps", "--n-steps", "--num-steps",
           "--n-seeds", "--num-seeds", "--output", "--outdir", "--out-dir", "--log"}


@pytest.mark.parametrize("command, parser", list(plugin_parsers()), ids=lambda x: x
                         if isinstance(x, str) else "")
def test_every_command_spells_each_idea_the_same_way(command, parser):
    options = {s: action for action in parser._actions for s in action.option_strings}
    assert not RETIRED & set(options), f"{command}: use --steps, --seeds, --out, --save"
    assert "--json" in options, f"{command} has no --json"
    assert not ("--seed" in options and "--seeds" in options), \
        f"{command}: --seed (one seed for the whole command) or --seeds (one run per seed)"
    if "--seeds" in options:   # a list of seeds, one run each, never a count
        seeds = options["--seeds"]
        assert seeds.option_strings == ["--seeds"] and seeds.nargs == "+" \
            and seeds.type is int and isinstance(seeds.default, list), command
    if "--seed" in options:    # one seed
        assert options["--seed"].nargs is None and options["--seed"].type is int, command
    if "--out" in options:     # a folder, checked before any work
        assert options["--out"].metavar == "DIR", f"{command}: --out is a folder"
    for option, action in options.items():
        # rlcourse_machinery.cli keeps the command in args.command, args.name and args.func
        assert action.dest not in ("command", "name", "func"), \
            f"{command} {option}: its dest {action.dest!r} would replace the command's own"
        if option in ("--seed", "--seeds"):
            assert action.__class__.__name__ == "checked(seed)", f"{command} {option} unchecked"


def test_the_convention_test_sees_a_retired_name():
    import argparse

    from rlcourse_machinery.bench import _cartpole

    parser = argparse.ArgumentParser()
    _cartpole.add_arguments(parser, steps=10)
    parser.add_argument("--total-timesteps", type=int)
    parser.add_argument("--json", action="store_true")
    with pytest.raises(AssertionError, match="use --steps"):
        test_every_command_spells_each_idea_the_same_way("demo", parser)
    clash = argparse.ArgumentParser()
    _cartpole.add_arguments(clash, steps=10)
    clash.add_argument("--json", action="store_true")
    clash.add_argument("--name")
    with pytest.raises(AssertionError, match="would replace the command's own"):
        test_every_command_spells_each_idea_the_same_way("demo", clash)


def test_a_plugin_is_imported_for_its_own_subcommand_only():
    """An option's value equal to a plugin's name (``--out fetchslide``) imports nothing."""
    code = ("import sys; from rlcourse_machinery.cli import build_parser; "
            "build_parser(['train', 'cartpole', '--out', 'fetchslide', '--seeds', '0']); "
            "print(' '.join(m for m in sys.modules if m.startswith('rlcourse_machinery.')))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr
    imported = result.stdout.split()
    assert "rlcourse_machinery.train.cartpole" in imported
    assert not [m for m in imported if "fetchslide" in m], imported


def test_train_commands_print_json_as_bench_commands_do(tmp_path, capsys):
    import json

    from rlcourse_machinery.cli import main

    assert main(["train", "sarsa-schedules", "--seeds", "0", "--episodes-scale", "0.0002",
                 "--out", str(tmp_path), "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["out"] == str(tmp_path / "sarsa_schedules.json")
    assert (tmp_path / "sarsa_schedules.json").exists()


def test_the_command_table_names_every_command_module_and_only_those():
    import pkgutil

    from rlcourse_machinery import bench, commands, train

    for package, table in ((bench, commands.BENCH), (train, commands.TRAIN)):
        modules = {f"{package.__name__}.{info.name}" for info in pkgutil.iter_modules(
            package.__path__) if not info.name.startswith("_")}
        assert sorted(module for module, _ in table.values()) == sorted(modules)
        assert all(help_text and "\n" not in help_text for _, help_text in table.values())
