"""The C compiler driver: which compiler, with which flags, and the per-user cache of what
the master compiles for itself (its native stepping loop).

    compiler()                                  [$CC split into words] or gcc or cc; CompilerError
    compile_c(sources, output, ...)             the one compile recipe: a shared library (-fPIC
                                                where needed) or a program, with CFLAGS; lto=
                                                for the FMU binaries (-O3 -flto, else -O3)
    cached_shared_library(name, source)         path of the library built from one C source
                                                (and generated tables, header=), compiled
                                                once per source, compiler and flags

$CC is honoured everywhere a C compiler is needed (the native FMU builds, the Python builds'
wrapper, the master's helpers, the test programs); without it gcc, then cc, is looked up on
PATH.
"""
from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

# IEEE double arithmetic in the Python's operation order: no fused multiply-add, no fast-math
CFLAGS = ("-O2", "-fno-fast-math", "-ffp-contract=off", "-std=c99", "-Wall", "-Wextra",
          "-fvisibility=hidden")
# the binaries of our FMUs: the FMI layer, the backend and the model are separate files, and a
# call crosses three of them; link-time optimization inlines across them, and -O3 inlines and
# unrolls more (the arithmetic is the same: CFLAGS hold for every function). A compiler or
# linker without LTO ($CC=clang without its linker plugin) builds with -O3 alone: slower, the
# same results.
FMU_BINARY_FLAGS = ("-O3", "-flto")
WITHOUT_LTO = ("-O3",)


class CompilerError(RuntimeError):
    """No C compiler, or a compilation that failed: the message is one line (the first of
    the compiler's errors follows on the next lines)."""


def compiler() -> list[str]:
    """The compiler command: $CC (may hold options, e.g. "ccache gcc"), else gcc, else cc."""
    env = os.environ.get("CC", "").strip()
    if env:
        words = shlex.split(env)
        if shutil.which(words[0]) is None and not Path(words[0]).is_file():
            raise CompilerError(f"$CC is {env!r} but {words[0]!r} is not an executable on PATH")
        return words
    for name in ("gcc", "cc"):
        found = shutil.which(name)
        if found:
            return [found]
    raise CompilerError("no C compiler found (neither $CC nor gcc nor cc on PATH): "
                        "install one, e.g. apt-get install gcc")


def compile_c(sources, output, *, shared=True, lto=False, include=(), defines=(), extra=(), libs=(),
              cwd=None, command=None, flags=CFLAGS) -> Path:
    """The one compile recipe of every compiled build (the native FMUs' binaries, their mingw
    cross build, the Python builds' wrapper, the master's cached helpers, the test programs):
    CFLAGS (its arithmetic) for every one, -fPIC for shared libraries (not for Windows DLLs).
    lto: optimize across the files (FMU_BINARY_FLAGS), or with WITHOUT_LTO where the compiler or
    linker refuses -flto. With cwd, sources are named relative to it (no build folder path in the
    binary). command: another compiler than compiler()'s (a cross compiler), as a list of words.
    CompilerError on failure."""
    if lto:
        try:
            return compile_c(sources, output, shared=shared, include=include, defines=defines,
                             extra=(*FMU_BINARY_FLAGS, *extra), libs=libs, cwd=cwd, command=command,
                             flags=flags)
        except CompilerError:
            extra = (*WITHOUT_LTO, *extra)
    cmd = list(command) if command else compiler()
    output = Path(output).resolve()
    output.parent.mkdir(parents=True, exist_ok=True)
    pic = ["-fPIC"] if shared and not cmd[-1].endswith("mingw32-gcc") else []   # DLLs need none
    cmd = [*cmd, *pic, *flags, *(["-shared"] if shared else []), "-o", str(output)]
    cmd += [f"-I{i}" for i in include] + [f"-D{d}" for d in defines] + list(extra)
    cmd += [str(s) for s in sources] + list(libs) + ["-lm"]
    _run(cmd, cwd)
    return output


def _run(cmd, cwd=None):
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd)
    except OSError as e:
        raise CompilerError(f"cannot run {cmd[0]}: {e}") from None
    if r.returncode != 0:
        raise CompilerError(f"{' '.join(cmd)} failed:\n{r.stderr.strip()}")


def cache_dir() -> Path:
    """Where compiled helpers are kept: $XDG_CACHE_HOME/esoservo, else ~/.cache/esoservo."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "esoservo"


def cached_shared_library(name: str, source: bytes, flags=CFLAGS, libs=(), header=None) -> str:
    """The shared library compiled from `source` (C text): <cache_dir>/<name>-<hash>.so,
    the hash of the source, the compiler command and the flags; compiled into a temporary
    name in the same folder and renamed, so concurrent first uses never see half a file.
    header: (key bytes, make) for generated C text (tables) put before the source: keyed by
    what generates it (e.g. the generator's own source), made only when compiling."""
    cmd = compiler()
    key = hashlib.sha256(b"\0".join([source, " ".join(cmd).encode(),
                                     " ".join([*flags, *libs]).encode()]
                                    + ([b"header", header[0]] if header else [])))
    folder = cache_dir()
    path = folder / f"{name}-{key.hexdigest()[:16]}.so"
    if path.is_file():
        return str(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CompilerError(f"cannot make the cache folder {folder}: {e} "
                            "(set XDG_CACHE_HOME to a writable folder)") from None
    with tempfile.TemporaryDirectory(prefix=f".{name}-", dir=folder) as tmp:
        c_file = Path(tmp) / f"{name}.c"
        c_file.write_bytes((header[1]() + b"\n" if header else b"") + source)
        built = compile_c([c_file.name], Path(tmp) / f"{name}.so", cwd=tmp, flags=flags, libs=libs)
        os.replace(built, path)
    return str(path)
