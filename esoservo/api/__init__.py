"""api: esoservo from Python, the commands' work with numbers in and numpy arrays out.

    import esoservo
    from esoservo import api

    result = esoservo.run("case1_ofceso", set={"simulation.stop_time": 2.0, "plant.m": 2e-3})
    result.time, result["controller.z1"], result.units["controller.z1"]   # s, rad, "rad"
    result.metrics["max_abs_z1"], result.spec        # as `esoservo run` prints; Verdict or None
    frame = result.to_pandas()                       # with pandas installed

    tuned = api.tune("motor.toml")                   # or a dict of the motor file's tables
    tuned.met, tuned.gains, tuned.Ts, tuned.scenario # scenario.toml: api.run(tuned.scenario)
    points = api.study("sensor", set={"simulation.stop_time": 6.0}, limit=4)
    points.rows, points.to_pandas()
    api.report(result.out)                           # DIR/report.html (esoservo report DIR)

Each call does what its command does (`esoservo run`, `tune`, `study`, `report`), by the same
code, and writes the same files into the same output folder (default: the command's, below
./out of the current folder); then reads them back into a result object. Values given as
numbers stay numbers: `set={"plant.m": 2e-3}` is `--set plant.m=0.002`, with the scenario's own
checks (type, range, did-you-mean). Bad input raises one exception naming the thing at fault
and what is accepted, a ValueError: InputError here, or the room's own (ScenarioError of a
scenario file, MotorFileError, StudyError, OutputError, ReportError; all esoservo.cosim.ConfigurationError
but MotorFileError). A run that fails raises esoservo.cosim.CosimError (DivergedError when it
left its limits), Ctrl-C esoservo.cosim.Interrupted (a KeyboardInterrupt), each with the
partial result in the output folder.

Why esoservo.api.tune and esoservo.api.study rather than esoservo.tune(...): esoservo.tune and
esoservo.study are the packages that do the work (Python sets a package's attribute to the
subpackage when it is imported), so only `run` is also at the top level (esoservo.run).
"""
from __future__ import annotations

import functools
import numbers
from contextlib import contextmanager
from pathlib import Path

from esoservo.cosim.errors import ConfigurationError


class InputError(ConfigurationError):
    """Bad input to an API call (an argument of the wrong kind, a name that is no shipped
    scenario or study): one line naming the argument, the value and what is accepted."""


@contextmanager
def _callers_matplotlib_backend():
    """The commands draw their figures with matplotlib's Agg backend (their modules call
    matplotlib.use("Agg") when imported: no display is needed); a backend the caller chose (a
    notebook's inline figures, MPLBACKEND, a matplotlibrc) is put back after the call."""
    import sys

    import matplotlib
    before = dict.__getitem__(matplotlib.rcParams, "backend")   # as set: not resolved
    pyplot = sys.modules.get("matplotlib.pyplot")
    if isinstance(before, str) and pyplot is not None and not pyplot.get_fignums():
        # load it now, as the caller's first figure would (a notebook's inline backend hooks
        # itself into IPython only when loaded as the chosen one); no figure is open to close
        pyplot.switch_backend(before)
    try:
        yield
    finally:
        if isinstance(before, str) and dict.__getitem__(matplotlib.rcParams, "backend") != before:
            matplotlib.use(before)


def _keeps_backend(call):
    @functools.wraps(call)
    def wrapped(*args, **kwargs):
        with _callers_matplotlib_backend():
            return call(*args, **kwargs)
    return wrapped


