"""Make a pythonfmu FMU loadable by native (non-Python) FMI hosts on Linux.

pythonfmu 0.7.0's ``binaries/linux64/<id>.so`` embeds CPython without linking
libpython: it works inside Python hosts (fmpy) only. `make_native_loadable`
post-processes a built FMU in place:

* compiles ``native_shim.c`` into ``binaries/linux64/lib<id>_native.so`` with
  the building Python's facts baked in (version, libpython, home, packages);
* with patchelf, adds that shim and libpython as DT_NEEDED of ``<id>.so`` and
  sets its RUNPATH to ``$ORIGIN:<libpython folder>``;
* leaves every other entry (Windows binaries, resources, ...) untouched.

See NATIVE.md for what an importing machine needs. Running it twice gives the
same FMU (the shim is rebuilt, nothing is added twice).
"""
from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree

__all__ = ["NativeToolMissing", "NativeBuildError", "PythonFacts", "python_facts",
           "make_native_loadable", "shim_name", "find_tool"]

SHIM_SOURCE = Path(__file__).with_name("native_shim.c")


class NativeBuildError(RuntimeError):
    """The FMU cannot be made native-loadable (not a pythonfmu FMU, static Python, ...)."""


class NativeToolMissing(NativeBuildError):
    """gcc or patchelf is not available."""


@dataclass(frozen=True)
class PythonFacts:
    version: str                 # "3.11"
    libpython_soname: str        # "libpython3.11.so.1.0"
    libpython_path: str          # absolute path of that file
    home: str                    # PYTHONHOME value: "prefix" or "prefix:exec_prefix"
    stdlib_landmark: str         # <stdlib>/os.py
    pythonpath: list[str] = field(default_factory=list)  # environment's site-packages


def _site_dirs_with_pth(dirs: list[str]) -> list[str]:
    """dirs plus the plain folders their .pth files add (import lines are skipped)."""
    out: list[str] = []
    for d in dirs:
        if d not in out:
            out.append(d)
        p = Path(d)
        if not p.is_dir():
            continue
        for pth in sorted(p.glob("*.pth")):
            try:
                lines = pth.read_text(encoding="utf-8", errors="replace").splitlines()
            except OSError:
                continue
            for line in lines:
                line = line.strip()
                if not line or line.startswith(("#", "import ", "import\t")):
                    continue
                extra = (p / line).resolve()
                if extra.is_dir() and str(extra) not in out:
                    out.append(str(extra))
    return out


