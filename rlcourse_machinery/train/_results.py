"""Result files of the training commands: JSON logs and CSV logs that merge rows by seed.

Both are published through `rlcourse_machinery.train._runs.Run` (atomically, at the end of a
successful run, with a provenance sidecar)."""

import csv
import io
import json
import sys


def publish_json(run, name, result: dict) -> dict:
    """Publish `result` as the JSON file ``OUT/name``; return ``{"out", "seconds"}``."""
    text = json.dumps(result, separators=(",", ":"))
    run.path(name).write_text(text)                   # the run folder keeps its own copy
    run.publish({name: text})
    print(f"wrote {run.out / name} in {result['seconds']} s", file=sys.stderr)
    return {"out": str(run.out / name), "seconds": result["seconds"]}


def csv_text(rows, columns) -> str:
    buffer = io.StringIO(newline="")
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\r\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def merge_csv_rows(old, rows, columns, key, replace):
    """`rows` merged into the CSV text `old` (bytes or None): the old rows whose `key`
    fields (the last one an integer seed) form a tuple in `replace` are dropped, so
    rerunning one seed replaces its rows and keeps the others. Returns ``(bytes, replaced
    keys as lists)``."""
    def key_of(row):
        return [*(str(row[k]) for k in key[:-1]), int(row[key[-1]])]

    replaced = [[*map(str, k[:-1]), int(k[-1])] for k in replace]
    kept = []
    if old is not None:
        kept = [r for r in csv.DictReader(io.StringIO(old.decode(), newline=""))
                if key_of(r) not in replaced]
    return csv_text(kept + rows, columns).encode(), replaced


def merger(rows, columns, key, replace):
    """The `Run.publish` content that merges `rows` into the destination's CSV."""
    return lambda old: merge_csv_rows(old, rows, columns, key, replace)
