"""Zip archives from users (FMUs, SSPs): checked before use, extracted within limits.

Refused, with one ConfigurationError line naming the archive and the entry: entries whose
name is absolute, has a backslash or a drive letter, or leads out of the folder ("..");
symbolic links; entries larger than MAX_ENTRY_BYTES or together larger than
MAX_TOTAL_BYTES (a zip bomb: a 1.7 MB archive may declare a 1 GB entry; extraction also
counts the bytes really written, so a lying header does not get past, and zipfile checks
each entry's CRC-32); more than MAX_ENTRIES entries; paths of more than MAX_DEPTH folders or
MAX_NAME_BYTES bytes (os.makedirs recurses once per folder; file systems refuse longer names).

Every extraction of a user's archive goes through `extract`: FMUs (esoservo.cosim.pool, in
place of fmpy.extract) and SSPs.
"""
from __future__ import annotations

import os
import stat
import zipfile
import zlib

from .errors import ConfigurationError

MAX_ENTRY_BYTES = 512 * 2 ** 20     # one FMU / one file of an SSP
MAX_TOTAL_BYTES = 2 * 2 ** 30
MAX_ENTRIES = 100_000
MAX_DEPTH = 32                      # folders in an entry's path (an FMU has 3: binaries/linux64/x.so)
MAX_NAME_BYTES = 1024               # UTF-8 bytes of an entry's path (Linux: 4096 for the whole path)


def _fail(path, what):
    raise ConfigurationError(f"{path}: {what}")


def check(path, z: zipfile.ZipFile, what="archive"):
    """Check every entry's name, type and size (see the module docstring)."""
    infos = z.infolist()
    if len(infos) > MAX_ENTRIES:
        _fail(path, f"the {what} has {len(infos):,} entries; accepted: at most {MAX_ENTRIES:,}")
    total = 0
    for info in infos:
        name = info.filename
        shown = name if len(name) <= 80 else name[:60] + "..."
        if "\\" in name or name.startswith("/") or (len(name) > 1 and name[1] == ":"):
            _fail(path, f"{what} entry {shown!r} has an absolute or backslash path; accepted: "
                        "relative paths with '/'")
        parts = name.split("/")
        if ".." in parts or "\0" in name:
            _fail(path, f"{what} entry {shown!r} points outside the archive's folder")
        if len(parts) > MAX_DEPTH + 1 or len(name.encode("utf-8", "surrogateescape")) > MAX_NAME_BYTES:
            _fail(path, f"{what} entry {shown!r} has a path of {len(parts) - 1} folders and "
                        f"{len(name.encode('utf-8', 'surrogateescape'))} bytes; accepted: at most "
                        f"{MAX_DEPTH} folders and {MAX_NAME_BYTES} bytes")
        if stat.S_ISLNK(info.external_attr >> 16):
            _fail(path, f"{what} entry {shown!r} is a symbolic link; accepted: files and folders")
        if info.file_size > MAX_ENTRY_BYTES:
            _fail(path, f"{what} entry {shown!r} unpacks to {info.file_size / 2 ** 20:,.0f} MiB; "
                        f"accepted: at most {MAX_ENTRY_BYTES // 2 ** 20} MiB per entry")
        total += info.file_size
    if total > MAX_TOTAL_BYTES:
        _fail(path, f"the {what} unpacks to {total / 2 ** 20:,.0f} MiB; accepted: at most "
                    f"{MAX_TOTAL_BYTES // 2 ** 20} MiB")
    return infos


def open_checked(path, what="archive"):
    """A ZipFile whose entries passed `check`; ConfigurationError if it is no zip archive."""
    try:
        z = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
        _fail(path, f"not a readable zip archive ({e})")
    try:
        check(path, z, what)
    except BaseException:
        z.close()
        raise
    return z


def _unpack(path, z, info, what, write, total):
    """Stream one entry's data into write(block), counting the bytes: more than its header
    declares (or than MAX_TOTAL_BYTES in all) is refused, and so is a corrupt entry (zipfile
    checks the CRC-32 at its end). The running total."""
    written = 0
    try:
        with z.open(info) as src:
            while True:
                block = src.read(1 << 20)
                if not block:
                    break
                written += len(block)
                total += len(block)
                if written > max(info.file_size, 0) or total > MAX_TOTAL_BYTES:
                    _fail(path, f"{what} entry {info.filename[:80]!r} unpacks to more than its "
                                "header says; refused")
                write(block)
    except ConfigurationError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, zlib.error,
            NotImplementedError, RuntimeError, ValueError) as e:   # corrupt, or encrypted
        _fail(path, f"{what} entry {info.filename[:80]!r} cannot be unpacked ({e})")
    return total


def check_contents(path, z: zipfile.ZipFile, what="archive"):
    """Unpack every entry of a checked archive without writing it: a lying size or a bad
    CRC-32 is refused when the archive is first read, before any run begins."""
    total = 0
    for info in z.infolist():
        if not info.is_dir():
            total = _unpack(path, z, info, what, lambda block: None, total)


def extract(path, dest, what="archive"):
    """Extract a checked archive into the folder `dest`, counting the bytes written."""
    with open_checked(path, what) as z:
        total = 0
        for info in z.infolist():
            target = os.path.join(dest, *info.filename.split("/"))
            try:
                if info.is_dir():
                    os.makedirs(target, exist_ok=True)
                    continue
                os.makedirs(os.path.dirname(target), exist_ok=True)
                with open(target, "wb") as dst:
                    total = _unpack(path, z, info, what, dst.write, total)
            except OSError as e:   # a name the file system refuses, a full disk
                _fail(path, f"{what} entry {info.filename[:80]!r} cannot be written into {dest} "
                            f"({e.strerror or type(e).__name__})")
    return dest
