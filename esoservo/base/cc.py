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

The platforms our FMUs' binaries are built for (PLATFORMS, the one table): a platform is a GNU
cross compiler (its Debian package), its flags, its library suffix and, for running its
programs on an x86_64 Linux machine, an emulator (its package); the binary folder names of
FMI 2.0 and 3.0 are derived from its architecture and system. The platform of this machine
compiles with compiler() ($CC), every other with <triple>-gcc.

    PLATFORMS, platform(name), host_platform(), available(platforms) -> (found, missing lines)
"""
from __future__ import annotations

import hashlib
import os
import platform as _machine
import shlex
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

# IEEE double arithmetic in the Python's operation order: no fused multiply-add, no fast-math
# (a non-void function that can end without its return value is refused: undefined behaviour)
CFLAGS = ("-O2", "-fno-fast-math", "-ffp-contract=off", "-std=c99", "-Wall", "-Wextra",
          "-Werror=return-type", "-fvisibility=hidden")
# the binaries of our FMUs: the FMI layer, the backend and the model are separate files, and a
# call crosses three of them; link-time optimization inlines across them, and -O3 inlines and
# unrolls more (the arithmetic is the same: CFLAGS hold for every function). A compiler or
# linker without LTO ($CC=clang without its linker plugin) builds with -O3 alone: slower, the
# same results.
FMU_BINARY_FLAGS = ("-O3", "-flto")
WITHOUT_LTO = ("-O3",)


@dataclass(frozen=True)
class Platform:
    """Where a binary runs, and how it is compiled for it."""
    arch: str                  # the FMI 3.0 architecture: x86_64, aarch64
    system: str                # the FMI 3.0 system: linux, windows
    triple: str                # the GNU target of its cross compiler: <triple>-gcc
    package: str               # the Debian package bringing that compiler
    suffix: str                # of its shared libraries
    shared_flags: tuple        # for a shared library (with CFLAGS)
    program_flags: tuple = ()  # for a program (with CFLAGS)
    emulator: tuple = ()       # runs its programs on an x86_64 Linux machine (see runner)
    emulator_package: str = ""

    @property
    def name(self) -> str:
        """The FMI-neutral name (FMI 3.0's folder): <arch>-<system>."""
        return f"{self.arch}-{self.system}"

    def folder(self, fmi_version: int) -> str:
        """The binaries/ folder of FMI 3.0 (<arch>-<system>) or FMI 2.0 (its standard names
        linux64, win64, darwin64 for x86_64; the FMI 3.0 name where 2.0 defines none)."""
        if fmi_version == 2 and self.arch == "x86_64":
            return {"windows": "win", "linux": "linux", "darwin": "darwin"}[self.system] + "64"
        return self.name

    @property
    def names(self) -> tuple:
        """The names --platforms accepts for it: its own and its FMI 2.0 folder's."""
        return tuple(dict.fromkeys((self.name, self.folder(2))))

    @property
    def is_host(self) -> bool:
        return self == host_platform()

    @property
    def runner(self) -> tuple:
        """The command words before a program of this platform to run it here: none on this
        machine's platform, else its emulator."""
        return () if self.is_host else self.emulator

    def compiler(self) -> list[str] | None:
        """Its compiler command: compiler() on this machine's platform, else <triple>-gcc on
        PATH; None when not installed."""
        if self.is_host:
            return compiler()
        found = shutil.which(f"{self.triple}-gcc")
        return [found] if found else None

    def missing_line(self) -> str:
        return (f"no {self.name} binaries: {self.triple}-gcc not found "
                f"(Debian/Ubuntu: apt-get install {self.package})")


# reproducible DLLs: libgcc linked in (no libgcc_s DLL), no symbols, no time stamp, and a fixed
# image base (the automatic one is a hash of the output path, here a temporary folder)
_WINDOWS = ("-static-libgcc", "-s", "-Wl,--no-insert-timestamp", "-Wl,--disable-auto-image-base")
PLATFORMS = {p.name: p for p in (
    Platform("x86_64", "linux", "x86_64-linux-gnu", "gcc-x86-64-linux-gnu", ".so", ("-fPIC",)),
    # mingw-w64's C99 mode (__USE_MINGW_ANSI_STDIO) brings its own printf and strtod: %zu and
    # the shortest round-tripping digits as on Linux; the DLL imports KERNEL32 and msvcrt only
    Platform("x86_64", "windows", "x86_64-w64-mingw32", "gcc-mingw-w64-x86-64", ".dll", _WINDOWS,
             ("-static-libgcc",), ("wine",), "wine"),   # wine: the wine and wineserver commands over wine64
    Platform("aarch64", "linux", "aarch64-linux-gnu", "gcc-aarch64-linux-gnu", ".so", ("-fPIC",), (),
             ("qemu-aarch64", "-L", "/usr/aarch64-linux-gnu"), "qemu-user"),
)}
_ARCH = {"amd64": "x86_64", "x86_64": "x86_64", "arm64": "aarch64", "aarch64": "aarch64"}


def host_platform() -> Platform:
    """The platform of this machine: its entry in PLATFORMS, else one made for it (.so, -fPIC)."""
    arch = _ARCH.get(_machine.machine().lower(), _machine.machine().lower())
    system = {"win32": "windows", "cygwin": "windows"}.get(sys.platform, sys.platform.rstrip("0123456789"))
    known = PLATFORMS.get(f"{arch}-{system}")
    if known:
        return known
    return Platform(arch, system, "", "gcc", ".dylib" if system == "darwin" else ".so", ("-fPIC",))


def platform(name: str) -> Platform:
    """The platform a name of PLATFORMS names (its own or its FMI 2.0 folder's); ValueError
    listing the accepted otherwise."""
    for p in PLATFORMS.values():
        if name in p.names:
            return p
    accepted = ", ".join(" or ".join(p.names) for p in PLATFORMS.values())
    raise ValueError(f"unknown platform {name!r}; accepted: {accepted}")


def available(platforms) -> tuple[list[Platform], list[str]]:
    """(the platforms whose compiler is installed, one line per other naming its package)."""
    found, missing = [], []
    for p in platforms:
        try:
            command = p.compiler()
        except CompilerError as e:   # this machine's: no gcc, or $CC names none
            missing.append(str(e))
            continue
        if command:
            found.append(p)
        else:
            missing.append(p.missing_line())
    return found, missing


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
              cwd=None, command=None, flags=CFLAGS, target: Platform | None = None) -> Path:
    """The one compile recipe of every compiled build (the native FMUs' binaries for each
    platform, the Python builds' wrapper, the master's cached helpers, the test programs):
    CFLAGS (its arithmetic) for every one, then the target platform's flags for a shared
    library or a program (target: a PLATFORMS entry; default this machine's, with compiler()).
    lto: optimize across the files (FMU_BINARY_FLAGS), or with WITHOUT_LTO where the compiler or
    linker refuses -flto. With cwd, sources are named relative to it (no build folder path in the
    binary). command: another compiler than the target's, as a list of words.
    CompilerError on failure."""
    if lto:
        try:
            return compile_c(sources, output, shared=shared, include=include, defines=defines,
                             extra=(*FMU_BINARY_FLAGS, *extra), libs=libs, cwd=cwd, command=command,
                             flags=flags, target=target)
        except CompilerError:
            extra = (*WITHOUT_LTO, *extra)
    target = target or host_platform()
    cmd = list(command) if command else target.compiler()
    if not cmd:
        raise CompilerError(target.missing_line())
    output = Path(output).resolve()
    output.parent.mkdir(parents=True, exist_ok=True)
    own = target.shared_flags if shared else target.program_flags
    cmd = [*cmd, *own, *flags, *(["-shared"] if shared else []), "-o", str(output)]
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
