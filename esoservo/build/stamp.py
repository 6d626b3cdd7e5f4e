"""Whether a built FMU of ours is up to date: the one place that decides to build or to keep one,
for `esoservo build`, `esoservo reproduce` and the builds on first use (esoservo.runs.workspace,
esoservo.runs.native_counterparts).

Each build done here leaves a stamp beside its FMU, <fmu>.stamp (JSON): the digest of what the
FMU is built from and the sha256 of the FMU file it describes. The digest (sources_digest) covers

  * the model's Python sources (every package its Python build carries: esoservo.registry's
    Model.packages; their VARIABLES also make the native builds' generated headers),
  * the model's C sources (registry c_sources) and the one C FMI layer (fmi_layer/c),
  * the builders' own code (esoservo/build/*.py but this file, esoservo/registry.py, the
    compile recipe esoservo/base/cc.py),
  * what else the build takes from the machine: the kind and FMI version, the Python that runs
    the build (a Python build embeds its facts), pythonfmu's version, the C compiler, and for the
    native builds the platforms whose binaries the FMU carries, with their compilers (the stamp
    lists the platforms: a later use checks the FMU for those, so `esoservo build`'s three
    platforms stay current for a run that needs only this machine's).

An FMU is current when its stamp's digest is today's and the stamp's sha256 is the file's (a file
replaced by anything else, e.g. a test's build with other defaults, has no valid stamp). A file
write of ours is atomic (esoservo.base.files): the FMU first, then its stamp; a build killed
between them leaves an FMU without a valid stamp, which the next build replaces.
"""
from __future__ import annotations

import hashlib
import json
import sys
from functools import lru_cache
from pathlib import Path

from esoservo import registry
from esoservo.base import paths

KINDS = ("python", "native")   # the Python builds (pythonfmu / pythonfmu3) and the C ones
SUFFIX = ".stamp"
_BUILDERS = Path(__file__).parent     # esoservo/build/: every builder's code


def stamp_path(fmu) -> Path:
    """<folder>/X.fmu -> <folder>/X.fmu.stamp."""
    fmu = Path(fmu)
    return fmu.with_name(fmu.name + SUFFIX)


def fmu_path(model: str, fmi_version: int, kind: str, dest_dir=None) -> Path:
    """Where a build of `kind` goes: dest_dir (default ./fmus)/X.fmu, the native ones in
    dest_dir/native/ as `esoservo build` writes them (dest_dir: the Python builds' folder)."""
    folder = paths.fmu_dir(dest_dir)
    return (folder / "native" if _kind(kind) == "native" else folder) / \
        registry.fmu_file_name(model, fmi_version)


def _kind(kind: str) -> str:
    if kind not in KINDS:
        raise ValueError(f"build kind {kind!r} is not one of {list(KINDS)}")
    return kind


def _files(model: str) -> list[Path]:
    """Every file the builds of `model` read: see the module's docstring."""
    spec = registry.model(model)
    files = [p for package in spec.packages for p in paths.package_folder(package).rglob("*.py")]
    files += [registry.c_source(entry) for entry in spec.c_sources]
    files += [p for p in paths.FMI_LAYER_C.rglob("*") if p.is_file()]
    # the builders, not this file: it decides, it writes nothing into an FMU
    files += [p for p in _BUILDERS.glob("*.py") if p.name != Path(__file__).name]
    files += [Path(registry.__file__), paths.package_folder("base") / "cc.py"]
    return sorted({p.resolve() for p in files if "__pycache__" not in p.parts})


def _platform_names(kind: str, platforms) -> tuple:
    """The native builds' platform names (default: this machine's), sorted; () for Python builds."""
    if kind != "native":
        return ()
    from esoservo.base import cc
    return tuple(sorted(cc.platform(p).name if isinstance(p, str) else p.name
                        for p in (platforms or [cc.host_platform()])))