def python_facts(extra_paths=()) -> PythonFacts:
    """What the shim must know about the Python running this function."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        raise NativeBuildError(
            f"this Python ({sys.executable}) is built without a shared libpython "
            "(Py_ENABLE_SHARED=0); native hosts need libpythonX.Y.so. Use a Python "
            "configured with --enable-shared (Debian's python3, pyenv with "
            "PYTHON_CONFIGURE_OPTS=--enable-shared, ...).")
    soname = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY")
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    candidates = [Path(libdir) / soname]
    multiarch = sysconfig.get_config_var("MULTIARCH")
    if multiarch:
        candidates.append(Path(libdir) / multiarch / soname)
    lib = next((c for c in candidates if c.exists()), None)
    if lib is None:
        raise NativeBuildError(f"cannot find {soname} in {', '.join(map(str, candidates))}")
    home = sys.base_prefix if sys.base_prefix == sys.base_exec_prefix else \
        f"{sys.base_prefix}:{sys.base_exec_prefix}"
    stdlib = sysconfig.get_paths(vars={"base": sys.base_prefix, "installed_base": sys.base_prefix,
                                       "platbase": sys.base_exec_prefix})["stdlib"]
    paths: list[str] = []
    if sys.prefix != sys.base_prefix:  # a venv: its site-packages are unknown to the embedded Python
        paths.extend(site.getsitepackages())
    paths.extend(str(Path(p).resolve()) for p in extra_paths)
    for p in (home, *paths):
        if '"' in p or "\\" in p:
            raise NativeBuildError(f"unsupported character in path {p!r}")
    return PythonFacts(
        version=f"{sys.version_info.major}.{sys.version_info.minor}",
        libpython_soname=soname,
        libpython_path=str(lib),
        home=home,
        stdlib_landmark=str(Path(stdlib) / "os.py"),
        pythonpath=_site_dirs_with_pth(paths),
    )


def find_tool(name: str) -> str | None:
    """A tool on PATH, or next to this Python (pip's patchelf lands in the venv's bin)."""
    found = shutil.which(name)
    if found:
        return found
    for d in {Path(sys.executable).parent, Path(sys.prefix) / "bin"}:
        if (d / name).is_file() and os.access(d / name, os.X_OK):
            return str(d / name)
    return None


def shim_name(model_identifier: str) -> str:
    return f"lib{model_identifier}_native.so"


def _model_identifier(zf: zipfile.ZipFile) -> str:
    root = ElementTree.fromstring(zf.read("modelDescription.xml"))
    cs = root.find("CoSimulation")
    if cs is None or not cs.get("modelIdentifier"):
        raise NativeBuildError("modelDescription.xml has no CoSimulation modelIdentifier")
    return cs.get("modelIdentifier")


def _c_string(s: str) -> str:
    return '"' + s + '"'


def _run(cmd: list[str]) -> str:
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise NativeBuildError(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr.strip()}")
    return r.stdout


def compile_shim(out: Path, facts: PythonFacts, cc: str) -> None:
    defines = {
        "NATIVE_PY_VERSION": facts.version,
        "NATIVE_LIBPYTHON_SONAME": facts.libpython_soname,
        "NATIVE_LIBPYTHON_PATH": facts.libpython_path,
        "NATIVE_PYTHONHOME": facts.home,
        "NATIVE_STDLIB_LANDMARK": facts.stdlib_landmark,
        "NATIVE_PYTHONPATH": ":".join(facts.pythonpath),
    }
    cmd = [cc, "-shared", "-fPIC", "-O2", "-Wall", "-o", str(out), str(SHIM_SOURCE),
           f"-Wl,-soname,{out.name}"]
    cmd += [f"-D{k}={_c_string(v)}" for k, v in defines.items()]
    cmd += ["-ldl"]
    _run(cmd)


def make_native_loadable(fmu_path, *, extra_pythonpath=(), cc: str | None = None,
                         patchelf: str | None = None) -> Path:
    """Post-process the pythonfmu FMU at `fmu_path` in place; returns its path.

    extra_pythonpath: folders the embedded Python must also search (appended
    to PYTHONPATH by the shim when they exist on the importing machine).
    Raises NativeToolMissing without gcc/patchelf, NativeBuildError otherwise.
    """
    fmu_path = Path(fmu_path)
    cc = cc or os.environ.get("CC") or find_tool("gcc") or find_tool("cc")
    patchelf = patchelf or find_tool("patchelf")
    if not cc or not shutil.which(cc) and not Path(cc).is_file():
        raise NativeToolMissing("no C compiler (gcc) found: install gcc "
                                "(apt-get install gcc) to make FMUs loadable by native hosts")
    if not patchelf:
        raise NativeToolMissing("patchelf not found: `pip install patchelf` "
                                "(or apt-get install patchelf) to make FMUs loadable by native hosts")
    facts = python_facts(extra_pythonpath)

    with zipfile.ZipFile(fmu_path) as zf:
        mid = _model_identifier(zf)
        so_arc = f"binaries/linux64/{mid}.so"
        shim_arc = f"binaries/linux64/{shim_name(mid)}"
        names = zf.namelist()
        if so_arc not in names:
            raise NativeBuildError(f"{fmu_path} has no {so_arc}")

        with tempfile.TemporaryDirectory(prefix="native_fmu_") as tmp:
            tmp = Path(tmp)
            so = tmp / f"{mid}.so"
            so.write_bytes(zf.read(so_arc))
            shim = tmp / shim_name(mid)
            compile_shim(shim, facts, cc)

            needed = _run([patchelf, "--print-needed", str(so)]).split()
            # Our shim first so its constructor is ordered like the loader sees it;
            # libpython for the FMU's own Python symbols.
            for lib in (facts.libpython_soname, shim.name):
                if lib not in needed:
                    _run([patchelf, "--add-needed", lib, str(so)])
            libdir = str(Path(facts.libpython_path).parent)
            _run([patchelf, "--set-rpath", f"$ORIGIN:{libdir}", str(so)])

            out = tmp / "out.fmu"
            with zipfile.ZipFile(out, "w") as dst:
                for info in zf.infolist():
                    if info.filename == shim_arc:
                        continue
                    data = so.read_bytes() if info.filename == so_arc else zf.read(info)
                    dst.writestr(info, data, compress_type=info.compress_type)
                shim_info = zipfile.ZipInfo(shim_arc, date_time=zf.getinfo(so_arc).date_time)
                shim_info.external_attr = 0o755 << 16
                dst.writestr(shim_info, shim.read_bytes(), compress_type=zipfile.ZIP_DEFLATED)
            zf.close()
            os.replace(out, fmu_path)
    return fmu_path


def native_info(fmu_path) -> dict:
    """NEEDED entries and RUNPATH of an FMU's Linux binary (for tests/diagnostics)."""
    patchelf = find_tool("patchelf")
    if not patchelf:
        raise NativeToolMissing("patchelf not found")
    with zipfile.ZipFile(fmu_path) as zf, tempfile.TemporaryDirectory() as tmp:
        mid = _model_identifier(zf)
        so = Path(tmp) / f"{mid}.so"
        so.write_bytes(zf.read(f"binaries/linux64/{mid}.so"))
        return {
            "model_identifier": mid,
            "needed": _run([patchelf, "--print-needed", str(so)]).split(),
            "runpath": _run([patchelf, "--print-rpath", str(so)]).strip(),
            "files": sorted(zf.namelist()),
        }
