"""Make a pythonfmu (FMI 2) or pythonfmu3 (FMI 3) FMU loadable by native (non-Python) FMI
hosts on Linux, with our FMI state machine in front of it.

pythonfmu 0.7.0's ``binaries/linux64/<id>.so`` and pythonfmu3 0.3.4's
``binaries/x86_64-linux/<id>.so`` embed CPython without linking libpython: they work
inside Python hosts (fmpy) only. `make_native_loadable` post-processes a built FMU in place:

* the original library moves, unmodified, to ``<id>_pythonfmu.so`` / ``<id>_pythonfmu3.so``
  beside it;
* ``<id>.so`` becomes a small forwarding wrapper: the one C FMI layer (``fmi_layer/c``: the
  core, the functions of the FMU's FMI version, the backend forwarding to pythonfmu) with the
  state-machine tables of its modelDescription.xml and the building Python's facts baked in
  (version, libpython, home, packages): it exports the FMI functions, loads libpython in
  native hosts only, and forwards every call the state machine allows to the original;
* every other entry (Windows binaries, resources, ...) is left untouched.

See NATIVE.md for what an importing machine needs. Running it twice gives the
same FMU (the wrapper is rebuilt, the original is kept). Needs a C compiler only: the caller
passes it (esoservo.base.cc.compiler(), the one driver: $CC, else gcc, else cc).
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

from esoservo.base import paths

__all__ = ["NativeToolMissing", "NativeBuildError", "PythonFacts", "python_facts",
           "make_native_loadable", "original_name", "find_tool"]

# The one C FMI layer of every compiled build (native builds and this wrapper): its folder and
# files. Each build compiles the core, the function layer of its FMI version and its backend.
LAYER_DIR = paths.FMI_LAYER_C
LAYER_CORE = ("fmu_core.c", "fmu_states.c", "fmu_core.h", "backend.h", "fmi_types.h", "pyfloat.c", "pyfloat.h")
# generated for each build beside them (build/ctables.py): the rules and variable table, the
# serialized FMU state's layout (fmi_layer/saved_state.py; with the model's fields when known)
LAYER_GENERATED = ("fmi_rules.h", "saved_layout.h")
LAYER_FMI = {2: "fmi2.c", 3: "fmi3.c"}
LAYER_BACKEND = {"physics": ("physics_backend.c", "model.h"),   # our C physics (build_native)
                 "python": ("python_backend.c", "python_host.c", "python_host.h")}               # pythonfmu / pythonfmu3 (this module)


def layer_files(fmi_version: int, backend: str) -> tuple[str, ...]:
    """The names (in LAYER_DIR) of the layer's files a build of `backend` compiles."""
    return (LAYER_FMI[fmi_version],) + LAYER_CORE + LAYER_BACKEND[backend]

# where each FMI version keeps the Linux binary, and what the original is called once wrapped
PLATFORM_DIR = {2: "linux64", 3: "x86_64-linux"}
ORIGINAL_KIND = {2: "pythonfmu", 3: "pythonfmu3"}


class NativeBuildError(RuntimeError):
    """The FMU cannot be made native-loadable (not a pythonfmu FMU, static Python, ...)."""


class NativeToolMissing(NativeBuildError):
    """gcc is not available."""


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
    """What the wrapper must know about the Python running this function."""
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
    # PYTHONPATH's entries come before the standard library in sys.path: the standard library
    # goes first, so that a package's module named like one of it (the `typing` backport that
    # universalmutator's comby pulls in) cannot shadow it in the embedded Python
    paths: list[str] = [stdlib, str(Path(stdlib) / "lib-dynload")]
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
    """A tool on PATH, or next to this Python (its venv's bin)."""
    found = shutil.which(name)
    if found:
        return found
    for d in {Path(sys.executable).parent, Path(sys.prefix) / "bin"}:
        if (d / name).is_file() and os.access(d / name, os.X_OK):
            return str(d / name)
    return None


def original_name(model_identifier: str, fmi_version: int = 2) -> str:
    """File name of pythonfmu's (FMI 2) / pythonfmu3's (FMI 3) own library beside the wrapper."""
    return f"{model_identifier}_{ORIGINAL_KIND[fmi_version]}.so"


