"""Output folders and files that are never half-written, stale or shared.

* files are written by esoservo.base.files.atomic_file / atomic_write: never half-written.
* `OutputFolder(path)`: checked at once (not a file, not under a file, writable, not used
  by another live run: one OutputError line). `begin()` creates it, takes the lock
  (.esoservo.lock, an flock held for the life of the run: the kernel drops it when the
  process dies, so a SIGKILLed run's lock is taken over), removes the .part files of dead
  processes and the files of an earlier run (those its run.json names, and result.csv,
  run.json, metrics.json). `write(name, data)` writes one file atomically and notes its
  size and sha256; `finish(metadata)` writes run.json last, naming every file of this run.
"""
from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import math
import os
import tempfile

from ..base import tempdirs
from ..base.files import atomic_write, unlink_quietly
from .errors import OutputError

LOCK = ".esoservo.lock"
RUN_JSON = "run.json"
STANDARD_FILES = ("result.csv", "result.npy", "run.json", "metrics.json")


def json_bytes(doc) -> bytes:
    """Strict JSON (NaN and infinities become null), indented, with a final newline."""
    return (json.dumps(finite(doc), indent=2, allow_nan=False, default=_json_default)
            + "\n").encode()


def finite(x):
    """A copy of a JSON-like document with every non-finite float replaced by None."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite(v) for v in x]
    if hasattr(x, "item") and hasattr(x, "dtype"):   # numpy scalar
        return finite(x.item())
    return x


def _json_default(x):
    return str(x)


def sha256_file(path, chunk=1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(chunk), b""):
            h.update(block)
    return h.hexdigest()


def check_folder(path, what="output folder"):
    """OutputError (one line) unless `path` is, or can be made, a writable folder."""
    path = os.path.abspath(os.fspath(path))
    if os.path.exists(path) and not os.path.isdir(path):
        raise OutputError(f"{what} {path} is a file, not a folder; give a folder (it is "
                          "created if missing)")
    parent = path
    while not os.path.exists(parent):
        up = os.path.dirname(parent)
        if up == parent:
            break
        parent = up
    if not os.path.isdir(parent):
        raise OutputError(f"{what} {path} cannot be created: {parent} is a file")
    try:   # os.access says yes to root everywhere: try it
        fd, probe = tempfile.mkstemp(dir=parent, prefix=".esoservo-probe-")
    except OSError as e:
        raise OutputError(f"{what} {path}: {parent} is not writable ({e.strerror})") from None
    os.close(fd)
    unlink_quietly(probe)
    return path


def check_disk(path, need):
    """OutputError when the file system of `path` (or its first existing parent) has less
    free space than `need` bytes."""
    import shutil
    probe = os.path.abspath(path)
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    free = shutil.disk_usage(probe).free
    if need > free:
        raise OutputError(f"the run would write about {need / 1e6:,.0f} MB into {path}, more "
                          f"than the {free / 1e6:,.0f} MB free there; record fewer variables or "
                          "a longer output_interval, or shorten the run")


def _lock_holder(lock_path):
    try:
        with open(lock_path) as f:
            return f.read().strip() or "?"
    except OSError:
        return "?"


class OutputFolder:
    """One run's output folder; see the module docstring. Use as a context manager."""

    def __init__(self, path, what="output folder"):
        self.what = what
        self.path = check_folder(path, what)
        self.files = {}            # name -> {"bytes", "sha256", ...} written by this run
        self._lock_fd = None
        if os.path.isdir(self.path):
            self._refuse_if_locked()
            for name in STANDARD_FILES:
                if os.path.isdir(self.file(name)):
                    raise OutputError(f"{what} {self.path}: {name} in it is a folder; the run "
                                      "writes a file of that name (move the folder away)")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def file(self, name):
        return os.path.join(self.path, name)

    # ---- lock --------------------------------------------------------------------------
    def _refuse_if_locked(self):
        lock_path = self.file(LOCK)
        try:
            fd = os.open(lock_path, os.O_RDONLY)
        except OSError:
            return                  # no lock file: nobody uses it
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise OutputError(
                    f"{self.what} {self.path} is in use by another run (pid "
                    f"{_lock_holder(lock_path)}); wait for it or choose another folder") from None
            raise
        finally:
            os.close(fd)            # closing drops a lock we may just have taken

    def _lock(self):
        lock_path = self.file(LOCK)
        while True:
            try:
                fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as e:
                raise OutputError(f"{self.what} {self.path} is not writable: "
                                  f"{e.strerror}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise OutputError(
                    f"{self.what} {self.path} is in use by another run (pid "
                    f"{_lock_holder(lock_path)}); wait for it or choose another folder") from None
            # the holder before us may have removed the file between our open and flock
            try:
                same = os.stat(lock_path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._lock_fd = fd

    def close(self):
        """Release the lock (the lock file goes too)."""
        if self._lock_fd is not None:
            unlink_quietly(self.file(LOCK))
            os.close(self._lock_fd)
            self._lock_fd = None

    # ---- the run -----------------------------------------------------------------------
    def begin(self):
        """Create the folder, lock it, remove dead processes' .part files and the previous
        run's files. Idempotent."""
        if self._lock_fd is not None:
            return self
        try:
            os.makedirs(self.path, exist_ok=True)
        except OSError as e:
            raise OutputError(f"{self.what} {self.path} cannot be created: {e.strerror}") from None
        self._lock()
        tempdirs.remove_leftovers(self.path)
        self._remove_previous()
        return self

    def _remove_previous(self):
        names = []
        try:
            with open(self.file(RUN_JSON)) as f:
                listed = json.load(f).get("files", {})
            if isinstance(listed, dict):
                names = [n for n in listed if isinstance(n, str)]
        except (OSError, ValueError, AttributeError):
            pass
        # run.json first: a run killed while cleaning up leaves no run.json naming old files
        for name in [RUN_JSON] + names + list(STANDARD_FILES):
            target = os.path.normpath(self.file(name))
            if os.path.dirname(target) != self.path and not target.startswith(self.path + os.sep):
                continue          # a hostile or foreign run.json names nothing outside
            if os.path.islink(target) or os.path.isfile(target):
                unlink_quietly(target)

    def write(self, name, data: bytes, **info) -> dict:
        entry = atomic_write(self.file(name), data)
        entry.update(info)
        self.files[name] = entry
        return entry

    def add(self, name, **info):
        """Note a file of this run written by someone else (e.g. a figure)."""
        path = self.file(name)
        self.files[name] = {"bytes": os.path.getsize(path), "sha256": sha256_file(path), **info}

    def finish(self, metadata: dict) -> dict:
        """run.json, written last: the metadata plus "files" of this run."""
        doc = dict(metadata)
        doc["files"] = dict(self.files)
        atomic_write(self.file(RUN_JSON), json_bytes(doc))
        return doc


def verify(csv_path, allow_partial=False):
    """Refuse (OutputError, one line) a CSV whose run.json beside it says it is not complete
    or whose checksum does not match; a CSV without such a run.json passes."""
    csv_path = os.path.abspath(os.fspath(csv_path))
    folder, name = os.path.split(csv_path)
    run_json = os.path.join(folder, RUN_JSON)
    try:
        with open(run_json) as f:
            doc = json.load(f)
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as e:
        raise OutputError(f"{run_json}: cannot be read ({e}); cannot tell whether {name} "
                          "is complete") from None
    entry = (doc.get("files") or {}).get(name) if isinstance(doc, dict) else None
    if entry is None:
        return None
    if not entry.get("complete", True) and not allow_partial:
        raise OutputError(f"{csv_path} is the partial result of a run that did not complete "
                          f"({doc.get('error')}); --partial to use it anyway")
    size = os.path.getsize(csv_path)
    if size != entry.get("bytes") or sha256_file(csv_path) != entry.get("sha256"):
        raise OutputError(f"{csv_path} does not match the checksum in {run_json} (changed or "
                          "truncated since the run wrote it)")
    return entry
