"""One C FMI layer for every compiled build (issue 14 item 1): the C sources compiled into each
built FMU, the native builds' and the Python builds' forwarding wrapper, come from one folder
(esoservo/fmi_layer/c, fmi_layer.native.layer_files) plus the model's own files
(esoservo.registry) and generated headers; no C file outside that folder applies FMI rules.

What is compiled is read from the compiler itself (`-MM`: every file a unit includes), not
from our lists, so a header found elsewhere on an include path would show."""
from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from esoservo import registry
from esoservo.build import native as build_native
from esoservo.build import ctables
from esoservo.build import wrapper as native
from esoservo.build.wrapper import LAYER_DIR, layer_files
from conftest import native_fmu
from layout import REPO, source_files

GENERATED = {"fmi_rules.h", "saved_layout.h", "model_values.h", "servo_parameters.h", "controller_laws.h",
             "controller_dispatch.h"}   # made per build from Python tables
# what only the FMI layer may hold: the generated rule tables and the rule lines' words
RULE_MARKS = ("FMI_RULE_FMT_", "fmi_rule_calls", "fmi_rule_set_rules", "is not allowed in state", "FMI_RULE_CALL_")

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")


def _included(units, folder: Path, include=()) -> set[Path]:
    """Every file the compiler reads for `units` (compiled in `folder`), resolved."""
    flags = [f"-I{i}" for i in include]
    out = subprocess.run(["gcc", "-MM", "-I.", *flags, *map(str, units)], cwd=folder, capture_output=True,
                         text=True, check=True).stdout
    # make syntax: lines continued by a backslash, spaces in names escaped as "\ " (a checkout
    # under "/tmp/ci tëst"), "$$" for "$"
    words = re.split(r"(?<!\\)\s+", out.replace("\\\n", " ").strip())
    words = [w.replace("\\ ", " ").replace("\\#", "#").replace("$$", "$") for w in words]
    return {(folder / w).resolve() for w in words if w and not w.endswith(":")}


@needs_gcc
@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("model", sorted(registry.MODELS))
def test_native_builds_compile_the_layer_and_their_model_only(model, version, tmp_path):
    files = build_native.native_sources(model, version)
    own = {Path(f).name: registry.c_source(f) for f in registry.MODELS[model].c_sources}
    layer = set(layer_files(version, "physics"))
    for name, text in files.items():
        if name in layer:
            assert text == (LAYER_DIR / name).read_text(), name
        elif name in own:
            assert text == own[name].read_text(), name
        else:
            assert name in GENERATED, f"{name}: neither the layer's, nor {model}'s, nor generated"
    from esoservo.build.headers import generated_headers
    generated = {n: t for n, t in files.items() if n not in layer and n not in own}
    assert generated == generated_headers(version, "physics", model=model,
                                          token=build_native.token_of(files))
    assert layer <= set(files)
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    units = build_native.c_files(files)
    assert {u for u in units if u in layer} == {f for f in layer if f.endswith(".c")}
    assert _included(units, tmp_path) <= {(tmp_path / n).resolve() for n in files}
    # the FMU ships what it was compiled from, and names it (the session's build of these files)
    fmu = native_fmu(model, version, tmp_path / "fmus")
    with zipfile.ZipFile(fmu) as z:
        shipped = {n[len("sources/"):] for n in z.namelist() if n.startswith("sources/")}
    assert shipped - {"buildDescription.xml"} == set(files)


@needs_gcc
@pytest.mark.parametrize("version", (2, 3))
def test_the_python_builds_wrapper_compiles_the_layer_only(version, fmus, fmus3, tmp_path, monkeypatch):
    fmu = (fmus if version == 2 else fmus3)["ESOController"]
    from esoservo.base import cc
    commands = []
    monkeypatch.setattr(cc, "_run", lambda cmd, cwd=None: commands.append(cmd))
    with zipfile.ZipFile(fmu) as z:
        description = z.read("modelDescription.xml")
    out = tmp_path / "ESOController.so"
    native.compile_wrapper(out, native.python_facts(), "ESOController", ["gcc"], description)
    (cmd,) = commands
    units = [Path(w) for w in cmd if w.endswith(".c")]
    includes = {Path(w[2:]) for w in cmd if w.startswith("-I")}
    assert set(units) == {LAYER_DIR / f for f in layer_files(version, "python") if f.endswith(".c")}
    assert includes == {LAYER_DIR, tmp_path}          # the layer and its generated headers
    read = _included(units, tmp_path, [LAYER_DIR])
    assert read <= {(LAYER_DIR / f).resolve() for f in layer_files(version, "python")} | \
        {(tmp_path / f).resolve() for f in native.LAYER_GENERATED}, sorted(map(str, read))
    # the headers beside it are the one generator's, for this backend and this description
    from esoservo.build.headers import generated_headers
    made = generated_headers(version, "python", description=description)
    assert {p.name: p.read_text() for p in tmp_path.glob("*.h")} == made and "fmi_rules.h" in made
    assert (tmp_path / "saved_layout.h").read_text() == ctables.saved_layout_header()   # no model given


def test_the_layer_folder_holds_the_layer_only():
    listed = {f for v in (2, 3) for b in native.LAYER_BACKEND for f in layer_files(v, b)}
    assert {p.name for p in LAYER_DIR.iterdir() if p.suffix in (".c", ".h")} == listed