def fmi_version_of(model_description: bytes) -> int:
    """2 or 3, from modelDescription.xml's fmiVersion."""
    version = ElementTree.fromstring(model_description).get("fmiVersion", "")
    if version.startswith("2."):
        return 2
    if version.startswith("3."):
        return 3
    raise NativeBuildError(f"fmiVersion {version!r}: only FMI 2.0 and 3.0 FMUs are wrapped")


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


def compile_wrapper(out: Path, facts: PythonFacts, model_identifier: str, cc: list[str],
                    model_description: bytes, model: str | None = None) -> None:
    """Compile the C FMI layer (layer_files(version, "python")) into `out` with the generated
    headers of `model_description` (esoservo.build.headers: the state-machine tables from its
    variables and esoservo.fmi_layer.rules; with our `model`'s own headers when it is one of
    ours) and the build's facts, by the one compile recipe (esoservo.base.cc.compile_c)."""
    from esoservo.base import cc as compile_recipe
    from .headers import generated_headers
    from .ctables import c_string
    root = ElementTree.fromstring(model_description)
    version = fmi_version_of(model_description)
    token = (root.get("guid") if version == 2 else root.get("instantiationToken")) or ""
    for name, text in generated_headers(version, "python", description=model_description,
                                         model=model).items():
        (out.parent / name).write_text(text, encoding="ascii")
    defines = {
        "NATIVE_PY_VERSION": facts.version,
        "NATIVE_LIBPYTHON_SONAME": facts.libpython_soname,
        "NATIVE_LIBPYTHON_PATH": facts.libpython_path,
        "NATIVE_PYTHONHOME": facts.home,
        "NATIVE_STDLIB_LANDMARK": facts.stdlib_landmark,
        "NATIVE_PYTHONPATH": ":".join(facts.pythonpath),
        "NATIVE_ORIGINAL": original_name(model_identifier, version),
        "NATIVE_ORIGINAL_KIND": ORIGINAL_KIND[version],
        # Model Exchange instances make the model's slave class (named so) in the FMU's script
        "NATIVE_MODEL_IDENTIFIER": model_identifier,
    }
    try:
        compile_recipe.compile_c(
            [LAYER_DIR / f for f in layer_files(version, "python") if f.endswith(".c")], out,
            include=[out.parent, LAYER_DIR],
            defines=[f"{k}={_c_string(v)}" for k, v in defines.items()] + [f"NATIVE_GUID={c_string(token)}"],
            # -z nodelete: the original (and Python in it) is never unloaded, so neither is the
            # wrapper that points into it (exit handlers registered through it stay valid).
            extra=[f"-Wl,-soname,{model_identifier}.so", "-Wl,-z,nodelete"],
            libs=["-ldl", "-lpthread"], command=cc)
    except compile_recipe.CompilerError as e:
        raise NativeBuildError(str(e)) from None


