"""Named benchmarks behind ``rlcourse bench NAME``.

Each module in this package is one benchmark, named with its line of help in
`rlcourse_machinery.commands` (``"testbed": ("rlcourse_machinery.bench.testbed", "...")``),
and defines:

    def add_arguments(parser): ...    # its own options (``--json`` is added for it),
                                      # checked while parsing (`rlcourse_machinery.arguments`)
    def run(args) -> dict: ...        # the measurement; the CLI prints it

With ``--json`` the last line printed is ``json.dumps(run(args))``; without it, a readable
table. Progress and notes go to stderr so that the last stdout line stays machine-readable.
Benchmarks check speed and quality targets; unit tests never time anything.
"""
