"""The command line's checks: every option's value is checked while the line is parsed.

``parser.add_argument("--alpha", type=float, action=checked(validate.step_size))`` runs
`rlcourse.validate.step_size` on the value (on each value, with ``nargs``) as soon as
argparse reads it, so a command refuses a bad value before any work, with one line from
the ``rlcourse`` command and exit status 2::

    rlcourse bench cliff: error: --alpha must be a number in (0, 1], got -1.0: a step size
    lies in (0, 1], e.g. 0.1 (see `rlcourse bench cliff --help`)

The conventions of the command line (`tests/test_cli.py` checks them on every command):

* ``--steps N``: the budget of environment steps (per run);
* ``--seeds S [S ...]``: one independent run per seed; ``--seed S``: the one seed of a command
  that draws all its runs from it (run i uses S + i);
* ``--out DIR``: the folder a train command publishes into; ``--save FILE``: the file a
  benchmark also writes (its log, its tables);
* ``--json``: print the result as one JSON object on the last line of stdout.
"""

import argparse

from rlcourse import validate
from rlcourse.errors import InvalidValue


def checked(check):
    """An argparse action that stores the value(s) after ``check(option, value)`` passed;
    a value it refuses raises the check's `UsageError` out of ``parse_args`` (a
    `ValueError` or `TypeError` too), which the ``rlcourse`` command prints as one line."""
    class Checked(argparse.Action):
        def __call__(self, parser, namespace, values, option_string=None):
            for value in values if isinstance(values, list) else [values]:
                check(option_string, value)
            setattr(namespace, self.dest, values)

    Checked.__name__ = f"checked({check.__name__})"
    return Checked


def output_file(suffix):
    """The action of a file to write whose name ends in `suffix` (`validate.output_file`)."""
    def check(name, path):
        path = validate.output_file(name, path)
        if path.suffix != suffix:
            raise InvalidValue(f"{name} {path}: the file name must end in {suffix}, e.g. "
                               f"{path.with_suffix(suffix)}")
        return path

    check.__name__ = f"output_file({suffix!r})"
    return checked(check)


SEED = checked(validate.seed)                    # type=int
COUNT = checked(validate.positive_int)           # type=int: steps, episodes, runs, ...
POSITIVE = checked(validate.positive)            # type=float: a scale, a learning rate
FINITE = checked(validate.finite)                # type=float: a threshold of return
STEP_SIZE = checked(validate.step_size)          # type=float
PROBABILITY = checked(validate.probability)      # type=float: epsilon
OUTPUT_FOLDER = checked(validate.output_folder)  # the folder a command publishes into