def make_native_loadable(fmu_path, cc: list[str] | None, *, extra_pythonpath=(),
                         facts: PythonFacts | None = None, model: str | None = None) -> Path:
    """Post-process the pythonfmu FMU at `fmu_path` in place; returns its path.

    cc: the C compiler command as words (esoservo.base.cc.compiler()); None: there is none.
    extra_pythonpath: folders the embedded Python must also search (appended
    to PYTHONPATH by the wrapper when they exist on the importing machine).
    facts: the Python to bake in (default: this one; tests use others).
    model: our model's registry name when the FMU is one of ours (its own generated headers).
    Raises NativeToolMissing without a compiler, NativeBuildError otherwise.
    """
    fmu_path = Path(fmu_path)
    if not cc:
        raise NativeToolMissing(NO_COMPILER)
    facts = facts or python_facts(extra_pythonpath)

    with zipfile.ZipFile(fmu_path) as zf:
        mid = _model_identifier(zf)
        version = fmi_version_of(zf.read("modelDescription.xml"))
        platform = PLATFORM_DIR[version]
        so_arc = f"binaries/{platform}/{mid}.so"
        orig_arc = f"binaries/{platform}/{original_name(mid, version)}"
        names = zf.namelist()
        if so_arc not in names:
            raise NativeBuildError(f"{fmu_path} has no {so_arc}")
        original = zf.read(orig_arc if orig_arc in names else so_arc)
        if f"lib{mid}_native.so".encode() in original:
            raise NativeBuildError(f"{fmu_path} was patched by the former shim design; "
                                   "rebuild it from its Python source")

        with tempfile.TemporaryDirectory(prefix="native_fmu_") as tmp:
            wrapper = Path(tmp) / f"{mid}.so"
            compile_wrapper(wrapper, facts, mid, cc, zf.read("modelDescription.xml"), model)
            so_info = zf.getinfo(so_arc)
            out = Path(tmp) / "out.fmu"
            with zipfile.ZipFile(out, "w") as dst:
                for info in zf.infolist():
                    if info.filename == orig_arc:
                        continue          # written right after the wrapper
                    if info.filename != so_arc:
                        dst.writestr(info, zf.read(info), compress_type=info.compress_type)
                        continue
                    dst.writestr(info, wrapper.read_bytes(), compress_type=info.compress_type)
                    orig_info = zipfile.ZipInfo(orig_arc, date_time=so_info.date_time)
                    orig_info.external_attr = so_info.external_attr or 0o755 << 16
                    dst.writestr(orig_info, original, compress_type=zipfile.ZIP_DEFLATED)
            zf.close()
            os.replace(out, fmu_path)
    return fmu_path


# the one line of a build without a C compiler (esoservo build exits 2 with it)
NO_COMPILER = ("no C compiler: building an FMU needs one for its C FMI layer ($CC, else gcc, else cc "
               "on PATH; Debian/Ubuntu: apt-get install gcc)")


def without_windows_binary(fmu_path) -> Path:
    """Drop pythonfmu(3)'s own libraries for Windows (and every platform but Linux x86_64) from a
    Python build: no C layer stands in front of them (the wrapper is built for this Linux only),
    so they would apply none of the rules. Windows and aarch64 hosts take the native builds
    (`esoservo build`: fmus/native/, a binary for each platform whose cross compiler is found)."""
    fmu_path = Path(fmu_path)
    with zipfile.ZipFile(fmu_path) as zf:
        version = fmi_version_of(zf.read("modelDescription.xml"))
        drop = [n for n in zf.namelist()
                if n.startswith("binaries/") and not n.startswith(f"binaries/{PLATFORM_DIR[version]}/")]
        if not drop:
            return fmu_path
        with tempfile.TemporaryDirectory(prefix="native_fmu_") as tmp:
            out = Path(tmp) / "out.fmu"
            with zipfile.ZipFile(out, "w") as dst:
                for info in zf.infolist():
                    if info.filename not in drop:
                        dst.writestr(info, zf.read(info), compress_type=info.compress_type)
            zf.close()
            os.replace(out, fmu_path)
    return fmu_path


def native_info(fmu_path) -> dict:
    """NEEDED entries of the FMU's Linux wrapper and original (for tests/diagnostics)."""
    readelf = find_tool("readelf")
    if not readelf:
        raise NativeToolMissing("readelf (binutils) not found")
    with zipfile.ZipFile(fmu_path) as zf, tempfile.TemporaryDirectory() as tmp:
        mid = _model_identifier(zf)
        version = fmi_version_of(zf.read("modelDescription.xml"))
        info = {"model_identifier": mid, "files": sorted(zf.namelist())}
        for key, name in (("needed", f"{mid}.so"), ("original_needed", original_name(mid, version))):
            arc = f"binaries/{PLATFORM_DIR[version]}/{name}"
            if arc not in info["files"]:
                continue
            so = Path(tmp) / name
            so.write_bytes(zf.read(arc))
            dyn = _run([readelf, "-d", str(so)])
            info[key] = [line.split("[", 1)[1].rstrip("]") for line in dyn.splitlines()
                         if "(NEEDED)" in line]
        return info