@_keeps_backend
def run(scenario, native: bool = True, set: dict | None = None, stop_time: float | None = None,
        out=None, signals: dict | None = None, progress: bool = False, fmus=None):
    """One co-simulation of a scenario, as `esoservo run` does it; its RunResult.

    scenario: a TOML scenario, an .ssp or an .ssd (a path), or the name of a shipped one
        ("case1_ofceso"; `esoservo scenarios` lists them).
    native: our FMUs' Python-free builds (fmus/native/, built on first use) wherever the
        scenario names one of ours (True, the default: about 100 times faster); False: the
        Python builds the scenario names (`esoservo run` without --native).
    set: overrides {"instance.variable" or "simulation.key": value}, as --set; a value is a
        number, a bool or a string (converted to the variable's FMI type and checked).
    stop_time: the run's stop time in s (simulation.stop_time); None: the scenario's.
    out: the output folder (result.csv, run.json, metrics.json); None: the folder
        `esoservo run` writes to (out/<scenario name> in the current folder).
    signals: {signal name: CSV file}, as --signal NAME=FILE.csv.
    progress: a progress line on stderr during the run.
    fmus: the folder of our FMUs for a shipped scenario (default ./fmus; built there on first use).
    """
    from esoservo.runs.commandline import UsageError
    from esoservo.runs.run import run_one
    from .results import RunResult
    path = _found(scenario, "scenario")
    overrides = overrides_text(set)
    if stop_time is not None:
        if "simulation.stop_time" in overrides:
            raise InputError(f"stop_time = {stop_time!r} and set[\"simulation.stop_time\"] = "
                             f"{overrides['simulation.stop_time']}: give one of them")
        overrides["simulation.stop_time"] = _positive(stop_time, "stop_time", "s")
    out = Path(out) if out is not None else _default_run_out(path)
    if signals is not None and not (isinstance(signals, dict)
                                    and all(isinstance(k, str) for k in signals)):
        raise InputError(f"signals = {_short(signals)}: accepted: a dict {{signal name: CSV file}}")
    try:
        run_one(path, out, overrides, progress=bool(progress), native=bool(native),
                signals={k: str(v) for k, v in (signals or {}).items()}, fmus=fmus)
    except UsageError as err:   # the command line's bad-input type, a ValueError here
        raise InputError(str(err)) from None
    return RunResult.read(out)


@_keeps_backend
def tune(motor, out=None, law: str | None = None, native: bool = True, fmus=None,
         workers: int | None = 0, log=print):
    """From a motor file to a tuned, verified controller, as `esoservo tune`; its TuneResult
    (met or not: a spec no tuning meets is a result, `.met` False, not an exception).

    motor: the motor file (a path; docs/your_motor.md), or its tables as a dict
        {"motor": {...}, "drive": {...}, "spec": {...}, ...} (written to out/motor.toml, then
        read with every check of a file).
    out: the output folder (scenario.toml, tuning.md, tuning.json, figures); None:
        out/tune/<motor file name> (a dict: out/tune/motor) in the current folder.
    law: the control law (esoservo.controller_fmu.laws; None: the default one).
    native: run the Python-free builds of our FMUs (the default; False: the Python ones).
    fmus: the folder of our FMUs (default ./fmus), built there if missing.
    workers: the refinement's runs after the first on a local Dask cluster of this many
        workers when faster (0, the default here: all in this process; None: one per core).
    log: called with each progress and stage line (default print; None: silent).
    """
    from esoservo.base import paths
    from esoservo.controller_fmu.laws import DEFAULT_LAW, law_named
    from esoservo.cosim.outdir import check_folder
    from esoservo.tune.command import tune as tune_motor
    from .motor import motor_path
    from .results import TuneResult
    try:
        law = law_named(DEFAULT_LAW.key if law is None else law).key
    except ValueError as err:
        raise InputError(str(err)) from None
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise InputError(f"workers = {_short(workers)}: accepted: a whole number >= 0 "
                         "(0 or 1: no Dask cluster) or None (one per core)")
    if log is not None and not callable(log):
        raise InputError(f"log = {_short(log)}: accepted: a function of one text, or None")
    if isinstance(motor, dict):
        out = Path(out) if out is not None else paths.out_dir("tune", "motor")
    else:
        if not isinstance(motor, (str, Path)):
            raise InputError(f"motor = {_short(motor)}: accepted: the path of a motor file "
                             "or a dict of its tables")
        out = Path(out) if out is not None else paths.out_dir("tune", Path(motor).stem)
    check_folder(out, "out")
    path = motor_path(motor, out, InputError)
    # its stage lines (stderr by default) go where log says too
    code = tune_motor(path, out, law=law, native=bool(native), fmu_dir=fmus, log=log or _silent,
                      workers=workers, stage=log or _silent)
    return TuneResult.read(out, code)


