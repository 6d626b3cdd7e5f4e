"""esoservo: build the FMUs, co-simulate scenarios, reproduce the paper.

    esoservo build [--fmi 2|3|both] [--out DIR]                  (default: ./fmus)
    esoservo run SCENARIO [--set inst.var=value ...] [--signal NAME=FILE.csv ...] [--out DIR]
                                                                 (TOML, .ssp or .ssd)
    esoservo inspect FMU|SCENARIO
    esoservo export-ssp SCENARIO -o FILE.ssp [--ssv]
    esoservo reproduce [--out DIR] [--stop-time T]
    esoservo plot RESULT.csv [VAR ...] [-o FILE.png] [--from T] [--to T] [--title TEXT] [--format png|svg|pdf]
    esoservo crosscheck [--out DIR] [--simulate]
    esoservo study STUDY.toml [--out DIR] [--scheduler ADDRESS] [--workers N] [--limit N] [--native]
                              [--max-points N] [--format png|svg|pdf]
    esoservo scenarios [--copy DIR]
    esoservo tune MOTOR.toml [--out DIR] [--law ofceso|dofc|pid] [--python] [--workers N]
    esoservo analyze SCENARIO [--controller NAME]
    esoservo --version

The paper's scenarios and the studies are shipped with esoservo and found by name from any
folder (`esoservo run case2_ofceso`, `esoservo study studies/monte_carlo.toml`); FMUs and results
go to the current folder (./fmus, ./out), our FMUs built there on first use.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from esoservo.base import paths
from esoservo import workspace
from esoservo.base.paths import SCENARIOS as SCENARIO_DIR

PAPER_RUNS = [f"case{c}_{law}" for c in (1, 2) for law in ("pid", "dofc", "ofceso")]
EXIT_FAILED, EXIT_BAD_INPUT = 1, 2
from esoservo.figure_files import FORMATS as FIGURE_FORMATS  # noqa: E402


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("esoservo")
    except PackageNotFoundError:   # run from a source tree that is not installed
        return "unknown (not installed)"


class UsageError(Exception):
    """Bad input from the command line: one line, no traceback."""


def _overrides(pairs) -> dict:
    out = {}
    for pair in pairs or ():
        name, sep, value = pair.partition("=")
        if not sep or "." not in name:
            raise UsageError(f"--set {pair!r}: expected instance.variable=value, "
                             f"e.g. --set plant.m=0.03 or --set simulation.stop_time=5")
        out[name.strip()] = value.strip()
    return out


def _signals(pairs) -> dict:
    out = {}
    for pair in pairs or ():
        name, sep, path = pair.partition("=")
        if not sep or not name.strip() or not path.strip():
            raise UsageError(f"--signal {pair!r}: expected NAME=FILE.csv, e.g. --signal U=voltage.csv")
        out[name.strip()] = path.strip()
    return out


def run_one(scenario_path, out_dir, overrides=None, progress=None, announce=None,
            signals=None, native=False, fmus=None) -> dict:
    """One co-simulation: streams result.csv, then writes metrics.json and run.json (last)
    into out_dir; memory stays flat for any run length (the rows are not kept).
    signals: {name: CSV file} (--signal), see esoservo.cosim.load_scenario.
    native: our FMUs' Python-free builds (fmus/native/) wherever the scenario names one.
    fmus: the folder of our FMUs for a shipped scenario (default ./fmus; see esoservo.workspace)."""
    from esoservo.cosim import run_scenario
    from esoservo.cosim.scenario import check_output, output_size_of
    from esoservo.metrics import MetricsSink

    out_dir = Path(out_dir)
    scenario = workspace.load(scenario_path, overrides, signals=signals, native=native, fmus=fmus)
    from esoservo.tune.guards import GuardSink, step_problems
    problems = step_problems(scenario)       # our controller's Ts against the step
    if problems:
        raise UsageError("\n".join(f"{scenario.path}: {line}" for line in problems))
    check_output(scenario, out_dir)          # refuse a bad --out before anything runs
    if announce is not None:
        rows, cols, csv_bytes, _ = output_size_of(scenario)
        announce(f"{scenario.path}: {rows:,} rows x {cols} columns, about "
                 f"{csv_bytes / 1e6:,.1f} MB of CSV into {out_dir}")
    sink = MetricsSink(scenario.metrics)
    guard = GuardSink(scenario)
    metrics = {}

    def metrics_file(result):
        metrics.update(sink.metrics(result.metadata.get("wall_time_s", float("nan"))))
        warnings = guard.warnings()
        if warnings:
            metrics["warnings"] = warnings
        return {"metrics.json": _metrics_json(metrics, result, scenario, sink.windows())}

    run_scenario(scenario, out_dir=out_dir, progress=progress, keep=False, sinks=[sink, guard],
                 extra_files=metrics_file)
    return metrics


def _metrics_json(metrics: dict, result, scenario=None, windows=None) -> bytes:
    from esoservo.cosim import ConfigurationError
    from esoservo.cosim.outdir import json_bytes
    from esoservo.metrics import DEFAULT_SPEC, metric_units
    spec = getattr(scenario, "metrics", None)

    def unit_of(ref):
        if scenario is None:
            return None
        try:
            _, var = scenario.system.variable(ref)
        except ConfigurationError:   # a name the metrics spec has but this system lacks
            return None
        return var.unit or getattr(getattr(var, "declaredType", None), "unit", None)

    doc = {"metrics": metrics,
           "units": metric_units(spec, unit_of, true_error="max_abs_true_error" in metrics),
           "definition": spec or DEFAULT_SPEC,
           "completed": bool(result.metadata.get("completed", True))}
    if windows:   # a run shorter than a metric's window: what the metric covers instead
        doc["windows"] = windows
    return json_bytes(doc)


def _reproduce_worker(args):
    from esoservo.base import tempdirs
    from esoservo.cosim import interrupt
    interrupt.install()   # a worker stops cleanly on SIGINT/SIGTERM too
    name, out_dir, overrides, native, scenario_dir, fmus = args
    try:
        return name, run_one(Path(scenario_dir) / f"{name}.toml", Path(out_dir) / name, overrides,
                             progress=False, native=native, fmus=fmus)
    finally:   # a pool's worker process ends without running atexit: clean up now
        _release_fmus()
        tempdirs.remove_all()


def reproduce(out_dir: Path, overrides: dict | None = None, jobs: int = 2,
              build: bool = True, native: bool = False, scenario_dir: Path = SCENARIO_DIR,
              fmus: Path | None = None, formats=("png",)) -> dict:
    """Build the FMUs, run the paper's six cases (in parallel processes), write figures and metrics.md.

    scenario_dir: the folder of the paper's scenarios (default: the shipped ones). Our FMUs are
    built into `fmus` (default: ./fmus for the shipped scenarios, else the fmus/ folder beside
    scenario_dir, which its scenarios name as ../fmus/...)."""
    from esoservo.cosim import read_csv
    from esoservo.figures import paper_figures
    from esoservo.metrics import markdown_table

    from esoservo.cosim.outdir import OutputFolder
    from esoservo.cosim.outdir import json_bytes

    out_dir = Path(out_dir)
    with OutputFolder(out_dir) as folder:
        folder.begin()
        if fmus is not None or workspace.is_shipped(scenario_dir):
            fmu_dir = paths.fmu_dir(fmus)
        else:
            fmu_dir = Path(scenario_dir).absolute().parent / "fmus"
        if build:
            from esoservo.build.python_fmi2 import build_all
            for fmu in build_all(fmu_dir):
                print(f"built {fmu}")
            if native:
                from esoservo.build.native import build_all_native
                for fmu in build_all_native(fmu_dir / "native", versions=(2,)):
                    print(f"built {fmu}")
        work = [(name, str(out_dir), overrides or {}, native, str(scenario_dir), str(fmu_dir))
                for name in PAPER_RUNS]
        metrics = {}
        if jobs > 1:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                try:
                    for name, m in pool.map(_reproduce_worker, work):
                        metrics[name] = m
                        print(f"{name}: max|z1| = {m['max_abs_z1']:.3g} rad, wall {m['wall_time']:.1f} s")
                except KeyboardInterrupt:
                    # stop the workers too (SIGTERM: a worker that got Ctrl-C's SIGINT as
                    # well stops once, cleanly); each writes its partial result
                    for process in list(getattr(pool, "_processes", {}).values()):
                        try:
                            os.kill(process.pid, signal.SIGTERM)
                        except (OSError, AttributeError):
                            pass
                    pool.shutdown(wait=True, cancel_futures=True)
                    raise
        else:
            for item in work:
                name, m = _reproduce_worker(item)
                metrics[name] = m
                print(f"{name}: max|z1| = {m['max_abs_z1']:.3g} rad, wall {m['wall_time']:.1f} s")
        results = {name: read_csv(out_dir / name / "result.csv") for name in PAPER_RUNS}
        figures = paper_figures(results, out_dir, formats)
        table = ("# Metrics of the paper's six runs\n\nUnits: rad, V, rad/s2, s. z1 = x1d - theta "
                 "(the controller's tracking error); RMS after 5 s; chattering = mean |u_k - u_(k-1)| "
                 "over the samples; \"-\": does not apply (PID has no beta_hat; DOFC's is its fixed "
                 "beta).\n\n" + markdown_table(metrics, {n: n.split("_", 1)[1] for n in metrics}))
        for f in figures:
            folder.add(Path(f).name)
        folder.write("metrics.md", table.encode())
        folder.write("metrics.json", json_bytes(metrics))
        for name in PAPER_RUNS:   # each case's own run.json names (and checks) its files
            folder.add(f"{name}/run.json")
        folder.finish({"command": "reproduce", "runs": PAPER_RUNS, "completed": True,
                       "overrides": overrides or {}})
    print(table)
    for f in figures:
        print(f"wrote {f}")
    return metrics


def _scenarios(copy_to: Path | None) -> None:
    """`esoservo scenarios`: list the shipped scenario and study files with their descriptions,
    or copy them (with the CSV tables they name) into copy_to/scenarios and
    copy_to/scenarios/studies, where they name ../fmus/ (copy_to/fmus) and each other as they
    do in the package."""
    import tomllib

    from esoservo.base.files import atomic_file
    from esoservo.cosim.outdir import check_folder
    if copy_to is None:
        for kind, title, folder in (("scenario", "scenarios", paths.SCENARIOS),
                                    ("study", "studies", paths.STUDIES)):
            print(f"{title} ({folder}):")
            for path in workspace.shipped(kind):
                doc = tomllib.loads(path.read_text(encoding="utf-8"))
                print(f"  {path.stem:<28} {doc.get('description', '')}")
        print("run one by name from any folder, e.g. `esoservo run case2_ofceso`; "
              "`esoservo scenarios --copy DIR` copies them for editing")
        return
    check_folder(copy_to, "--copy")
    for path, relative in workspace.shipped_data():
        dest = Path(copy_to) / relative
        if dest.exists():
            print(f"kept {dest} (exists)")
            continue
        dest.parent.mkdir(parents=True, exist_ok=True)
        with atomic_file(dest, "wb") as f:
            f.write(path.read_bytes())
        print(f"wrote {dest}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="esoservo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"esoservo {_version()}",
                        help="print esoservo's version and exit")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("build", help="build the DCMotor, ESOController and Trajectory FMUs")
    p.add_argument("--out", "--dest", dest="dest", type=Path, default=None, metavar="DIR",
                   help="folder for the FMUs (default: fmus/ in the current folder; the native "
                   "builds go to DIR/native/)")
    p.add_argument("--fmi", choices=("2", "3", "both"), default="both",
                   help="FMI version: 2 (Model.fmu), 3 (Model_fmi3.fmu) or both (default)")
    p = sub.add_parser("run", help="one co-simulation from a scenario file")
    p.add_argument("scenario", type=Path, help="a TOML scenario, an .ssp or an .ssd; or the name "
                   "of a shipped scenario (esoservo scenarios lists them)")
    p.add_argument("--set", action="append", metavar="INST.VAR=VALUE",
                   help="override a parameter (or simulation.stop_time etc.); repeatable")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: out/<scenario> in the current folder)")
    p.add_argument("--signal", action="append", metavar="NAME=FILE.csv",
                   help="a signal table: replaces [signals.NAME] of the scenario, or binds an "
                   "SSP's system inputs named like its columns; repeatable")
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    p.add_argument("--native", action="store_true", help="use the Python-free builds of our FMUs "
                   "(fmus/native/) wherever the scenario names one")
    p = sub.add_parser("inspect", help="what an FMU or a scenario contains (variables, wiring)")
    p.add_argument("path", type=Path, help="an .fmu, a TOML scenario, an .ssp or an .ssd")
    p = sub.add_parser("export-ssp", help="write a scenario as an SSP 1.0 archive (FMUs included)")
    p.add_argument("scenario", type=Path, help="the TOML scenario to export")
    p.add_argument("-o", "--output", type=Path, required=True, help="the .ssp file to write")
    p.add_argument("--ssv", action="store_true", help="parameters in resources/<instance>.ssv "
                   "files instead of inline parameter sets")
    p.add_argument("--set", action="append", metavar="INST.VAR=VALUE",
                   help="override a parameter or simulation setting before export; repeatable")
    p = sub.add_parser("reproduce", help="build, run the paper's six cases, write figures and metrics")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: out/paper in the current folder)")
    p.add_argument("--stop-time", type=float, default=None, help="shorten every run (s)")
    p.add_argument("--jobs", type=int, default=2, help="parallel processes (default 2)")
    p.add_argument("--native", action="store_true", help="use the Python-free builds of our FMUs")
    p.add_argument("--scenarios", type=Path, default=SCENARIO_DIR,
                   help="folder of the paper's scenario files (default: the shipped ones, with "
                   "the FMUs built into ./fmus); the FMUs of another folder are built into the "
                   "fmus/ folder beside it")
    p.add_argument("--format", action="append", choices=FIGURE_FORMATS, default=None,
                   help="figure format: png (200 dpi, default), svg or pdf; repeatable")
    p = sub.add_parser("plot", help="plot recorded variables of a result CSV")
    p.add_argument("csv", type=Path, help="a result.csv written by esoservo run")
    p.add_argument("names", nargs="*", help="columns to plot (default: all)")
    p.add_argument("-o", "--output", type=Path, default=None,
                   help="the figure to write (default: the CSV's name with the format's suffix)")
    p.add_argument("--from", dest="start", type=float, default=None, metavar="T",
                   help="plot from this time on (s)")
    p.add_argument("--to", dest="stop", type=float, default=None, metavar="T",
                   help="plot up to this time (s)")
    p.add_argument("--title", default=None,
                   help="the figure's title (default: the run's description from run.json)")
    p.add_argument("--format", choices=FIGURE_FORMATS, default=None,
                   help="png (200 dpi), svg or pdf (default: -o's suffix, else png)")
    p.add_argument("--partial", action="store_true",
                   help="also plot the partial result of a run that did not complete")
    p = sub.add_parser("crosscheck", help="FMI cross-check folders of our FMUs (esoservo/crosscheck.py)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: out/crosscheck in the current folder)")
    p.add_argument("--simulate", action="store_true", help="also simulate with fmpy and validate")
    p = sub.add_parser("study", help="a parameter study / Monte Carlo of a scenario on Dask "
                       "(esoservo/study.py)")
    p.add_argument("study", type=Path, help="the study file, or the name of a shipped study "
                   "(esoservo scenarios lists them)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: out/studies/<study>)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask cluster's scheduler, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--workers", type=int, default=None, help="local worker processes "
                   "(default: one per core); 0: run in this process without Dask")
    p.add_argument("--limit", type=int, default=None, help="run only the first N points")
    p.add_argument("--max-points", type=int, default=None, metavar="N",
                   help="refuse a study of more than N points before any is made "
                   "(default: 1000000)")
    p.add_argument("--set", action="append", metavar="INST.VAR=VALUE",
                   help="override for every point (e.g. simulation.stop_time=10); repeatable")
    p.add_argument("--native", action="store_true", help="use the Python-free builds of our FMUs")
    p.add_argument("--format", action="append", choices=FIGURE_FORMATS, default=None,
                   help="figure format: png (200 dpi, default), svg or pdf; repeatable")
    p = sub.add_parser("scenarios", help="list the shipped scenarios and studies, or copy them "
                       "into a folder to edit")
    p.add_argument("--copy", type=Path, default=None, metavar="DIR",
                   help="copy them into DIR/scenarios and DIR/scenarios/studies (existing files are kept)")
    _tune_parsers(sub)
    args = parser.parse_args(argv)

    from esoservo.cosim import interrupt
    from esoservo.base.tempdirs import remove_leftovers
    remove_leftovers()      # what SIGKILLed runs left in the temporary folder
    with interrupt.installed():
        return _command(args)


def _command(args) -> int:
    """Run one parsed command; the exit status (0, 1 failed run, 2 bad input, 128+signal)."""
    from esoservo.cosim import ConfigurationError, CosimError, Interrupted
    from esoservo.cosim.errors import DivergedError
    from esoservo.cosim.outdir import check_folder, finite
    from esoservo.base.tempdirs import remove_all
    try:
        if args.command == "build":
            args.dest = paths.fmu_dir(args.dest)
            check_folder(args.dest, "--out")
            from esoservo.base.cc import CompilerError, compiler
            try:   # every build has the C FMI layer: no compiler, no build (no unwrapped fallback)
                compiler()
            except CompilerError as missing:
                print(f"esoservo build: {missing}", file=sys.stderr)
                return 2
            from esoservo.build.python_fmi2 import build_all
            fmus = build_all(args.dest) if args.fmi in ("2", "both") else []
            if args.fmi in ("3", "both"):
                from esoservo.build.python_fmi3 import build_all3
                fmus += build_all3(args.dest)
            from esoservo.build.native import NativeBuildError, build_all_native
            versions = {"2": (2,), "3": (3,), "both": (2, 3)}[args.fmi]
            try:
                fmus += build_all_native(args.dest / "native", versions)
            except NativeBuildError as missing:
                print(f"esoservo: native FMUs not built: {missing}", file=sys.stderr)
            for fmu in fmus:
                print(f"built {fmu}")
        elif args.command == "run":
            args.scenario = workspace.find(args.scenario, "scenario")
            if not args.scenario.exists():
                raise UsageError(workspace.missing_line(args.scenario, "scenario"))
            out = args.out or paths.out_dir(args.scenario.stem)
            metrics = run_one(args.scenario, out, _overrides(args.set),
                              progress=False if args.no_progress else None, native=args.native,
                              announce=lambda text: print(f"esoservo: {text}", flush=True),
                              signals=_signals(args.signal))
            print(json.dumps(finite(metrics), indent=2))
            print(f"wrote {out / 'result.csv'}, {out / 'run.json'}, {out / 'metrics.json'}")
        elif args.command == "inspect":
            from esoservo.cosim.inspect import describe_scenario, inspect_path
            path = workspace.find(args.path, "scenario")
            if path.suffix.lower() == ".toml":   # our FMUs of a shipped scenario: see workspace
                print(describe_scenario(workspace.load(path)))
            else:
                print(inspect_path(path))
        elif args.command == "export-ssp":
            from esoservo.cosim.ssp_export import export_ssp
            args.scenario = workspace.find(args.scenario, "scenario")
            if not args.scenario.is_file():
                raise UsageError(workspace.missing_line(args.scenario, "scenario"))
            path = export_ssp(workspace.load(args.scenario, _overrides(args.set)), args.output,
                              parameter_files=args.ssv)
            print(f"wrote {path}")
        elif args.command == "reproduce":
            overrides = {} if args.stop_time is None else {"simulation.stop_time": str(args.stop_time)}
            reproduce(args.out or paths.out_dir("paper"), overrides, jobs=args.jobs,
                      native=args.native, scenario_dir=args.scenarios,
                      formats=tuple(args.format or ("png",)))
        elif args.command in ("tune", "analyze"):
            return _tune_command(args)
        elif args.command == "study":
            from esoservo.study import main as study
            args.study = workspace.find(args.study, "study")
            if not args.study.is_file():
                raise UsageError(workspace.missing_line(args.study, "study"))
            return study(args, _overrides(args.set), EXIT_FAILED)   # --format: args.format
        elif args.command == "scenarios":
            _scenarios(args.copy)
        elif args.command == "crosscheck":
            from esoservo.crosscheck import main as crosscheck
            args.out = args.out or paths.out_dir("crosscheck")
            check_folder(args.out, "--out")
            return crosscheck(args.out, simulate=args.simulate)
        elif args.command == "plot":
            from esoservo.cosim import read_csv
            from esoservo.cosim.outdir import verify
            from esoservo.figures import plot_columns
            if not args.csv.is_file():
                raise UsageError(f"result file {args.csv} does not exist")
            verify(args.csv, allow_partial=args.partial)
            from esoservo.figures import column_units
            fmt = args.format or (args.output.suffix[1:].lower() if args.output is not None
                                  and args.output.suffix[1:].lower() in FIGURE_FORMATS else "png")
            png = args.output or args.csv.with_suffix("." + fmt)
            if png.is_dir():
                raise UsageError(f"-o {png} is a folder; give the .{fmt} file to write")
            if args.start is not None and args.stop is not None and args.start >= args.stop:
                raise UsageError(f"--from {args.start:g} s is not before --to {args.stop:g} s")
            check_folder(png.parent, "folder of -o")
            result = read_csv(args.csv)
            unknown = [n for n in args.names if n not in result.names]
            if unknown:
                from esoservo.cosim.errors import closest_names
                raise UsageError(f"{args.csv} has no column {unknown}; it has {list(result.names)}"
                                 + closest_names(unknown[0], result.names))
            title = args.title
            if title is None:   # the run's own description, not a file path
                try:
                    title = json.loads((args.csv.parent / "run.json").read_text()).get("description", "")
                except (OSError, ValueError, AttributeError):
                    title = ""
            path = plot_columns(result, args.names, png, title=title, units=column_units(args.csv),
                                start=args.start, stop=args.stop, formats=[fmt])[0]
            print(f"wrote {path}")
    except (UsageError, ConfigurationError) as err:   # only our own types are bad input
        for line in str(err).split("\n"):   # a scenario's mistakes: one line each
            print(f"esoservo: error: {line}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except DivergedError as err:
        print(f"esoservo: {err}", file=sys.stderr)
        return EXIT_FAILED
    except CosimError as err:
        print(f"esoservo: co-simulation failed: {err}", file=sys.stderr)
        return EXIT_FAILED
    except Interrupted as stop:
        # time None: before a run started (or outside one); else the time reached
        print(f"esoservo: {stop}", file=sys.stderr)
        return stop.exit_code
    except KeyboardInterrupt:
        print("esoservo: interrupted (SIGINT)", file=sys.stderr)
        return 128 + signal.SIGINT
    finally:
        _release_fmus()
        remove_all()
    return 0


def _tune_parsers(sub):
    """The tune and analyze subcommands (esoservo/tune)."""
    p = sub.add_parser("tune", help="from a motor file (datasheet + spec) to a tuned, verified "
                       "controller: scenario.toml, tuning.md, tuning.json, figures")
    p.add_argument("motor", type=Path, help="the motor file (TOML; docs/your_motor.md)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: out/tune/<motor>)")
    p.add_argument("--law", choices=("ofceso", "dofc", "pid"), default="ofceso",
                   help="the control law to tune (default: ofceso)")
    p.add_argument("--native", dest="native", action="store_true", default=True,
                   help="run the Python-free builds of our FMUs (the default)")
    p.add_argument("--python", dest="native", action="store_false",
                   help="run the Python builds instead (slower)")
    p.add_argument("--fmus", type=Path, default=None, help="folder of our FMUs, built there if "
                   "missing (default: fmus/ in the current folder); scenario.toml names them")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="the refinement's "
                   "runs after the first on a local Dask cluster of N workers when that is "
                   "expected faster (default: one per core; 0 or 1: never)")
    p = sub.add_parser("analyze", help="linear analysis of a scenario's ESOController: margins, "
                       "bandwidth, sensitivity, sensor noise to u")
    p.add_argument("scenario", type=Path, help="a TOML scenario with our ESOController, or the "
                   "name of a shipped scenario (esoservo scenarios lists them)")
    p.add_argument("--controller", default="controller", help="the ESOController instance's name")


def _tune_command(args) -> int:
    from esoservo.cosim.outdir import check_folder
    from esoservo.tune.motorfile import MotorFileError
    try:
        if args.command == "tune":
            from esoservo.tune.command import tune
            out = args.out or paths.out_dir("tune", args.motor.stem)
            check_folder(out, "--out")
            if args.workers is not None and args.workers < 0:
                raise UsageError(f"--workers {args.workers}: needs a number of workers >= 0 "
                                 "(0 or 1: no Dask cluster)")
            return tune(args.motor, out, law=args.law, native=args.native, fmu_dir=args.fmus,
                        workers=args.workers)
        from esoservo.tune.command import analyze
        args.scenario = workspace.find(args.scenario, "scenario")
        if not args.scenario.is_file():
            raise UsageError(workspace.missing_line(args.scenario, "scenario"))
        print(analyze(args.scenario, args.controller), end="")
        return 0
    except MotorFileError as err:
        for line in err.problems:
            print(f"esoservo: error: {line}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ValueError as err:   # analyze: the scenario has no ESOController of that name
        raise UsageError(str(err)) from None


def _release_fmus():
    """Free the FMUs esoservo.cosim.pool keeps loaded and remove their folders (never raises: it
    runs in a finally, after the command's own error was reported)."""
    from esoservo.cosim.pool import release_all
    try:
        release_all()
    except Exception:
        pass


if __name__ == "__main__":
    sys.exit(main())