def test_no_fmi_rules_in_c_outside_the_layer():
    """The rules reach C once, through fmi_rules.h into fmi_layer/c; the models, the tests'
    C hosts and the master's loop hold none of them."""
    outside = [p for p in source_files((".c", ".h")) + sorted((REPO / "tests" / "c").glob("*.c"))
               if LAYER_DIR not in p.parents]
    assert outside, "no C sources found outside the layer: the scan looks in the wrong place"
    for path in outside:
        text = path.read_text()
        found = [m for m in RULE_MARKS if m in text] + re.findall(r'#include "fmi_rules\.h"', text)
        assert not found, f"{path.relative_to(REPO)}: {found}"


@needs_gcc
def test_every_build_compiles_with_CC(fmus, tmp_path, monkeypatch):
    """$CC reaches the Python builds' wrapper through the one driver (cosim.cc), as it reaches
    the native builds and the master's loop: a recording compiler sees both compiles."""
    from esoservo.build.python import make_native_loadable
    log = tmp_path / "cc.log"
    recorder = tmp_path / "recording-cc"
    recorder.write_text(f'#!/bin/sh\necho "$@" >> "{log}"\nexec gcc "$@"\n')
    recorder.chmod(0o755)
    monkeypatch.setenv("CC", str(recorder))
    fmu = tmp_path / "ESOController.fmu"
    shutil.copy(fmus["ESOController"], fmu)
    make_native_loadable(fmu)
    assert "python_backend.c" in log.read_text()
    build_native.build_native_fmu("Trajectory", 2, tmp_path / "native")
    assert "physics_backend.c" in log.read_text()


@needs_gcc
def test_a_compiler_without_lto_builds_the_same_fmus(tmp_path, monkeypatch):
    """The native binaries are linked with -flto where the compiler can (esoservo.base.cc's
    FMU_BINARY_FLAGS); a compiler that refuses it builds them without, with the same results."""
    import numpy as np
    from fmpy import simulate_fmu
    log = tmp_path / "cc.log"
    refusing = tmp_path / "no-lto-cc"
    refusing.write_text('#!/bin/sh\n'
                        f'echo "$@" >> "{log}"\n'
                        'for a in "$@"; do [ "$a" = "-flto" ] && { echo "no-lto-cc: -flto unsupported" >&2; exit 1; }; done\n'
                        'exec gcc "$@"\n')
    refusing.chmod(0o755)
    with_lto = native_fmu("DCMotor", 2, tmp_path / "lto")   # the session's build, with -flto
    monkeypatch.setenv("CC", str(refusing))
    without = build_native.build_native_fmu("DCMotor", 2, tmp_path / "no-lto")
    compiles = log.read_text().splitlines()
    assert any("-flto" in line for line in compiles)                      # tried first,
    assert any("physics_backend.c" in line and "-flto" not in line for line in compiles)   # then without
    runs = [simulate_fmu(str(f), stop_time=0.5, output_interval=2e-4, start_values={"u": 1.0, "f_amp": 1.0,
                         "f_omega": 1.0}, output=["theta", "omega", "tau_friction"]) for f in (with_lto, without)]
    for name in ("theta", "omega", "tau_friction"):
        assert np.array_equal(runs[0][name], runs[1][name]), name
    assert np.ptp(runs[0]["omega"]) > 0.1                                   # it moved


# ---- host lines in C come from rules.py (through fmi_rules.h), never hand-written -------------
_HOST_TEXT = re.compile(r"[A-Za-z]{2,}(?:[ ,;:().'-]+[A-Za-z]+){2,}")   # three words or more


def host_text_in_c(folder: Path) -> dict[str, list[str]]:
    """{file: [string literal of three words or more]} in the layer's C, comments and
    #include lines left out: text a host could be given that is not from the generated tables
    (rules.C_MESSAGES, saved_state.REASONS)."""
    found = {}
    for f in sorted(folder.glob("*.[ch]")):
        text = re.sub(r"/\*.*?\*/|//[^\n]*", "", f.read_text(), flags=re.S)
        text = "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#include"))
        hits = sorted({s for s in re.findall(r'"((?:[^"\\\n]|\\.)*)"', text) if _HOST_TEXT.search(s)})
        if hits:
            found[f.name] = hits
    return found


def test_no_host_line_of_the_c_layer_outside_the_generated_tables():
    assert host_text_in_c(LAYER_DIR) == {}, (
        "host-visible text written in C: put it in esoservo/fmi_layer/rules.py (C_MESSAGES) and use "
        "its FMI_RULE_FMT_ macro")


def test_the_host_line_check_finds_a_planted_line(tmp_path):
    """The check above can fail: a line written by hand in a copy of the core is found, and one
    in a comment is not."""
    for f in LAYER_DIR.glob("*.[ch]"):
        (tmp_path / f.name).write_text(f.read_text())
    core = tmp_path / "fmu_core.c"
    core.write_text(core.read_text() + '\n/* "a line in a comment only" */\n'
                    'static const char *planted = "%s: the step is refused by hand";\n')
    assert host_text_in_c(tmp_path) == {"fmu_core.c": ["%s: the step is refused by hand"]}


def test_the_generated_headers_carry_every_line():
    """Every line of rules.C_MESSAGES and saved_state.REASONS is in the generated headers, as
    its printf format."""
    from esoservo.fmi_layer import rules, saved_state
    from esoservo.plant_fmu import interface
    text = ctables.header(interface.VARIABLES, 3, interface.MODEL_NAME)
    layout = ctables.saved_layout_header(interface.VARIABLES, interface.SAVED, interface.MODEL_NAME, 3)
    for name in rules.C_MESSAGES:
        assert f"#define FMI_RULE_FMT_{name} " in text, name
    for name in saved_state.REASONS:
        assert f"#define SAVED_FMT_{name} " in layout, name
    assert '#define FMI_RULE_FMT_TOO_MANY_INTERNAL_STEPS "communication step %s s needs %.6g internal steps' in text
