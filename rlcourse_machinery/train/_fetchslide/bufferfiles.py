"""A HER run's replay buffer as append-only chunk files beside its checkpoint (``--buffer-chunks``).

Without the option, every checkpoint holds the whole buffer (over 100 MB when full, written
again every few minutes). With it, each checkpoint writes only the episodes stored since
the previous one, as one new file ``buffer/episodes_FIRST.pt`` (FIRST: the count of episodes
stored before them), and records in ``checkpoint.pt`` which chunks make the buffer
(`manifest`). Then:

* a chunk is written completely (atomically, under a temporary name) before the checkpoint
  that names it, so a kill between the two leaves the previous checkpoint with all of its
  chunks; the next chunk, from the same FIRST, replaces the unreferenced one;
* a chunk is removed only after a checkpoint that no longer needs it has been written:
  when the ring buffer has overwritten all of its episodes (`remove_unreferenced`);
* `load_chunks` puts each episode back in the row it had (``stored % capacity``), so
  ``--resume`` restores the same buffer as from a checkpoint holding it whole.
"""

from pathlib import Path

import numpy as np

from rlcourse.errors import UsageError

FOLDER = "buffer"
CHUNK_KIND = "rlcourse-her-buffer-chunk"


def chunk_name(first):
    return f"{FOLDER}/episodes_{first:010d}.pt"


def write_chunk(out, buffer, manifest=None):
    """Write the episodes `buffer` stored since `manifest` (the previous checkpoint's; None:
    nothing on disk yet) as one chunk file; returns the manifest for the new checkpoint."""
    from rlcourse.fetchslide import save_file

    chunks = list(manifest["chunks"]) if manifest else []
    oldest = buffer.stored - len(buffer)            # the oldest episode still in the buffer
    first = max(manifest["stored"] if manifest else 0, oldest)
    if first < buffer.stored:
        rows = np.arange(first, buffer.stored) % buffer.capacity
        name = chunk_name(first)
        save_file(Path(out) / name, kind=CHUNK_KIND, first=first, count=len(rows),
                  **{key: getattr(buffer, key)[rows] for key in buffer.ARRAYS})
        chunks = [c for c in chunks if c["first"] < first]    # one replaced after a crash
        chunks.append({"file": name, "first": first, "count": len(rows)})
    return {"capacity": buffer.capacity, "horizon": buffer.horizon, "stored": buffer.stored,
            "size": len(buffer), "next": buffer.next,
            "chunks": [c for c in chunks if c["first"] + c["count"] > oldest]}


def load_chunks(out, buffer, manifest):
    """Fill `buffer` from the chunk files that `manifest` names (`write_chunk`)."""
    from rlcourse.fetchslide import load_file

    if (int(manifest["capacity"]), int(manifest["horizon"])) != (buffer.capacity,
                                                                 buffer.horizon):
        raise UsageError(f"the replay buffer in {out} holds {manifest['capacity']} x "
                         f"{manifest['horizon']} steps, not {buffer.capacity} x "
                         f"{buffer.horizon}")
    stored, size = int(manifest["stored"]), int(manifest["size"])
    oldest = stored - size
    for chunk in manifest["chunks"]:
        path = Path(out) / chunk["file"]
        if not path.is_file():
            raise UsageError(f"{path} is missing: the checkpoint's replay buffer is stored in "
                             f"{Path(out) / FOLDER}/; restore that folder to resume")
        state = load_file(path, required=("kind", "first", "count", *buffer.ARRAYS))
        if (state["kind"], int(state["first"]), int(state["count"])) != (
                CHUNK_KIND, chunk["first"], chunk["count"]):
            raise UsageError(f"{path} is not the chunk the checkpoint names (episodes "
                             f"{chunk['first']} .. {chunk['first'] + chunk['count'] - 1})")
        episodes = np.arange(max(chunk["first"], oldest), chunk["first"] + chunk["count"])
        for key in buffer.ARRAYS:
            getattr(buffer, key)[episodes % buffer.capacity] = np.asarray(
                state[key])[episodes - chunk["first"]]
    buffer.stored, buffer.size, buffer.next = stored, size, int(manifest["next"])


def remove_unreferenced(out, manifest):
    """Remove the chunk files that the checkpoint just written does not name (`manifest`
    None: a checkpoint holding the whole buffer needs none)."""
    keep = {Path(c["file"]).name for c in (manifest["chunks"] if manifest else [])}
    folder = Path(out) / FOLDER
    if folder.is_dir():
        for path in folder.glob("episodes_*.pt"):
            if path.name not in keep:
                path.unlink()
