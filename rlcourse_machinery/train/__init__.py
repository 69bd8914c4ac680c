"""Training commands behind ``rlcourse train NAME``.

Each module in this package is named with its line of help in `rlcourse_machinery.commands`
and defines ``add_arguments(parser)`` and ``run(args) -> dict``, like the benchmarks in
`rlcourse_machinery.bench` (``--json`` is added for it: the returned summary as one JSON
object on the last line). Options follow the command line's conventions
(`rlcourse_machinery.arguments`: ``--steps``, ``--seeds``, ``--out DIR``), each value
checked while parsing. Heavy training lives here, never in a notebook: notebooks
load the results (small checkpoints and CSV logs in `rlcourse/data`).
"""
