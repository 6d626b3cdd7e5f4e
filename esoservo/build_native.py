"""Python-free builds of our three FMUs: C physics + one FMI 2.0 / 3.0 layer.

The physics are C ports of the Python modules (native/models/); the FMI function
layers (native/src/) are written once for all three FMUs; each FMU's variable table
(value references, names, types, causality, variability, start, min, max, unit) and
its model descriptions are generated here from the same `interface.py` VARIABLES that
the Python builds use, so that the builds cannot differ in them.
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NATIVE = ROOT / "native"
# IEEE double arithmetic in the Python's operation order: no fused multiply-add, no fast-math
CFLAGS = ("-O2", "-fno-fast-math", "-ffp-contract=off", "-std=c99", "-Wall", "-Wextra",
          "-fvisibility=hidden")


class NativeBuildError(RuntimeError):
    """A native FMU cannot be built (no C compiler, a compile error)."""


def find_compiler(name: str = "gcc") -> str | None:
    return shutil.which(name)


def compile_shared(sources, output: Path, compiler: str = "gcc", include=(), defines=(),
                   extra=()) -> Path:
    """Compile C sources into the shared library `output`; raises NativeBuildError."""
    exe = find_compiler(compiler)
    if exe is None:
        raise NativeBuildError(f"no C compiler {compiler!r} on PATH (apt-get install gcc)")
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    cmd = [exe, *CFLAGS, "-shared", "-o", str(output)]
    if not compiler.endswith("mingw32-gcc"):
        cmd.insert(1, "-fPIC")
    cmd += [f"-I{i}" for i in include] + [f"-D{d}" for d in defines] + list(extra)
    cmd += [str(s) for s in sources] + ["-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise NativeBuildError(f"{' '.join(cmd)} failed:\n{r.stderr}")
    return output


def compile_physics_probe(folder: Path) -> Path:
    """The physics C files with test entry points (tests/test_native_physics.py)."""
    models = NATIVE / "models"
    sources = [models / f for f in ("pyfloat.c", "dcmotor.c", "esocontroller.c", "trajectory.c")]
    return compile_shared(sources + [NATIVE / "tests" / "physics_probe.c"],
                          Path(folder) / "physics_probe.so", include=[models])
