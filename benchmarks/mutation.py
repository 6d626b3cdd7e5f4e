"""Mutation testing with the field's tools: mutmut for a Python module, universalmutator (its
`mutate` command) for a C file of the layer (esoservo/fmi_layer/c); each run against the tests of that
module, printing the score: killed / non-equivalent mutants, where the survivors listed in
EQUIVALENT are left out and mutmut's "no tests" mutants (in functions the chosen tests never
run) count as not killed; the other survivors are printed with the line they change.

    python benchmarks/mutation.py python esoservo/runs/metrics.py tests/test_boundaries_py.py
    python benchmarks/mutation.py c esoservo/fmi_layer/c/fmu_core.c tests/test_boundaries_c.py \
        --lines 296-345 -k "DCMotor-fmi2"
    python benchmarks/mutation.py --quick      # a handful of mutants of metrics.window_start
    python benchmarks/mutation.py --all        # every module of issue 27 (ALL_PYTHON, ALL_C): hours
    python benchmarks/mutation.py --all-python # the Python modules only (ALL_PYTHON)
    python benchmarks/mutation.py --all-c      # the C files only (ALL_C: a sample of each)

Every mode works on a copy of the checkout (its tracked and untracked, not ignored files) in
a temporary folder, and runs the tests there: mutmut rewrites the module in its copy, the C (and
--quick) mutants are written over the copy's file one at a time. The checkout's files are never
written, so a test run, a failure or a Ctrl-C cannot leave a mutant in them, and two runs may
share a checkout. Needs the `mutation` extra: pip install -e .[mutation] (without it every mode
says so in one line; --quick then exits 0, the others 2). Slow (minutes to hours): not part of
the default test set; --quick is (tests/test_benchmarks.py runs it; it exits 1 if one of its
mutants survives). How survivors are judged equivalent: mutation_equivalents.md; which ones are:
EQUIVALENT below."""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


class Unscorable(Exception):
    """A run that cannot give a score (its tests fail without a mutant, a tool is missing)."""