@_keeps_backend
def study(study_file, out=None, set: dict | None = None, native: bool = True, workers: int | None = 0,
          limit: int | None = None, max_points: int | None = None, progress: bool = False,
          formats=("png",), log=print, fmus=None):
    """A parameter study, as `esoservo study`; its StudyResult (every point stored in
    out/runs/ as it finishes: the same call again runs only the points without a result).

    study_file: the study file (a path) or the name of a shipped study ("sensor";
        `esoservo scenarios` lists them).
    out: the output folder (runs.csv, runs/<key>.json, figures, summary.md); None:
        out/studies/<study name> in the current folder, as `esoservo study`.
    set: overrides of every point {"instance.variable" or "simulation.key": value}, as --set.
    native: our FMUs' Python-free builds (the default; False: the Python ones).
    workers: 0 (the default here): every point in this process, no Dask; N: a local Dask
        cluster of N workers; None: one per core.
    limit: run only the first N points; max_points: refuse a study of more points (default 10^6).
    progress: the progress line on stderr; formats: the figures' formats (png, svg, pdf).
    log: called with each "wrote ..." line (default print; None: silent).
    fmus: the folder of our FMUs for a shipped scenario (default ./fmus).
    """
    from esoservo.study.loader import load_study
    from esoservo.study.runner import run_study
    from esoservo.study.spec import MAX_POINTS
    from esoservo.base import paths
    from .results import StudyResult
    path = _found(study_file, "study")
    for name, value, low in (("workers", workers, 0), ("limit", limit, 1), ("max_points", max_points, 1)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < low):
            raise InputError(f"{name} = {_short(value)}: accepted: a whole number >= {low} or None")
    if log is not None and not callable(log):
        raise InputError(f"log = {_short(log)}: accepted: a function of one text, or None")
    the_study = load_study(path, overrides_text(set), native=bool(native),
                           fmus=None if fmus is None else str(Path(fmus).absolute()),
                           max_points=max_points or MAX_POINTS)
    out = Path(out) if out is not None else paths.out_dir("studies", path.stem)
    records = run_study(the_study, out, workers=workers, limit=limit, progress=bool(progress),
                        log=log or _silent, formats=tuple(formats))
    return StudyResult(the_study, records, out)


@_keeps_backend
def report(folder) -> Path:
    """DIR/report.html of an output folder of run, reproduce, tune or study, as `esoservo
    report DIR`: one self-contained HTML file (plotly, its JavaScript inlined); its path."""
    from esoservo.report import write_report
    return write_report(folder)


def _default_run_out(path: Path) -> Path:
    """Where `esoservo run` writes without --out: its rule (esoservo.runs.run.default_out: the
    scenario's name, or its folder's for a generic one such as a tune's scenario.toml)."""
    from esoservo.runs.run import default_out
    return Path(default_out(path))


def overrides_text(values, what: str = "set") -> dict:
    """{"instance.variable": value} with numbers, bools or strings -> the command line's
    {"instance.variable": text} (a float's shortest exact text, a bool true/false)."""
    if values is None:
        return {}
    if not isinstance(values, dict):
        raise InputError(f"{what} = {_short(values)}: accepted: a dict "
                         "{\"instance.variable\": value}, e.g. {\"plant.m\": 2e-3}")
    out = {}
    for key, value in values.items():
        if not isinstance(key, str) or "." not in key:
            raise InputError(f"{what}: key {key!r}: accepted: \"instance.variable\" or "
                             "\"simulation.key\", e.g. \"plant.m\" or \"simulation.stop_time\"")
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, numbers.Integral):
            text = str(int(value))
        elif isinstance(value, numbers.Real):
            text = repr(float(value))
        elif isinstance(value, str):
            text = value
        else:
            raise InputError(f"{what}[{key!r}] = {_short(value)}: accepted: a number, a bool "
                             "or a string")
        out[key] = text
    return out


def _silent(text: str) -> None:
    """A log that says nothing (log=None)."""


def _found(path, kind: str) -> Path:
    """A path, or the name of a shipped scenario / study; InputError naming the shipped ones."""
    from esoservo.runs import workspace
    if not isinstance(path, (str, Path)):
        raise InputError(f"{kind} = {_short(path)}: accepted: the path of a {kind} file or the "
                         f"name of a shipped {kind}")
    found = workspace.find(path, kind)
    if not found.is_file():
        from esoservo.cosim.errors import closest_names
        line = workspace.missing_line(found, kind)
        hint = closest_names(Path(path).stem, [p.stem for p in workspace.shipped(kind)])
        raise InputError(line + (hint if "did you mean" not in line else ""))
    return found


def _positive(value, name: str, unit: str) -> str:
    import math
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) \
            or value <= 0:
        raise InputError(f"{name} = {_short(value)}: accepted: a number > 0 ({unit})")
    return repr(float(value))


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


__all__ = ["InputError", "run", "tune", "study", "report", "overrides_text"]
