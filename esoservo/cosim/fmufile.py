"""What is read from an FMU file, read once per file version and process: its model
description (fmpy's read_model_description), the names in its archive (checked by
esoservo.cosim.archive: names, sizes, CRCs) and its SHA-256 (the library pool's key).

The one cache of these: a file version is its real path, size, mtime, inode and device,
so a rebuilt FMU is read again. The objects returned are shared: callers must not change
them. fmpy is imported only when a model description is first read.
"""

import hashlib
import os
import threading

from . import archive

_FILES = {}                  # file version -> {"md": ..., "entries": ..., "sha256": ...}
_LOCK = threading.Lock()


def _version(path):
    """The file's identity: one stat (the inode and device tell files apart, the path is
    for reading; abspath costs no system call, realpath one per path component)."""
    st = os.stat(path)
    return os.path.abspath(path), st.st_size, st.st_mtime_ns, st.st_ino, st.st_dev


def _cached(path, what, read, key=None):
    """The `what` fact of this version of the file, read by read(path) the first time."""
    key = key or _version(path)
    facts = _FILES.get(key)
    if facts is None or what not in facts:
        value = read(path)
        with _LOCK:
            facts = _FILES.setdefault(key, {})
            facts.setdefault(what, value)
    return facts[what]


def _read_description(path):
    from fmpy.model_description import read_model_description
    return read_model_description(os.fspath(path))


def _read_entries(path):
    with archive.open_checked(path, "FMU") as z:   # ConfigurationError for a bad archive
        archive.check_contents(path, z, "FMU")       # sizes and CRCs too: before any run begins
        return frozenset(z.namelist())


def _read_digest(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def model_description(path):
    """fmpy's ModelDescription of the FMU at `path` (shared; do not change it)."""
    return _cached(path, "md", _read_description)


def entries(path):
    """The names in the FMU's archive (a frozenset), after esoservo.cosim.archive's checks."""
    return _cached(path, "entries", _read_entries)


def description_and_entries(path):
    """(model_description(path), entries(path)) with one look at the file; the archive is
    checked first, so a bad archive is refused before fmpy parses it."""
    key = _version(path)
    names = _cached(path, "entries", _read_entries, key)
    return _cached(path, "md", _read_description, key), names


def sha256(path):
    """The hex SHA-256 of the file's content."""
    return _cached(path, "sha256", _read_digest)