def copy_checkout(copy: Path) -> list[str]:
    """The checkout's tracked and untracked, not ignored files copied into `copy`; their names.
    Tests run from the copy import its esoservo (the current folder comes first on sys.path)."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=REPO, capture_output=True,
                           text=True, check=True).stdout.splitlines()
    for name in files:
        if (REPO / name).is_file():
            (copy / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, copy / name)
    # the packages pyproject.toml maps onto esoservo (esoservo.plant_fmu = plant_fmu/, ...): the
    # editable install resolves them to the checkout; a link inside the copy's esoservo/ makes
    # the copy's own folder the one imported (the import system looks there first)
    import tomllib
    mapped = tomllib.loads((copy / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    for package, folder in mapped.items():
        top, _, name = package.partition(".")
        if top == "esoservo" and name and not (copy / "esoservo" / name).exists():
            (copy / "esoservo" / name).symlink_to(Path("..") / folder, target_is_directory=True)
    return files


def python_score(module: str, tests: list[str], keep: Path | None = None) -> dict:
    """mutmut 3 on `module` in a copy of the checkout, against `tests`: its counts (mutmut
    export-cicd-stats), the survivors with their changed line, those of EQUIVALENT left out of
    the score. keep: the folder for the copy, kept for `mutmut show NAME` (else a temporary one)."""
    with tempfile.TemporaryDirectory(prefix="esoservo_mutmut_") as tmp:
        copy = Path(keep or tmp) / "checkout"
        if copy.exists():
            shutil.rmtree(copy)
        files = copy_checkout(copy)
        top = sorted({name.split("/")[0] for name in files if "/" in name})
        with open(copy / "pyproject.toml", "a") as f:
            f.write("\n[tool.mutmut]\n"
                    f"source_paths = [{json.dumps(module)}]\n"
                    f"also_copy = {json.dumps(top)}\n"
                    f"pytest_add_cli_args_test_selection = {json.dumps(tests)}\n"
                    'pytest_add_cli_args = ["-x", "-q", "-p", "no:cacheprovider"]\n')
        run = subprocess.run([str(BIN / "mutmut"), "run", "--max-children", "1"], cwd=copy,
                             capture_output=True, text=True)
        if run.returncode != 0:
            tail = (run.stdout + run.stderr).strip().splitlines() or ["no output"]
            raise Unscorable(f"mutmut run on {module} against {' '.join(tests)} failed: {tail[-1]}")
        subprocess.run([str(BIN / "mutmut"), "export-cicd-stats"], cwd=copy, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        stats = json.loads((copy / "mutants" / "mutmut-cicd-stats.json").read_text())
        listed = subprocess.run([str(BIN / "mutmut"), "results"], cwd=copy, capture_output=True, text=True,
                                check=True).stdout
        names = [row.split(":")[0].strip() for row in listed.splitlines() if row.strip().endswith(": survived")]
        changed = mutant_lines(copy / "mutants" / module, names)
    known = EQUIVALENT.get(module, {})
    equivalent = [n for n in names if n in known and known[n][0] == changed.get(n)]
    survivors = [f"{n}: {changed.get(n, '?')}" for n in names if n not in equivalent]
    stale = sorted(set(known) - set(equivalent))
    return {"module": module, "killed": stats["killed"] + stats.get("timeout", 0) + stats.get("segfault", 0),
            "survived": stats["survived"] + stats.get("suspicious", 0) - len(equivalent),
            "equivalent": len(equivalent), "no_tests": stats["no_tests"], "total": stats["total"],
            "survivors": survivors, "stale_equivalents": stale}


def mutant_lines(mutated: Path, names: list[str]) -> dict:
    """{mutant name: its changed line} from mutmut's rewritten module (each mutant is a copy of
    its function, `<function>__mutmut_<n>`, next to `<function>__mutmut_orig`)."""
    import ast
    import difflib
    functions = {}
    for node in ast.walk(ast.parse(mutated.read_text())):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and "__mutmut_" in node.name:
            name, node.name = node.name, "f"    # the names differ between a mutant and its original
            functions[name] = ast.unparse(node).splitlines()
    out = {}
    for name in names:
        function, _, number = name.rpartition("__mutmut_")
        mutant, original = functions.get(name.rpartition(".")[2]), functions.get(
            function.rpartition(".")[2] + "__mutmut_orig")
        if mutant and original:
            new = [b[1:].strip() for b in difflib.ndiff(original, mutant) if b.startswith("+ ")]
            out[name] = " / ".join(new) or "(a line removed)"
    return out


def _lines(spec: str | None):
    if not spec:
        return None
    first, _, last = spec.partition("-")
    return range(int(first), int(last or first) + 1)


def _code(suffix: str, text: str):
    """What a compiler sees of a source: Python's AST without docstrings, C as its tokens
    without comments. Two sources with the same code are equivalent mutants (trivial
    compiler equivalence); None: the mutant does not parse (it cannot be scored either)."""
    if suffix == ".py":
        import ast
        try:
            tree = ast.parse(text)
        except SyntaxError:
            return None
        for node in ast.walk(tree):
            body = getattr(node, "body", None)
            if (isinstance(body, list) and body and isinstance(body[0], ast.Expr)
                    and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str)):
                body[0] = ast.Pass()
        return ast.dump(tree)
    import re
    text = re.sub(r"/\*.*?\*/|//[^\n]*", " ", text, flags=re.S)
    # C's tokens (string and character literals whole): `DCMotor * ,` is `DCMotor *,`
    return " ".join(re.findall(r'"(?:\\.|[^"\\])*"|\'(?:\\.|[^\'\\])*\'|\w+|[^\w\s]', text))


def _c_model(source: str) -> str | None:
    """The model whose native build compiles `source` (a layer file: every model's; DCMotor's
    is taken), or None when no native build does (then no compile check)."""
    from esoservo import registry
    from esoservo.build.native import native_sources
    name = Path(source).name
    for model in registry.MODELS:
        if name in native_sources(model, 2):
            return model
    return None


def _stillborn(source: str, texts: list[str]) -> list[bool]:
    """For each text of `source`: True when it does not build (compiled alone, -O0, over the
    native build's sources of its model, FMI 2 and 3, it fails, or it no longer defines a global
    function the original defines: the FMU's link or load would fail). A mutant the compiler
    refuses is not one a test could kill (universalmutator's own compile check, done for the
    sample only)."""
    import shutil as _shutil
    from esoservo.base.cc import CFLAGS
    from esoservo.build.native import native_sources
    model, gcc, nm = _c_model(source), _shutil.which("gcc"), _shutil.which("nm")
    if model is None or gcc is None or nm is None:
        return [False] * len(texts)
    name = Path(source).name
    out = [False] * len(texts)

    def defined(folder: Path, text: str):
        (folder / name).write_text(text)
        if subprocess.run([gcc, "-c", *CFLAGS, "-I.", name, "-o", "m.o"], cwd=folder,   # the build's flags
                          capture_output=True).returncode != 0:
            return None
        listed = subprocess.run([nm, "-g", "--defined-only", "m.o"], cwd=folder, capture_output=True, text=True)
        return {row.split()[-1] for row in listed.stdout.splitlines() if row.strip()}

    with tempfile.TemporaryDirectory(prefix="esoservo_syntax_") as tmp:
        for version in (2, 3):
            folder = Path(tmp) / f"fmi{version}"
            folder.mkdir()
            files = native_sources(model, version)
            for file, text in files.items():
                (folder / file).write_text(text)
            ours = defined(folder, files[name]) or set()
            for i, text in enumerate(texts):
                if not out[i]:
                    symbols = defined(folder, text)
                    out[i] = symbols is None or not ours <= symbols
    return out


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval (95 %) of a proportion k / n measured on a sample of n."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    centre, half = p + z * z / (2 * n), z * ((p * (1 - p) + z * z / (4 * n)) / n) ** 0.5
    return (centre - half) / (1 + z * z / n), (centre + half) / (1 + z * z / n)


def c_score(source: str, tests: list[str], lines: str | None = None, limit: int | None = None,
            pytest_args: list[str] = ()) -> dict:
    """universalmutator's mutants of `source` (only those changing a line in `lines`; at most
    `limit` of them, evenly spaced over the file: an unbiased sample), each written over the file
    in a copy of the checkout, the tests run there, the file restored. A mutant that does not
    compile is left out (stillborn), one of EQUIVALENT_C (by the line and its mutated text) too."""
    import time
    began = time.monotonic()
    wanted = _lines(lines)
    killed, survived, survivors, equivalent, kinds = 0, 0, [], 0, {}
    with tempfile.TemporaryDirectory(prefix="esoservo_mutate_") as tmp:
        copy, made = Path(tmp) / "checkout", Path(tmp) / "mutants"
        made.mkdir()
        copy_checkout(copy)
        path = copy / source
        original = path.read_bytes()
        ours = _code(path.suffix, original.decode())
        subprocess.run([str(BIN / "mutate"), str(path), "--noCheck", "--mutantDir", str(made)], cwd=made,
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        base = original.decode().splitlines()
        mutants, same_code = [], 0
        for mutant in sorted(made.glob(f"{path.stem}.mutant.*{path.suffix}"),
                             key=lambda p: int(p.name.split(".")[-2])):
            text = mutant.read_text().splitlines()
            changed = [i + 1 for i, (a, b) in enumerate(zip(base, text)) if a != b]
            if len(text) == len(base) and changed and (wanted is None or changed[0] in wanted):
                code = _code(path.suffix, mutant.read_text())
                if code == ours:
                    same_code += 1     # a comment or docstring changed: nothing to kill
                elif code is not None:
                    mutants.append((mutant, changed[0]))
        population = len(mutants)
        if limit and len(mutants) > limit:   # evenly spaced over the lines: an unbiased sample
            mutants = [mutants[round(i * (len(mutants) - 1) / (limit - 1))] for i in range(limit)] \
                if limit > 1 else mutants[:1]
        sample = len(mutants)
        stillborn = 0
        if path.suffix == ".c":
            dead = _stillborn(source, [m.read_text() for m, _ in mutants])
            stillborn = sum(dead)
            mutants = [m for m, d in zip(mutants, dead) if not d]
        known = {}   # (line, its tokens): kind
        for key, kind in EQUIVALENT_C.get(source, {}).items():
            at, _, text = key.partition(": ")
            known[int(at), _code(".c", text)] = kind
        kept = []
        for mutant, line in mutants:
            changed = (line, _code(".c", mutant.read_text().splitlines()[line - 1]))
            if changed in known:
                equivalent += 1
                kinds[known[changed]] = kinds.get(known[changed], 0) + 1
            else:
                kept.append((mutant, line))
        command = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests, *pytest_args]
        clean = subprocess.run(command, cwd=copy, capture_output=True, text=True)
        if clean.returncode != 0:   # else every mutant would count as killed
            raise Unscorable(f"the tests {' '.join(tests + list(pytest_args))} fail on the unmutated "
                             f"copy: {(clean.stdout.strip().splitlines() or ['no output'])[-1]}")
        for mutant, line in kept:
            path.write_bytes(mutant.read_bytes())
            r = subprocess.run(command, cwd=copy, capture_output=True, text=True)
            path.write_bytes(original)
            if r.returncode == 0:
                survived += 1
                survivors.append(f"{source}:{line}: {mutant.read_text().splitlines()[line - 1].strip()}")
            else:
                killed += 1
    return {"module": source, "killed": killed, "survived": survived, "survivors": survivors,
            "total": population, "sample": sample, "stillborn": stillborn, "equivalent": equivalent,
            "equivalent_kinds": kinds, "same_code": same_code, "seconds": round(time.monotonic() - began)}


def scored(score: dict) -> int:
    """The non-equivalent mutants: killed, survived, and those in code the tests never run
    (mutmut's "no tests": not killed by them either)."""
    return score["killed"] + score["survived"] + score.get("no_tests", 0)


def line(score: dict) -> str:
    n = scored(score)
    ratio = score["killed"] / n if n else float("nan")
    text = f"{score['module']}: killed / non-equivalent mutants = {score['killed']} / {n} = {ratio:.3f}"
    if score.get("sample") is not None and score["sample"] < score["total"]:   # a sample (c_score)
        low, high = wilson(score["killed"], n)
        text += (f" (sample {score['sample']} of {score['total']} mutants; 95 % interval "
                 f"{low:.3f}-{high:.3f})")
    if score.get("no_tests"):
        text += f" ({score['no_tests']} of them in code the tests do not run)"
    if score.get("stillborn"):
        text += f"; {score['stillborn']} not compiling left out"
    if score.get("equivalent"):
        text += f"; {score['equivalent']} equivalent left out"
        if score.get("equivalent_kinds"):
            text += " (" + ", ".join(f"{k} {v}" for k, v in sorted(score["equivalent_kinds"].items())) + ")"
    if score.get("seconds") is not None:
        text += f"; {score['seconds']} s"
    return text


# --all: every module issue 27 names, each against the default tests that cover it (those that
# call it in-process: mutmut sees which tests reach which function), without the slow ones a
# survivor would run in full (minutes per mutant); hours on 2 cores
TARGET = 0.90   # the bar: killed / non-equivalent of each module
_SCREENING = "tests/test_tune_screening.py::test_the_screening_predicts_what_the_python_control_path_predicts"
ALL_PYTHON = {
    "esoservo/runs/metrics.py": ["tests/test_boundaries_py.py", "tests/test_metrics_windows.py",
                                 "tests/test_metrics_stream.py", "tests/test_mutants_metrics.py"],
    "esoservo/study/factors.py": ["tests/test_boundaries_py.py", "tests/test_mutants_study.py"],
    "esoservo/study/sensitivity.py": ["tests/test_boundaries_py.py", "tests/test_mutants_study.py"],
    # the study files' tests build our FMUs per module (7 s per mutant and module): the fast file only
    "esoservo/study/loader.py": ["tests/test_mutants_loader.py"],
    "esoservo/tune/rules.py": ["tests/test_mutants_tune.py", f"{_SCREENING}[0.2 ms]"],
    "esoservo/tune/laws/pid.py": ["tests/test_boundaries_py.py", "tests/test_mutants_tune.py"],
    # tune's linear analysis: not test_tune_linear's run of our FMUs (it builds them, 16 s a mutant)
    "esoservo/tune/linear.py": [f"tests/test_tune_linear.py::{t}" for t in (
        "test_closed_loop_poles_match_the_controllers_own_code",
        "test_margins_agree_with_root_finding_on_the_probed_loop_to_1_percent", "test_the_papers_ofceso_loop_figures",
        "test_noise_gain_is_the_rms_of_u_under_white_noise", "test_linear_response_matches_the_plain_python_loop")] + [
        "tests/test_tune_screening.py",
        "tests/test_tune_refine.py::test_the_batched_linear_runs_are_python_controls_forced_response",
        "tests/test_tune_circuit.py::test_the_plant_with_the_circuit_is_the_motors_transfer_function",
        "tests/test_tune_circuit.py::test_the_plant_tends_to_the_rigid_one_as_the_inductance_vanishes",
        "tests/test_mutants_linear.py"],
    "esoservo/tune/laws/ofceso.py": ["tests/test_mutants_laws.py"],
    "esoservo/tune/laws/ladrc.py": ["tests/test_mutants_laws.py"],
    "esoservo/tune/laws/dofc.py": ["tests/test_mutants_laws.py"],
    "esoservo/tune/laws/__init__.py": ["tests/test_mutants_laws.py"],
    # the property and hostile-input tests build our FMUs per module and run hypothesis: the fast file
    "esoservo/cosim/scenario.py": ["tests/test_mutants_scenario.py"],
}
# the C files, each against the default tests that reach it, fastest (and most killing) first,
# the sanitized boundary probe of one model and FMI version (the layer's code is one for all);
# a sample of `limit` mutants evenly spaced over the file (a full run is a day: each mutant
# rebuilds the native FMUs)
_LAYER_TESTS = ["tests/test_mutants_c.py", "tests/test_boundaries_c.py", "tests/test_native_errors.py",
                "tests/test_model_exchange.py"]
_LAYER_K = "not test_boundaries_c or DCMotor-fmi2"
ALL_C = {
    "esoservo/fmi_layer/c/fmu_core.c": {"tests": _LAYER_TESTS, "k": _LAYER_K, "limit": 80},
    "esoservo/fmi_layer/c/fmu_states.c": {"tests": _LAYER_TESTS, "k": _LAYER_K, "limit": 60},
    "esoservo/fmi_layer/c/physics_backend.c": {"tests": _LAYER_TESTS, "k": _LAYER_K, "limit": 60},
}
# the models' C: the physics probed against the Python physics bit for bit (test_native_physics,
# test_armature's C cases), the model's checks (test_native_errors, test_mutants_c). Their
# packages are mapped onto esoservo: copy_checkout links the copy's folders in (before that a
# mutant written in the copy was never compiled: a run scored 0 / 30)
ALL_C["plant_fmu/c/dcmotor.c"] = {"tests": ["tests/test_native_physics.py", "tests/test_armature.py",
                                            "tests/test_native_errors.py", "tests/test_mutants_c.py",
                                            "tests/test_boundaries_c.py"],   # UBSan: the generator's bounds
                                  "k": _LAYER_K, "limit": 60}
_MODEL_TESTS = ["tests/test_native_physics.py", "tests/test_native_errors.py", "tests/test_mutants_c.py",
                "tests/test_boundaries_c.py"]
ALL_C["controller_fmu/c/esocontroller.c"] = {"tests": _MODEL_TESTS, "k": "not test_boundaries_c or ESOController-fmi2",
                                             "limit": 60}
ALL_C["trajectory_fmu/c/trajectory.c"] = {"tests": _MODEL_TESTS, "k": "not test_boundaries_c or Trajectory-fmi2",
                                          "limit": 60}
# the models' FMI glue (*_model.c: the parameter checks, the step, Model Exchange's derivatives and
# events): the FMUs' messages against the Python interface's (test_native_errors), the ME runs, and
# the model's sanitized boundary probe (its buffers under ASan)
_GLUE_TESTS = ["tests/test_native_physics.py", "tests/test_native_errors.py", "tests/test_mutants_c.py",
               "tests/test_model_exchange.py", "tests/test_boundaries_c.py"]
for _model, _name, _limit in (("plant_fmu/c/dcmotor_model.c", "DCMotor", 60),
                              ("controller_fmu/c/esocontroller_model.c", "ESOController", 60),
                              ("trajectory_fmu/c/trajectory_model.c", "Trajectory", 40)):   # the README's samples
    ALL_C[_model] = {"tests": _GLUE_TESTS, "k": f"not test_boundaries_c or {_name}-fmi2", "limit": _limit}
# the control laws: each probed against its Python law bit for bit (test_native_physics' LAW_CASES);
# the README's samples
for _law, _limit in (("ofceso", 60), ("ladrc", 30), ("dofc", 30), ("pid", 30)):
    ALL_C[f"controller_fmu/c/{_law}.c"] = {"tests": ["tests/test_native_physics.py", "tests/test_native_errors.py",
                                                     "tests/test_mutants_c.py"], "k": None, "limit": _limit}
# Why a survivor is equivalent (no input tells it from the original), kind by kind; the method:
# benchmarks/mutation_equivalents.md
EQUIVALENT_KINDS = {
    "case": "float() reads 'nan' and 'inf' in any case: float('NAN') is float('nan')",
    "default": "the argument dropped or set to None is the function's default (numpy's "
               "searchsorted side='left', astype(None) is float64, SALib's calc_second_order=True)",
    "floats": "dtype=float dropped where the array is built from Python floats (and NaN) only: "
              "numpy infers float64 all the same",
    "allnan": "SALib gives NaN for every factor at once (a NaN in y, or y without variance): a "
              "stable sort of keys that are all NaN or all inf keeps the order either way",
    "empty": "the other branch gives the same empty value ('' dropped from a tuple: str('') is ''; "
             "an empty batch of loops: an empty matrix stack, no stable loop either way)",
    "falsy": "a flag started as None, not False: it is only read as a condition and through "
             "`or` (None or x is x)",
    "guarded": "the guarded case cannot happen where the function may be called (its "
               "documented precondition holds)",
    "slowpath": "fast=False takes predict_many's python-control path to the same predictions "
                "(tests/test_tune_screening.py checks the two agree): only slower",
    "samevalue": "the changed comparison differs only at equality, where both branches give the "
                 "same value (log(error / room) = 0 at error = room)",
    "batch": "how many gain sets go through one batched step (33 or 32): each set's values are "
             "its own, only the speed changes",
    "order": "a sort key's constant changed to another that sorts the same (1 or 2 for the "
             "group after the 0 group)",
    "dash": "a missing metric read as None, not NaN: neither is a finite number, both give '-'",
    "otherwise": "a name only compared with others ('float', 'list'): any other spelling takes the "
                 "same else branch",
    "dead": "a value overwritten before any read (or the study is refused before it is read)",
    "samecheck": "a default changed to another value the same check refuses with the same line, "
                 "then replaced by the same value (factor = None or []: 'needs at least one [[factor]] "
                 "table', then [])",
    "redundant": "a condition the next one covers: a factor that failed is not in the list of "
                 "factors, whether f is None or ''",
    "blank": "'' for None (or the reverse) where the value is only read as a condition: both are false",
    "nomatch": "a name closest_names matches to nothing ('', 'XXXX' against the statistics' names): "
               "no 'did you mean' either way",
    "twice": "the instance's interface applied a second time, by the loop of its other settings: "
             "the same check of the same value, the same result",
    "samesplit": "the text before the first dot, however many splits are asked (split('.'), "
                 "split('.', 2) for split('.', 1)), of a name",
    "promoted": "dtype=float dropped (or None, astype(None)) for an array that is float64 already "
                "(a python-control StateSpace's matrices) or that enters only arithmetic with "
                "complex numbers (the frequencies of exp(1j*w*Ts)): the same values",
    "square": "a square matrix's shape[1] read for its shape[0] (a state matrix, A^i)",
    "unread": "a value made and never read: extra keys of a dict read only at 'ABCD', a second "
              "right-hand side identical to the first of which only the first column is read, "
              "one more power A^(M+1) than the block uses",
    "axis": "axis=+1 for axis=-1 of a 2-D array, or np.diff's axis dropped (its default is the "
            "last axis): the same axis",
    "labels": "einsum's subscripts in upper case: labels are letters of either case, the same "
              "contraction",
    "infer": "reshape(n, -2) for reshape(n, -1): numpy infers the size of any negative entry",
    "converged": "one more bisection step: 60 halvings of a grid step of margins (at most 0.1 % "
                 "in frequency at tune's shortest Ts, 1e-6 s) reach adjacent doubles after about "
                 "42, where a step changes nothing",
    "tail": "the impulse-response sums (impulse_energy, noise_energies) stop earlier or later "
            "with the state at or below 1e-9 of its start (a check at other samples, a larger "
            "block or chunk per product, a norm over more states, a dead system's later terms): "
            "what it changes are squares about 1e-18 of the first ones, under a double's "
            "resolution of the sum",
    "blocksize": "how many samples one block takes (simulate_blocks' 33 for 32, its default for "
                 "the one given; simulate_many's inputs 2049 at a time for 2048): the same "
                 "recursion, to rounding (tests/test_tune_screening.py: blocks of 1, 7 and 32 "
                 "agree with python-control)",
    "period": "(p - 180) % 360 for (p + 180) % 360: arguments one period apart, the same angle",
    "optimize": "einsum's optimize flag changed (True, False, None: how it orders one "
                "contraction): the same products, to rounding",
    "dt": "python-control's dt=None (a time base not given) multiplied with a discrete system "
          "takes its dt: the same system",
}
# The survivors judged equivalent, by module: {mutmut name: (its changed line, a kind of
# EQUIVALENT_KINDS)}. A name whose mutant no longer changes that line (the function was edited)
# is not left out: it counts as a survivor until judged again.
EQUIVALENT: dict[str, dict[str, tuple[str, str]]] = {
    "esoservo/runs/metrics.py": {
        'esoservo.runs.metrics.x_window_start__mutmut_7': ('return int(np.searchsorted(time, start))', 'default'),
        'esoservo.runs.metrics.x_error_figures__mutmut_19': ("nan = float('NAN')", 'case'),
        'esoservo.runs.metrics.x_input_figures__mutmut_12': ("nan = float('NAN')", 'case'),
        'esoservo.runs.metrics.x_tracking_metrics__mutmut_10': ("nan = float('NAN')", 'case'),
        'esoservo.runs.metrics.x_result_metrics__mutmut_20': ("error = result[spec['error'][0]].astype(None)", 'default'),
        'esoservo.runs.metrics.x_unit_text__mutmut_5': ("return '' if unit in (None, 'XXXX', '1') else str(unit)", 'empty'),
        'esoservo.runs.metrics.x_markdown_table__mutmut_34': ('v = m.get(k, None)', 'dash'),
        'esoservo.runs.metrics.x_markdown_table__mutmut_36': ('v = m.get(k)', 'dash'),
        'esoservo.runs.metrics.x_markdown_table__mutmut_39': ("v = m.get(k, float('NAN'))", 'case'),
        'esoservo.runs.metrics.xǁ_ErrorStreamǁ__init____mutmut_4': ('self.nan = self.nan_after = None', 'falsy'),
        'esoservo.runs.metrics.xǁ_ErrorStreamǁfigures__mutmut_10': ("nan = float('NAN')", 'case'),
        'esoservo.runs.metrics.xǁ_InputStreamǁ__init____mutmut_5': ("self.u_min, self.u_max = (float('INF'), float('-inf'))", 'case'),
        'esoservo.runs.metrics.xǁ_InputStreamǁ__init____mutmut_8': ("self.u_min, self.u_max = (float('inf'), float('-INF'))", 'case'),
        'esoservo.runs.metrics.xǁ_InputStreamǁ__init____mutmut_9': ('self.nan = None', 'falsy'),
        'esoservo.runs.metrics.xǁ_InputStreamǁfigures__mutmut_4': ("nan = float('NAN')", 'case'),
        'esoservo.runs.metrics.xǁ_InputStreamǁfigures__mutmut_16': ("return {'u_min': nan if self.nan else self.u_min, 'u_max': nan if self.nan else self.u_max, 'mean_abs_du': self.sum_abs_du / self.n_du if self.n_du or True else nan, 'mean_abs_du_after': self.sum_abs_du_after / self.n_du_after if self.n_du_after else nan}", 'guarded'),
        'esoservo.runs.metrics.xǁMetricsSinkǁopen__mutmut_69': ("self.final_beta_hat = float('NAN')", 'case'),
        'esoservo.runs.metrics.xǁMetricsSinkǁmetrics__mutmut_54': ("out.update(_named(f['input'], names) if f['input'] is not None else dict.fromkeys(names.values(), float('NAN')))", 'case'),
    },
    "esoservo/study/sensitivity.py": {
        'esoservo.study.sensitivity.x_design_matrix__mutmut_13': ('return sobol.sample(problem, samples, seed=seed)', 'default'),
        'esoservo.study.sensitivity.x_indices__mutmut_7': ('y = np.asarray(y, dtype=None)', 'floats'),
        'esoservo.study.sensitivity.x_indices__mutmut_9': ('y = np.asarray(y)', 'floats'),
        'esoservo.study.sensitivity.x_indices__mutmut_20': ('r = sobol.analyze(problem, y, seed=np.random.default_rng(seed))', 'default'),
        'esoservo.study.sensitivity.x_indices__mutmut_67': ('r = morris.analyze(problem, np.asarray(x, dtype=None), y, num_levels=morris_levels, seed=seed)', 'floats'),
        'esoservo.study.sensitivity.x_indices__mutmut_69': ('r = morris.analyze(problem, np.asarray(x), y, num_levels=morris_levels, seed=seed)', 'floats'),
        'esoservo.study.sensitivity.x_indices__mutmut_98': ('return sorted(rows, key=lambda row: -row[key] if math.isfinite(row[key]) or True else math.inf)', 'allnan'),
        'esoservo.study.sensitivity.x_analyse__mutmut_33': ("y = np.array([metric_value(r, metric) if r is not None and r['status'] == 'ok' else math.nan for r in recs], dtype=None)", 'floats'),
        'esoservo.study.sensitivity.x_analyse__mutmut_35': ("y = np.array([metric_value(r, metric) if r is not None and r['status'] == 'ok' else math.nan for r in recs])", 'floats'),
        'esoservo.study.sensitivity.x_analyse__mutmut_83': ('x = np.array([[p.values[f.name] for f in rand] for p in mine], dtype=None)', 'floats'),
        'esoservo.study.sensitivity.x_analyse__mutmut_85': ('x = np.array([[p.values[f.name] for f in rand] for p in mine])', 'floats'),
    },
    # sample_times: DEFAULT_TS halved is never within 1e-9 of MIN_TS; binding_limit: floor >= 0
    # (a max of |z1|), so room 0 and floor >= room > 0 decide alike
    "esoservo/tune/rules.py": {
        # simulate_many reads stop_time only for a reference that is not samples yet
        'esoservo.tune.rules.x_predict_many__mutmut_79': ('batch = 33', 'batch'),
        'esoservo.tune.rules.x_predict_many__mutmut_130': ('_, y = linear.simulate_many(law, [gains_list[i] for i in part], nominal, Ts, r, None, load)', 'guarded'),
        'esoservo.tune.rules.x_rank__mutmut_3': ('return (2, c.score)', 'order'),
        'esoservo.tune.rules.x_sample_times__mutmut_3': ('while Ts > MIN_TS * (1 - 1e-09):', 'guarded'),
        'esoservo.tune.rules.x_predict_many__mutmut_1': ('def f(law: str, gains_list, motor: MotorFile, nominal: MotorParameters, Ts: float, reference=None, fast: bool=False, progress=None) -> list[Candidate]:', 'slowpath'),
        'esoservo.tune.rules.x_binding_limit__mutmut_63': ('A = linear.closed_loop_batch(law, gain_sets, nominal, Ts)[0] if gain_sets or True else []', 'empty'),
        'esoservo.tune.rules.x_binding_limit__mutmut_262': ('if floor >= room or room < 0:', 'guarded'),
        'esoservo.tune.rules.x_binding_limit__mutmut_272': ('needed = Ts * room / floor if room > 0 and floor >= 0 else Ts / 2.0', 'guarded'),
        'esoservo.tune.rules.x_binding_limit__mutmut_307': ('later = motor.settling_time + math.log(error / room) if error >= room else motor.settling_time', 'samevalue'),
    },
    "esoservo/tune/linear.py": {
        'esoservo.tune.linear.x__powers__mutmut_10': ('out[:, 0] = np.eye(A.shape[2])', 'square'),
        'esoservo.tune.linear.x__refine__mutmut_1': ('def f(f, lo, hi, steps=61):', 'converged'),
        'esoservo.tune.linear.x_analyze__mutmut_143': ("return Analysis(law=law, Ts=Ts, stable=stable, spectral_radius=radius, gain_margin=gm, gain_margin_db=20.0 * math.log10(gm) if math.isfinite(gm) or True else gm, phase_crossover=mg['phase_crossover'], gain_margin_low=mg['gain_margin_low'], phase_crossover_low=mg['phase_crossover_low'], phase_margin=mg['phase_margin'], crossover=mg['crossover'], bandwidth=bw, peak_sensitivity=float(S[i]), peak_sensitivity_freq=float(w[i]), noise_to_u_peak=nu_peak, noise_to_u_rms=u_rms, noise_to_du_rms=du_rms)", 'samevalue'),
        'esoservo.tune.linear.x_analyze__mutmut_74': ("bw = float(w[below[0]]) if len(below) and T[0] >= 1.0 / math.sqrt(2.0) else float('NAN')", 'case'),
        'esoservo.tune.linear.x_analyze__mutmut_81': ("nan = float('NAN')", 'case'),
        'esoservo.tune.linear.x_closed_loop__mutmut_22': ('n_k = Ak.shape[1]', 'square'),
        'esoservo.tune.linear.x_closed_loop_batch__mutmut_10': ('Ap, Bp, Cp = (np.asarray(x, dtype=None) for x in (P.A, P.B, P.C))', 'promoted'),
        'esoservo.tune.linear.x_closed_loop_batch__mutmut_12': ('Ap, Bp, Cp = (np.asarray(x) for x in (P.A, P.B, P.C))', 'promoted'),
        'esoservo.tune.linear.x_closed_loop_batch__mutmut_16': ("out = {m: [] for m in 'XXABCDXX'}", 'unread'),
        'esoservo.tune.linear.x_closed_loop_batch__mutmut_29': ('n_k = Ak.shape[1]', 'square'),
        'esoservo.tune.linear.x_difference__mutmut_6': ('return ct.ss([[0.0]], [[1.0]], [[-1.0]], [[1.0]], None) * sys', 'dt'),
        'esoservo.tune.linear.x_impulse_energy__mutmut_32': ('if k / 256 == 0 and np.linalg.norm(x) < 1e-09 * scale:', 'tail'),
        'esoservo.tune.linear.x_impulse_energy__mutmut_33': ('if k % 257 == 0 and np.linalg.norm(x) < 1e-09 * scale:', 'tail'),
        'esoservo.tune.linear.x_impulse_energy__mutmut_34': ('if k % 256 != 0 and np.linalg.norm(x) < 1e-09 * scale:', 'tail'),
        'esoservo.tune.linear.x_impulse_energy__mutmut_35': ('if k % 256 == 1 and np.linalg.norm(x) < 1e-09 * scale:', 'tail'),
        'esoservo.tune.linear.x_impulse_energy__mutmut_37': ('if k % 256 == 0 and np.linalg.norm(x) <= 1e-09 * scale:', 'tail'),
        'esoservo.tune.linear.x_impulse_energy__mutmut_4': ('A, B, C, D = (np.asarray(x, dtype=None) for x in (sys.A, sys.B, sys.C, sys.D))', 'promoted'),
        'esoservo.tune.linear.x_impulse_energy__mutmut_6': ('A, B, C, D = (np.asarray(x) for x in (sys.A, sys.B, sys.C, sys.D))', 'promoted'),
        'esoservo.tune.linear.x_margins__mutmut_115': ('p = (p - 180.0) % 360.0 - 180.0', 'period'),
        'esoservo.tune.linear.x_margins__mutmut_24': ("nan, inf = (float('NAN'), float('inf'))", 'case'),
        'esoservo.tune.linear.x_margins__mutmut_27': ("nan, inf = (float('nan'), float('INF'))", 'case'),
        'esoservo.tune.linear.x_noise_energies__mutmut_103': ('dh = np.diff(np.concatenate([previous[:, None], h], axis=1))', 'axis'),
        'esoservo.tune.linear.x_noise_energies__mutmut_135': ('norms = np.linalg.norm(states, axis=None)', 'tail'),
        'esoservo.tune.linear.x_noise_energies__mutmut_137': ('norms = np.linalg.norm(states)', 'tail'),
        'esoservo.tune.linear.x_noise_energies__mutmut_139': ('live = ~np.any(norms < tolerance * scale[:, None], axis=1)', 'tail'),
        'esoservo.tune.linear.x_noise_energies__mutmut_140': ('live |= ~np.any(norms < tolerance * scale[:, None], axis=1)', 'tail'),
        'esoservo.tune.linear.x_noise_energies__mutmut_146': ('live &= ~np.any(norms <= tolerance * scale[:, None], axis=1)', 'tail'),
        'esoservo.tune.linear.x_noise_energies__mutmut_18': ("P = np.einsum('BN,BINK->BIK', c, _powers(A, block))", 'labels'),
        'esoservo.tune.linear.x_noise_energies__mutmut_25': ('AM = np.linalg.matrix_power(A, block) if n_sys or True else A', 'empty'),
        'esoservo.tune.linear.x_noise_energies__mutmut_53': ('chunk = 65', 'tail'),
        'esoservo.tune.linear.x_noise_energies__mutmut_80': ("h = np.einsum('bin,bjn->bji', P, states).reshape(n_sys, -2)", 'infer'),
        'esoservo.tune.linear.x_plant__mutmut_39': ('return ct.c2d(ct.ss(A, Bm, [[1.0, 0.0, 0.0]], [[0.0, 0.0]]), Ts)', 'default'),
        'esoservo.tune.linear.x_plant__mutmut_73': ('return ct.c2d(ct.ss(A, Bm, [[1.0, 0.0]], [[0.0, 0.0]]), Ts)', 'default'),
        'esoservo.tune.linear.x_response__mutmut_11': ('w = np.atleast_1d(np.asarray(w))', 'promoted'),
        'esoservo.tune.linear.x_response__mutmut_18': ('n = A.shape[1]', 'square'),
        'esoservo.tune.linear.x_response__mutmut_3': ('A, B, C, D = (np.asarray(x, dtype=None) for x in (sys.A, sys.B, sys.C, sys.D))', 'promoted'),
        'esoservo.tune.linear.x_response__mutmut_32': ('x = np.linalg.solve(M, np.broadcast_to(B[:, :1].astype(None), (len(w), n, 1)))', 'promoted'),
        'esoservo.tune.linear.x_response__mutmut_33': ('x = np.linalg.solve(M, np.broadcast_to(B[:, :2].astype(complex), (len(w), n, 1)))', 'guarded'),
        'esoservo.tune.linear.x_response__mutmut_34': ('x = np.linalg.solve(M, np.broadcast_to(B[:, :1].astype(complex), (len(w), n, 2)))', 'unread'),
        'esoservo.tune.linear.x_response__mutmut_36': ('return (C[:2] @ x)[:, 0, 0] + D[0, 0]', 'guarded'),
        'esoservo.tune.linear.x_response__mutmut_5': ('A, B, C, D = (np.asarray(x) for x in (sys.A, sys.B, sys.C, sys.D))', 'promoted'),
        'esoservo.tune.linear.x_response__mutmut_9': ('w = np.atleast_1d(np.asarray(w, dtype=None))', 'promoted'),
        'esoservo.tune.linear.x_simulate_batch__mutmut_2': ('def f(law, gains_list, nominal, Ts, reference, stop_time: float, load: float=0.0, outputs=(0, 1, 2), batch: int=33, block: int=32, armature=None):', 'batch'),
        'esoservo.tune.linear.x_simulate_batch__mutmut_3': ('def f(law, gains_list, nominal, Ts, reference, stop_time: float, load: float=0.0, outputs=(0, 1, 2), batch: int=32, block: int=33, armature=None):', 'blocksize'),
        'esoservo.tune.linear.x_simulate_batch__mutmut_31': ('for first in range(0, len(gains_list)):', 'batch'),
        'esoservo.tune.linear.x_simulate_batch__mutmut_60': ('out[first:first + len(A)] = simulate_blocks(A, B, C, D, w, outputs)', 'blocksize'),
        'esoservo.tune.linear.x_simulate_blocks__mutmut_1': ('def f(A, B, C, D, w, outputs=(0, 1, 2), block: int=33) -> np.ndarray:', 'blocksize'),
        'esoservo.tune.linear.x_simulate_blocks__mutmut_106': ("Y = np.einsum('bkn,bnj->bkj', CA.reshape(n_sys, block * p, n), X, optimize=None)", 'optimize'),
        'esoservo.tune.linear.x_simulate_blocks__mutmut_110': ("Y = np.einsum('bkn,bnj->bkj', CA.reshape(n_sys, block * p, n), X)", 'optimize'),
        'esoservo.tune.linear.x_simulate_blocks__mutmut_112': ("Y = np.einsum('BKN,BNJ->BKJ', CA.reshape(n_sys, block * p, n), X, optimize=True)", 'labels'),
        'esoservo.tune.linear.x_simulate_blocks__mutmut_120': ("Y = np.einsum('bkn,bnj->bkj', CA.reshape(n_sys, block * p, n), X, optimize=False)", 'optimize'),
        'esoservo.tune.linear.x_simulate_blocks__mutmut_31': ('Apow = _powers(A, block + 2)', 'unread'),
        'esoservo.tune.linear.x_simulate_blocks__mutmut_47': ("G = np.einsum('BLNK,BKM->BNLM', Apow[:, block - 1::-1], B).reshape(n_sys, n, block * m)", 'labels'),
        'esoservo.tune.linear.x_simulate_blocks__mutmut_83': ("CA = np.einsum('BPN,BINK->BIPK', C, Apow[:, :block])", 'labels'),
        'esoservo.tune.linear.x_simulate_blocks__mutmut_92': ("H = np.einsum('BIPN,BNM->BIPM', CA, B)", 'labels'),
        'esoservo.tune.linear.x_simulate_many__mutmut_101': ("Bw = np.einsum('BIJ,KJ->KBI', B, w[start:start + block])", 'labels'),
        'esoservo.tune.linear.x_simulate_many__mutmut_111': ("Dw = np.einsum('BIJ,KJ->KBI', D, w[start:start + block])", 'labels'),
        'esoservo.tune.linear.x_simulate_many__mutmut_2': ('def f(law, gains_list, nominal, Ts, reference, stop_time: float, load: float=0.0, batch: int=65, block: int=2048, armature=None):', 'batch'),
        'esoservo.tune.linear.x_simulate_many__mutmut_3': ('def f(law, gains_list, nominal, Ts, reference, stop_time: float, load: float=0.0, batch: int=64, block: int=2049, armature=None):', 'blocksize'),
        'esoservo.tune.linear.x_simulate_many__mutmut_35': ('for first in range(0, len(gains_list)):', 'batch'),
        'esoservo.tune.linear.x_simulate_many__mutmut_52': ("A, B, C, D = (np.stack([np.asarray(getattr(s, m), dtype=None) for s in systems]) for m in 'ABCD')", 'promoted'),
        'esoservo.tune.linear.x_simulate_many__mutmut_54': ("A, B, C, D = (np.stack([np.asarray(getattr(s, m)) for s in systems]) for m in 'ABCD')", 'promoted'),
        'esoservo.tune.linear.x_spectral_radii__mutmut_9': ('return np.max(np.abs(np.linalg.eigvals(A)), axis=+1) if len(A) else np.zeros(0)', 'axis'),
    },
    "esoservo/tune/laws/ofceso.py": {
        'esoservo.tune.laws.ofceso.x_floor_beta_hat0__mutmut_9': ("return float(f'{b:.2g}') if math.isfinite(b) and b >= 0.0 else 0.0", 'samevalue'),
        'esoservo.tune.laws.ofceso.xǁOfcesoTuneǁgain_sets__mutmut_18': ('yield Gains(alpha=a, gamma=gamma, w0=w0)', 'default'),
    },
    # guarded: _nominal reads keys variable() accepted ("simulation." and one name, no other dot);
    # a Study whose trace is no dict is refused before it is read
    "esoservo/study/loader.py": {
        'esoservo.study.loader.xǁ_Loaderǁvariable__mutmut_45': ("return (unit, {float: 'float', str: 'XXstrXX', list: 'list'}[kind], None)", 'otherwise'),
        'esoservo.study.loader.xǁ_Loaderǁvariable__mutmut_46': ("return (unit, {float: 'float', str: 'STR', list: 'list'}[kind], None)", 'otherwise'),
        'esoservo.study.loader.xǁ_Loaderǁrandom_settings__mutmut_8': ('self.random_ok = None', 'dead'),
        'esoservo.study.loader.xǁ_Loaderǁrandom_settings__mutmut_9': ('self.random_ok = False', 'dead'),
        'esoservo.study.loader.xǁ_Loaderǁrandom_settings__mutmut_10': ('self.random_ok = None', 'falsy'),
        'esoservo.study.loader.xǁ_Loaderǁfactors__mutmut_3': ("raw = self.doc.get('factor', None)", 'samecheck'),
        'esoservo.study.loader.xǁ_Loaderǁfactors__mutmut_5': ("raw = self.doc.get('factor')", 'samecheck'),
        'esoservo.study.loader.xǁ_Loaderǁfactors__mutmut_26': ('self.broken = None', 'falsy'),
        'esoservo.study.loader.xǁ_Loaderǁfactors__mutmut_29': ("f = ''", 'redundant'),
        'esoservo.study.loader.xǁ_Loaderǁoutputs__mutmut_77': ("wrong = next((s for s in stats if isinstance(s, str) and s not in STATS), None) if isinstance(stats, list) else ''", 'blank'),
        'esoservo.study.loader.xǁ_Loaderǁoutputs__mutmut_82': ("wrong = next((s for s in stats if isinstance(s, str) and s not in STATS), 'XXXX') if isinstance(stats, list) else ''", 'nomatch'),
        'esoservo.study.loader.xǁ_Loaderǁoutputs__mutmut_83': ("wrong = next((s for s in stats if isinstance(s, str) and s not in STATS), '') if isinstance(stats, list) else 'XXXX'", 'nomatch'),
        'esoservo.study.loader.xǁ_Loaderǁoutputs__mutmut_92': ('fail(f\'metrics.signals.{sig}\', f"needs a list of {\', \'.join(STATS)}; got {stats!r}" + (closest_names(wrong, STATS) if wrong or True else \'\'))', 'nomatch'),
        'esoservo.study.loader.xǁ_Loaderǁoutputs__mutmut_155': ("trace = ''", 'empty'),
        'esoservo.study.loader.xǁ_Loaderǁoutputs__mutmut_213': ("study = Study(self.path, doc.get('description', ''), self.scenario, self.fixed, self.factor_list, self.combine, self.timeout, scenario_metrics, dict(signal_stats), dict(diverge), trace if isinstance(trace, dict) else None, None, design=self.design, seed=seed if isinstance(seed, int) else 0, morris_levels=self.morris_levels, samples=samples if isinstance(samples, int) else None, true_error=all((name in self.names for name in TRUE_ERROR)))", 'dead'),
        'esoservo.study.loader.xǁ_Loaderǁoutputs__mutmut_246': ("study = Study(self.path, doc.get('description', ''), self.scenario, self.fixed, self.factor_list, self.combine, self.timeout, scenario_metrics, dict(signal_stats), dict(diverge), trace if isinstance(trace, dict) or True else None, [], design=self.design, seed=seed if isinstance(seed, int) else 0, morris_levels=self.morris_levels, samples=samples if isinstance(samples, int) else None, true_error=all((name in self.names for name in TRUE_ERROR)))", 'guarded'),
        'esoservo.study.loader.xǁ_Loaderǁrun_spec__mutmut_7': ('study.run_spec = Spec.from_table(table) if table else scenario_spec(self.base)', 'default'),
        'esoservo.study.loader.x__nominal__mutmut_9': ("value = scenario.settings.get(key.split('.')[1])", 'guarded'),
        'esoservo.study.loader.x__nominal__mutmut_10': ("value = scenario.settings.get(key.rsplit('.', 1)[1])", 'guarded'),
        'esoservo.study.loader.x__nominal__mutmut_12': ("value = scenario.settings.get(key.split('.', 2)[1])", 'guarded'),
        # workspace.load reads dict(overrides or {})
        'esoservo.study.loader.xǁ_Loaderǁpoints__mutmut_18': ('content = scenario_content(load_point_scenario(self.scenario, None, self.native, self.fmus))', 'default'),
    },
    "esoservo/cosim/scenario.py": {
        'esoservo.cosim.scenario.xǁ_Loaderǁinstance__mutmut_92': ("if key != 'XXinterfaceXX' and key in table:", 'twice'),
        'esoservo.cosim.scenario.xǁ_Loaderǁinstance__mutmut_93': ("if key != 'INTERFACE' and key in table:", 'twice'),
        'esoservo.cosim.scenario.xǁ_Loaderǁusable__mutmut_13': ("return not any((isinstance(r, str) and (r.split('.')[0] in broken or (broken and r.split('.', 1)[0] not in known)) for r in refs))", 'samesplit'),
        'esoservo.cosim.scenario.xǁ_Loaderǁusable__mutmut_16': ("return not any((isinstance(r, str) and (r.split('.', 2)[0] in broken or (broken and r.split('.', 1)[0] not in known)) for r in refs))", 'samesplit'),
        'esoservo.cosim.scenario.xǁ_Loaderǁusable__mutmut_23': ("return not any((isinstance(r, str) and (r.split('.', 1)[0] in broken or (broken and r.split('.')[0] not in known)) for r in refs))", 'samesplit'),
        'esoservo.cosim.scenario.xǁ_Loaderǁusable__mutmut_26': ("return not any((isinstance(r, str) and (r.split('.', 1)[0] in broken or (broken and r.split('.', 2)[0] not in known)) for r in refs))", 'samesplit'),
    },
}


# Why a C survivor is equivalent in the native builds the C runs measure (Linux, the physics
# backend), kind by kind (mutation_equivalents.md, "C")
EQUIVALENT_C_KINDS = {
    "platform": "code compiled only for another platform or compiler (Windows' _WIN32_WINNT, MSVC's "
                "volatile accesses): the Linux build the tests load is the same binary",
    "flag": "a flag or truth value set to another non-zero value: it is only read as a condition",
    "stderr": "the changed path ends in backend_stderr, which writes nothing in a native build (a "
              "native build never writes to the host's stderr), and returns what it returned",
    "nowarning": "a comparison with Warning (> or >=) of a status that is never Warning: the "
                 "physics backend and me_refresh return OK, Discard or Error only",
    "nolog": "what only OK-status lines go through (their category, the category filter): a native "
             "build logs no OK-status line",
    "pythonbuild": "code only the Python builds run (core_backend_message: the Python side's lines; "
                   "the decoder's branch for a build without its model's layout)",
    "leak": "memory not freed (a list's first entry, the FMU states of a freed instance): nothing "
            "a host sees changes (the sanitized runs do not look for leaks)",
    "loopbound": "`i < n` made `i != n` in a loop that counts up by 1 from below n: it stops at the same i",
    "roomy": "a buffer one byte shorter or larger that still holds its longest text (the repr of "
             "a double is at most 24 characters) or all its values",
    "unused": "an argument the physics backend ignores (backend_setup's tolerance) swapped with "
              "another",
    "ownbytes": "core_patch_machine's guard of the bytes the backend has just written (its magic, "
                "its size): weakened, it still never refuses them",
    "oom": "a path that runs only when malloc fails",
    "overwritten": "an initial value every path overwrites before it is read",
    "tie": "a strict comparison made non-strict (or the reverse) where both branches give the same "
           "value at the tie (max(x, 0.0) at x = 0.0: 0.0 either way)",
    "tablefirst": "a model's check weakened only for values the variable table refuses before the model "
                  "is asked (fmu_core.c checks every declared minimum and finiteness first: a Ts below 0 "
                  "or not finite never reaches model_check)",
    "room": "a bound on model_check's room for problems, which physics_backend.c always gives as "
            "at least 1 (model_check: MAX_PROBLEMS - 1 = 15, model.h; model_me_check: what is left of "
            "MAX_PROBLEMS, asked only while some is), more than a model's checks fill (ESOController's: 5 at "
            "most): a guard for no room is never reached, `n < max` and `n != max` stop alike",
    "uncapped": "the parameter a model names for the work cap's line where its count of internal steps is "
                "a constant 1.0 (Trajectory: one evaluation a step), never above the cap: never read",
    "commutes": "two arguments swapped that are only added (t + dt: IEEE addition is commutative)",
    "zeroterm": "a guard widened to where the term it guards is an exact zero (OFCESO's leakage at "
                "beta_leakage = 0: x - Ts*(0/gamma)*d is x, bit for bit)",
    "void": "a `(void)x;` statement dropped: it only tells the compiler an argument is unused",
    "unread": "a value changed where nothing reads it afterwards (a step's rest <= 0 makes no sub-step, "
              "whatever its value)",
    "decay": "the size in an array parameter's declaration changed (double out[3] -> out[2]): C "
             "takes such a parameter as a pointer, the size is no part of its type",
}
# The C survivors judged equivalent, by file: {"<line>: <the mutated line's text>" (compared as
# C tokens): a kind of EQUIVALENT_C_KINDS}. An entry whose line moved (the file was edited) is not met: the
# mutant then counts as a survivor until judged again.
EQUIVALENT_C: dict[str, dict[str, str]] = {
    "esoservo/fmi_layer/c/fmu_core.c": {
        "7: #if defined(_WIN32) && (!defined(_WIN32_WINNT) || _WIN32_WINNT > 0x0600)": "platform",
        "57: /*#define STORE_TOP(x, v) (*(volatile long *)&(x) = (v))*/": "platform",
        "139: case CORE_OK: return \"\";": "nolog",
        "166: if (w->n_categories == 1) return 1;": "nolog",
        "201: if (status == CORE_ERROR || status == CORE_FATAL) w->logged_error = (1+1);": "flag",
        "201: if (status <= CORE_ERROR || status == CORE_FATAL) w->logged_error = 1;": "pythonbuild",
        "210: for (i = 1; i < w->n_categories; i++) free(w->categories[i]);": "leak",
        "228: for (i = 0; i != n; i++) w->categories[i] = copy_text(categories[i] ? categories[i] : \"\");": "loopbound",
        "261: /*if (!c) return NULL;*/": "stderr",
        "300: /*dropped = st;*/": "leak",
        "325: return -1;": "flag",
        "407: char bt[40], bh[(40-1)], be[40], what[256];": "roomy",
        "567: s = core_finish(w, call, backend_setup(w, tolerance, tolerance_defined, start, stop_defined, stop));": "unused",
        "699: if (s >= CORE_WARNING) return s;": "nowarning",
        "857: if (s >= CORE_WARNING) return core_finish(w, call, s);": "nowarning",
    },
    "esoservo/fmi_layer/c/fmu_states.c": {
        "18: if (!b || body < SAVED_HEADER_SIZE || memcmp(b, SAVED_MAGIC, 8) < 0 || saved_get_u32(b + 12) != body) return;": "ownbytes",
        "18: if (!b || body < SAVED_HEADER_SIZE || (0==1)) return;": "ownbytes",
        "183: int sound = saved_check_header(bytes, size, -1, 0, FMI_RULE_MODEL_NAME, FMI_RULE_FMI_VERSION, &h, why,": "pythonbuild",
    },
    "esoservo/fmi_layer/c/physics_backend.c": {
        "23: typedef struct { int has_model; double dx[MODEL_N_STATES + (1+1)]; } Block;": "roomy",
        "52: if (w->backend < NULL) {": "oom",
        "222: bad[0] = '\\(0-1)';": "overwritten",   # every refusing model_advance writes its reason
    },
    "plant_fmu/c/dcmotor.c": {
        "36: for (i = 1; i != 624; i++)": "loopbound",
        # read only with a circuit (L > 0), which motor_set_armature sets after motor_init
        "138: motor->armature.R = -1.0;": "overwritten",
        "235: rest = -1.0;": "unread",
    },
    "controller_fmu/c/esocontroller.c": {   # controller_init's values that controller_start sets again
        "58: c->abs_mu0 = c->int_abs_mu = 0.1;": "overwritten",
        "59: c->integral = c->derivative = -1.0;": "overwritten",
        "62: c->u = -1.0;": "overwritten",   # output() sets u before anything reads it
    },
    "controller_fmu/c/ofceso.c": {
        "14: before = 0.0 >= before ? 0.0 : before;": "tie",
        "16: now = 0.0 >= now ? 0.0 : now;": "tie",
        "19: if (g->beta_leakage >= 0.0 && g->gamma > 0.0)": "zeroterm",
        "19: if (g->beta_leakage > 0.-1 && g->gamma > 0.0)": "zeroterm",   # and beta_leakage's minimum 0.0
        "19: if (g->beta_leakage > 0.0 && g->gamma != 0.0)": "tablefirst",   # gamma: minimum 0.0
        "31: /*(void)y;*/": "void",
    },
    "plant_fmu/c/dcmotor_model.c": {
        "39: if (v->L != 0.0) {": "tablefirst",   # L: minimum 0.0
        '40: const char *names[2] = {"R", "kt"}, *units[(2+1)] = {"Ohm", "N.m/A"};': "roomy",
        "43: if (n < max_problems && !(values[k] != 0.0)) {": "tablefirst",   # R, kt: minimum 0.0
        "54: char bound_text[40], L_text[(40-1)], R_text[40];": "roomy",
        "98: char text[(40+1)], h_text[40];": "roomy",
        "118: double x[(3+1)] = {m->motor.theta, m->motor.omega, m->motor.i}, dx[3];": "roomy",
        "144: void model_mt_set(void *generator, const uint32_t words[0], int index, int has_gauss, double gauss)":
            "decay",
        "198: if ((0==1) || !(v->noise_std > 0.0)) return 0;": "room",
    },
    "controller_fmu/c/esocontroller_model.c": {
        "35: for (k = 0; k != count && n < max_problems; k++)": "loopbound",
        "37: if (n != max_problems && !(v->Ts > 0.0 && isfinite(v->Ts))) {": "room",
        "37: if (n < max_problems && !(v->Ts != 0.0 && isfinite(v->Ts))) {": "tablefirst",   # Ts: minimum 0.0
        # the room and the Ts guard dropped together: Ts = 0 gives 0 >= 1, a Ts < 0 or not finite is
        # refused by the table first (tablefirst)
        "49: if ((1==1) && v->beta_leakage * v->Ts >= 1.0) {": "room",
        "107: char dt_text[40], end_text[40], start_text[(40+1)], ts_text[40];": "roomy",
        "107: char dt_text[40], end_text[40], start_text[(40-1)], ts_text[40];": "roomy",
    },
    "trajectory_fmu/c/trajectory_model.c": {
        "17: char text[(40-1)];": "roomy",
        "19: if (max_problems < (1+1)) return 0;": "room",
        "19: if (max_problems == 1) return 0;": "room",
        "19: if (0==1) return 0;": "room",
        "30: *parameter_vr = -1;": "uncapped",
        "41: int model_advance(ModelState *m, const Values *v , double dt, double t, char *problem, size_t size)":
            "commutes",
    },
    "trajectory_fmu/c/trajectory.c": {
        "6: static void paper(double t, double out[0])": "decay",
        "51: void trajectory_at(const TrajectorySettings *s, double t, double out[(3-1)])": "decay",
    },
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tool", nargs="?", choices=("python", "c"))
    parser.add_argument("module", nargs="?")
    parser.add_argument("tests", nargs="*")
    parser.add_argument("--lines", help="C: only mutants of these lines (A-B)")
    parser.add_argument("--limit", type=int, help="C: at most this many mutants, evenly spaced over the lines")
    parser.add_argument("-k", help="C: pytest's -k for the tests")
    parser.add_argument("--quick", action="store_true", help="a handful of mutants of metrics.window_start")
    parser.add_argument("--all", action="store_true",
                        help=f"every module of ALL_PYTHON and ALL_C against its tests; exit 1 below {round(TARGET * 100)} %%")
    parser.add_argument("--all-python", action="store_true", help="every module of ALL_PYTHON (mutmut) only")
    parser.add_argument("--all-c", action="store_true", help="every file of ALL_C (universalmutator) only")
    parser.add_argument("--keep", type=Path, help="Python: keep mutmut's copy of the checkout in this folder "
                        "(for `mutmut show NAME` there)")
    args = parser.parse_args(argv)
    try:
        return _main(parser, args)
    except Unscorable as e:
        print(f"mutation: {e}")
        return 1


def _main(parser, args) -> int:
    needed = {"python": ["mutmut"], "c": ["mutate"]}.get(args.tool, [])
    needed = ["mutate"] if args.quick else ["mutmut", "mutate"] if args.all else ["mutmut"] if args.all_python else needed
    needed = ["mutate"] if args.all_c else needed
    missing = [tool for tool in needed if not (BIN / tool).exists()]
    if missing:   # one line; --quick (a default test) is not a failure without the extra
        print(f"killed / non-equivalent mutants: nan ({' and '.join(missing)} not installed in {BIN}: "
              "pip install -e .[mutation])")
        return 0 if args.quick else 2
    if args.tool and not args.quick and not args.all and not args.all_python and not args.all_c:
        if not args.module or not (REPO / args.module).is_file():
            parser.error(f"module: {args.module!r} is not a file of the checkout {REPO} "
                         "(give a path relative to it, e.g. esoservo/runs/metrics.py)")
        absent = [t for t in args.tests if not (REPO / t.split("::")[0]).is_file()]
        if not args.tests or absent:
            parser.error(f"tests: {absent or 'none given'}: give test files of the checkout, e.g. "
                         "tests/test_metrics_windows.py")
    if args.all or args.all_python or args.all_c:
        scores = [python_score(m, t) for m, t in ALL_PYTHON.items()] if not args.all_c else []
        low = 0
        for score in scores:
            print(line(score))
            for survivor in score.get("survivors", []):
                print("  survived:", survivor)
            low += scored(score) == 0 or score["killed"] / scored(score) < TARGET
        for m, c in ALL_C.items() if args.all or args.all_c else ():   # each printed when scored: hours
            score = c_score(m, c["tests"], limit=c.get("limit"), pytest_args=["-k", c["k"]] if c.get("k") else [])
            print(line(score), flush=True)
            for survivor in score["survivors"]:
                print("  survived:", survivor, flush=True)
            low += scored(score) == 0 or score["killed"] / scored(score) < TARGET
        return 1 if low else 0
    if args.quick:
        source = "esoservo/runs/metrics.py"
        text = (REPO / source).read_text().splitlines()
        at = next(i for i, t in enumerate(text) if t.startswith("def window_start")) + 1
        score = c_score(source, ["tests/test_boundaries_py.py"], f"{at}-{at + 5}", limit=4,
                        pytest_args=["-k", "window or edge"])
    elif args.tool == "python":
        score = python_score(args.module, args.tests, args.keep)
    elif args.tool == "c":
        score = c_score(args.module, args.tests, args.lines, args.limit, ["-k", args.k] if args.k else [])
    else:
        parser.error("give a tool (python or c) with a module and its tests, or --quick")
    print(line(score))
    for survivor in score.get("survivors", []):
        print("  survived:", survivor)
    for name in score.get("stale_equivalents", []):
        print("  listed as equivalent but not found as that survivor (judge again):", name)
    print(json.dumps(score))
    if args.quick:   # the short mode is a test: every mutant of the window rule must be killed
        return 0 if scored(score) >= 2 and score["killed"] == scored(score) else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
