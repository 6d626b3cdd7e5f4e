"""Temporary folders and files named after the process that made them.

Every temporary folder of ours is `$TMPDIR/cosim-<kind>-<pid>-<random>` and every
temporary file beside an output is `.<name>.<pid>.<random>.part`: the pid in the name is
how a later process tells a SIGKILLed process's leftovers (safe to remove) from a live
process's work (left alone). Folders made here are removed at interpreter exit.
"""
from __future__ import annotations

import atexit
import os
import re
import shutil
import tempfile

_MINE: list[str] = []
_FOLDER = re.compile(r"^cosim-[A-Za-z0-9]+-(\d+)-")  # mkdtemp's random part has no "-"
_PART = re.compile(r"^\..+\.(\d+)\.[0-9a-f]{8}\.part$")


def alive(pid: int) -> bool:
    """Whether a process with this pid exists (ours or another user's)."""
    if pid <= 0:
        return False
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def make(kind: str) -> str:
    """A new temporary folder cosim-<kind>-<pid>-*, removed at exit (or by `remove`)."""
    folder = tempfile.mkdtemp(prefix=f"cosim-{kind}-{os.getpid()}-")
    _MINE.append(folder)
    return folder


def remove(folder: str) -> None:
    shutil.rmtree(folder, ignore_errors=True)
    if folder in _MINE:
        _MINE.remove(folder)


def remove_all() -> None:
    """Remove every folder this process made here (at exit, after a signal)."""
    for folder in list(_MINE):
        remove(folder)


def part_name(path: str) -> str:
    """The temporary name, in the same folder, under which `path` is written."""
    folder, name = os.path.split(os.fspath(path))
    return os.path.join(folder, f".{name}.{os.getpid()}.{os.urandom(4).hex()}.part")


def remove_leftovers(folder: str | None = None) -> list[str]:
    """Remove the temporary folders (cosim-*-<pid>-* in $TMPDIR) and, with `folder`, the .part files in it
    that dead processes left behind. Returns what was removed."""
    removed = []
    tmp = tempfile.gettempdir()
    for pattern, where in ((_FOLDER, tmp),) + (((_PART, folder),) if folder else ()):
        try:
            names = os.listdir(where)
        except OSError:
            continue
        for name in names:
            m = pattern.match(name)
            if m is None or alive(int(m.group(1))):
                continue
            path = os.path.join(where, name)
            try:
                if os.path.isdir(path) and not os.path.islink(path):
                    shutil.rmtree(path)
                else:
                    os.unlink(path)
                removed.append(path)
            except OSError:
                pass   # another process removed it first, or it is not ours to remove
    return removed


atexit.register(remove_all)
