"""Files that are never half-written: written under a temporary name in the same folder (see
esoservo.base.tempdirs.part_name), flushed (and fsynced, unless durable=False), then renamed into
place; on any exception the temporary file is removed and the target is untouched."""
from __future__ import annotations

import hashlib
import os
from contextlib import contextmanager

from . import tempdirs


@contextmanager
def atomic_file(path, mode="w", durable=True, **kwargs):
    """open() for writing, under a temporary name renamed to `path` when the block ends.
    durable=False skips the fsync: readers still never see a partial file, only a power
    loss may lose the file (for many small files that can be written again)."""
    path = os.fspath(path)
    tmp = tempdirs.part_name(path)
    f = open(tmp, mode, **kwargs)
    try:
        yield f
        f.flush()
        if durable:
            os.fsync(f.fileno())
        f.close()
        os.replace(tmp, path)
    except BaseException:
        f.close()
        unlink_quietly(tmp)
        raise


def atomic_write(path, data: bytes, durable=True) -> dict:
    """Write bytes atomically (see atomic_file); returns {"bytes": n, "sha256": hex}."""
    with atomic_file(path, "wb", durable=durable) as f:
        f.write(data)
    return {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def unlink_quietly(path):
    """Remove a file if it is there; nothing if it is not or cannot be."""
    try:
        os.unlink(path)
    except OSError:
        pass