@lru_cache(maxsize=None)   # one look per process: a tool's version costs tens of ms
def _machine(kind: str, fmi_version: int, platforms: tuple = ()) -> dict:
    """What a build takes from this machine besides our files."""
    from esoservo.base import cc
    try:
        compiler = cc.compiler()
    except cc.CompilerError:
        compiler = None    # the build itself says so
    facts = {"kind": kind, "fmi_version": fmi_version, "python": sys.version,
             "executable": sys.executable, "prefix": sys.prefix, "compiler": compiler}
    if kind == "python":
        from importlib.metadata import PackageNotFoundError, version
        tool = {2: "pythonfmu", 3: "pythonfmu3"}[fmi_version]
        try:
            facts[tool] = version(tool)
        except PackageNotFoundError:
            facts[tool] = None
    else:   # each platform's compiler (None: not installed now, so a build would lack it)
        facts["platforms"] = {name: cc.platform(name).compiler() for name in platforms}
    return facts


def _digest(model: str, fmi_version: int, kind: str, contents: tuple, platforms: tuple) -> str:
    digest = hashlib.sha256(json.dumps(_machine(kind, fmi_version, platforms), sort_keys=True).encode())
    for name, data in contents:
        digest.update(f"{name}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()


def sources_digest(model: str, fmi_version: int, kind: str, platforms=None) -> str:
    """The sha256 of everything a build of `kind` of `model` for `fmi_version` is made from
    (platforms: of a native build, cc.Platform entries or names; default this machine's)."""
    top = paths.package_folder("base").parent.parent
    contents = tuple((p.relative_to(top).as_posix() if p.is_relative_to(top) else str(p),
                      p.read_bytes()) for p in _files(model))
    return _digest(model, registry.check_fmi_version(fmi_version), _kind(kind), contents,
                   _platform_names(kind, platforms))


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def read_stamp(fmu) -> dict | None:
    """The stamp of `fmu` when it describes this very file ({"sources": digest, ...}), else None
    (no stamp, an unreadable one, or one of another file)."""
    fmu = Path(fmu)
    try:
        stamp = json.loads(stamp_path(fmu).read_text(encoding="utf-8"))
        return stamp if stamp.get("fmu_sha256") == _sha256(fmu) else None
    except (OSError, ValueError, AttributeError):
        return None


def _ours(fmu: Path) -> tuple[str, int]:
    ours = registry.our_fmu_name(Path(fmu).name)
    if ours is None:
        raise ValueError(f"{fmu} is not named as one of our FMUs ({', '.join(registry.MODELS)})")
    return ours


def state(fmu, kind: str, platforms=None) -> str:
    """"current", "stale" (stamped by us, from other sources), "unstamped" (a file no valid
    stamp describes) or "missing", of our FMU file `fmu` (a build of `kind`); a native FMU is
    checked for `platforms` (default: those its stamp lists)."""
    return _state_and_stamp(fmu, kind, platforms)[0]


def _state_and_stamp(fmu, kind: str, platforms=None) -> tuple[str, dict | None]:
    """state() and the valid stamp it read (None: none), so a caller reads the file once."""
    fmu = Path(fmu)
    model, version = _ours(fmu)
    if not fmu.is_file():
        return "missing", None
    stamp = read_stamp(fmu)
    if stamp is None:
        return "unstamped", None
    if platforms is None:
        platforms = _stamped_platforms(stamp, kind)
    current = stamp.get("sources") == sources_digest(model, version, kind, platforms)
    return ("current" if current else "stale"), stamp


def _stamped_platforms(stamp: dict | None, kind: str):
    """The platforms a (valid) stamp lists that cc knows, None for none (this machine's)."""
    from esoservo.base import cc
    names = (stamp or {}).get("platforms") if kind == "native" else None
    known = [n for n in names or () if isinstance(n, str) and n in cc.PLATFORMS]
    return known or None


def _compile(fmu: Path, kind: str, platforms) -> Path:
    """Our FMU file `fmu` (its name says the model and FMI version) made by its builder."""
    model, version = _ours(fmu)
    if kind == "python":
        from esoservo.build.python import build_python_fmu
        return build_python_fmu(model, version, fmu.parent)
    from esoservo.build.native import build_native_fmu
    from esoservo.base import cc
    return build_native_fmu(model, version, fmu.parent, [cc.platform(n) for n in platforms])


def _build(fmu: Path, kind: str, platforms=None) -> Path:
    """Build our FMU file `fmu` (native: for `platforms`, default this machine's), then stamp it."""
    from esoservo.base.files import atomic_write
    model, version = _ours(fmu)
    names = _platform_names(_kind(kind), platforms)
    digest = sources_digest(model, version, kind, names)   # before: sources edited meanwhile -> stale
    built = _compile(Path(fmu), kind, names)
    stamp = {"model": model, "fmi_version": version, "kind": kind, "sources": digest,
             "fmu_sha256": _sha256(built)}
    if names:
        stamp["platforms"] = list(names)
    atomic_write(stamp_path(built), (json.dumps(stamp, indent=2) + "\n").encode())
    return built


def build(fmu, kind: str, force: bool = False, platforms=None) -> tuple[Path, bool]:
    """(our FMU file `fmu`, whether it was built): built unless it is current (see state) for
    `platforms` (native: cc.Platform entries or names; default this machine's), or force."""
    fmu = Path(fmu)
    platforms = _platform_names(_kind(kind), platforms)
    if not force and state(fmu, kind, platforms) == "current":
        return fmu, False
    return _build(fmu, kind, platforms), True


def build_all(dest_dir=None, versions=(2, 3), kinds=KINDS, force: bool = False,
              report=None, platforms=None, say=None) -> list[tuple[Path, bool]]:
    """build() of every model of ours into dest_dir (default ./fmus; the native builds into
    dest_dir/native), for each of `versions` it is made for and each kind (the Python builds
    first); report(fmu, built) after each one, if given. platforms: the native builds' (names of
    cc.PLATFORMS; default this machine's); those without a compiler are left out with a line to
    `say` naming the package (esoservo.build.native.buildable_platforms), NativeBuildError when
    none has one."""
    done = []
    for kind in kinds:
        found = None
        if kind == "native":
            from esoservo.build.native import buildable_platforms
            found = buildable_platforms(platforms, **({"say": say} if say else {}))
        for version in versions:
            for model, spec in registry.MODELS.items():
                if version in spec.fmi_versions:
                    done.append(build(fmu_path(model, version, kind, dest_dir), kind, force, found))
                    if report is not None:
                        report(*done[-1])
    return done


def _to_stderr(line: str) -> None:
    print(f"esoservo: {line}", file=sys.stderr, flush=True)


def on_use(fmu, kind: str, announce=_to_stderr) -> str | None:
    """Before a run uses our FMU file `fmu`: build it when it is missing, or stale (stamped by us
    from other sources), after announce(a line saying so; default: on stderr); a file without a
    valid stamp is somebody's own and is left alone. Returns why it was built ("missing" /
    "stale"), None when it was not."""
    why, stamp = _state_and_stamp(fmu, kind)
    if why not in ("missing", "stale"):
        return None
    if announce is not None:
        announce(f"building {fmu} (first use; `esoservo build` builds them all)" if why == "missing"
                 else f"rebuilding {fmu} (its sources changed since it was built)")
    platforms = None
    if why == "stale":   # rebuilt for the platforms it had that can still be built here
        from esoservo.base import cc
        had = _stamped_platforms(stamp, kind)
        platforms = cc.available([cc.platform(n) for n in had])[0] if had else None
    _build(Path(fmu), kind, platforms or None)
    return why


def report_line(fmu: Path, built: bool) -> str:
    """What `esoservo build` and `reproduce` print for one FMU."""
    return f"built {fmu}" if built else f"up to date {fmu} (its sources are unchanged)"
