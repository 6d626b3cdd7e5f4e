"""The command handlers of running our scenarios and of the workspace, one function per command
of `esoservo` (esoservo/cli.py parses, then calls one of them): build, run, inspect, export-ssp,
reproduce, scenarios, plot. A handler
returns its exit code (None: 0) or raises; esoservo.runs.commandline.handle turns what it
raises into one line and an exit code."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from esoservo.base import paths
from esoservo.runs import workspace
from esoservo.runs.commandline import UsageError, parse_overrides, parse_signals
from esoservo.runs.figure_files import FORMATS as FIGURE_FORMATS
from esoservo.runs.reproduce import reproduce as reproduce_paper
from esoservo.runs.run import default_out, run_report


def build(args):
    """`esoservo build`: our FMUs (FMI 2.0, 3.0 or both) and their native builds into DIR/native/
    (every build has the C FMI layer: no compiler, no build, one line and exit 2)."""
    from esoservo.base.cc import CompilerError, compiler
    from esoservo.cosim.outdir import check_folder
    args.dest = paths.fmu_dir(args.dest)
    check_folder(args.dest, "--out")
    try:   # no unwrapped fallback: the C layer is the one applier of the FMI rules
        compiler()
    except CompilerError as missing:
        print(f"esoservo build: {missing}", file=sys.stderr)
        return 2
    # each FMU built only when what it is built from changed (build/stamp.py), or --force
    from esoservo.base.cc import PLATFORMS
    from esoservo.build import stamp
    from esoservo.build.native import NativeBuildError
    versions = {"2": (2,), "3": (3,), "both": (2, 3)}[args.fmi]

    def report(fmu, built):
        print(stamp.report_line(fmu, built), flush=True)
    stamp.build_all(args.dest, versions, ("python",), args.force, report)
    try:
        # default: every platform whose compiler is installed (the others named with their package)
        stamp.build_all(args.dest, versions, ("native",), args.force, report,
                        platforms=args.platforms or list(PLATFORMS))
    except NativeBuildError as missing:
        print(f"esoservo: native FMUs not built: {missing}", file=sys.stderr)


def run(args):
    """`esoservo run SCENARIO`: one run (runs/run.py). stdout: the metrics JSON (what
    metrics.json holds), nothing else, so that `| jq` reads it; stderr: the run's size, the
    windows a short run does not fill, the spec's verdict with each bound's margin, the files."""
    from esoservo.cosim.outdir import finite
    args.scenario = workspace.find(args.scenario, "scenario")
    if not args.scenario.exists():
        raise UsageError(workspace.missing_line(args.scenario, "scenario"))
    overrides = parse_overrides(args.set)
    if args.stop_time is not None:
        given = overrides.get("simulation.stop_time")
        if given is not None:
            raise UsageError(f"--stop-time {args.stop_time:g} and --set simulation.stop_time="
                             f"{given}: give one of them")
        overrides["simulation.stop_time"] = repr(args.stop_time)
    out = args.out or default_out(args.scenario)

    def info(text):
        print(f"esoservo: {text}", file=sys.stderr, flush=True)

    report = run_report(args.scenario, out, overrides,
                        progress=False if args.no_progress else None, native=args.native,
                        announce=info, signals=parse_signals(args.signal))
    print(json.dumps(finite(report.document), indent=2), flush=True)
    grouped = {}   # one line per window: the metrics it holds
    for metric, note in report.document.get("windows", {}).items():
        grouped.setdefault(note, []).append(metric)
    for note, metrics in grouped.items():
        info(f"{', '.join(metrics)}: {note}")
    if report.verdict is not None:
        lines = report.verdict.lines()
        info(lines[0])
        for line in lines[1:]:
            print(f"esoservo: {line}", file=sys.stderr)
    info(f"wrote {out / 'result.csv'}, {out / 'metrics.json'}, {out / 'run.json'} "
         f"(wall time {report.wall_time:.2f} s)")


def inspect(args):
    """`esoservo inspect FMU|SCENARIO`."""
    from esoservo.cosim.inspect import describe_scenario, inspect_path
    path = workspace.find(args.path, "scenario")
    if path.suffix.lower() == ".toml":   # our FMUs of a shipped scenario: see workspace
        print(describe_scenario(workspace.load(path)))
    else:
        print(inspect_path(path))


def export_ssp(args):
    """`esoservo export-ssp SCENARIO -o FILE.ssp`."""
    from esoservo.cosim.ssp_export import export_ssp as write_ssp
    args.scenario = workspace.find(args.scenario, "scenario")
    if not args.scenario.is_file():
        raise UsageError(workspace.missing_line(args.scenario, "scenario"))
    path = write_ssp(workspace.load(args.scenario, parse_overrides(args.set)), args.output,
                     parameter_files=args.ssv)
    print(f"wrote {path}")


def reproduce(args):
    """`esoservo reproduce`: the paper's six runs (runs/reproduce.py)."""
    overrides = {} if args.stop_time is None else {"simulation.stop_time": str(args.stop_time)}
    reproduce_paper(args.out or paths.out_dir("paper"), overrides, jobs=args.jobs,
                    native=args.native, scenario_dir=args.scenarios,
                    formats=tuple(args.format or ("png",)))


def scenarios(args):
    """`esoservo scenarios [--copy DIR]`."""
    _list_or_copy_scenarios(args.copy)


def plot(args):
    """`esoservo plot RESULT.csv [VAR ...]`: a figure of recorded columns (runs/figures.py)."""
    from esoservo.cosim.outdir import check_folder, verify
    from esoservo.runs.figures import column_units, plot_columns, read_result
    if not args.csv.is_file():
        raise UsageError(f"result file {args.csv} does not exist")
    verify(args.csv, allow_partial=args.partial)
    fmt = args.format or (args.output.suffix[1:].lower() if args.output is not None
                          and args.output.suffix[1:].lower() in FIGURE_FORMATS else "png")
    png = args.output or args.csv.with_suffix("." + fmt)
    if png.is_dir():
        raise UsageError(f"-o {png} is a folder; give the .{fmt} file to write")
    if args.start is not None and args.stop is not None and args.start >= args.stop:
        raise UsageError(f"--from {args.start:g} s is not before --to {args.stop:g} s")
    check_folder(png.parent, "folder of -o")
    result = read_result(args.csv)     # a run's result.csv, or reproduce's result.npy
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


def _list_or_copy_scenarios(copy_to: Path | None) -> None:
    """`esoservo scenarios`: list the shipped scenario and study files with their descriptions,
    or copy them (with the CSV tables they name) into copy_to/scenarios and
    copy_to/scenarios/studies, where they name ../fmus/ (copy_to/fmus) and each other as they
    do in the package."""
    from esoservo.base.files import atomic_file
    from esoservo.base.tomlfile import read_toml
    from esoservo.cosim.outdir import check_folder
    if copy_to is None:
        for kind, title, folder in (("scenario", "scenarios", paths.SCENARIOS),
                                    ("study", "studies", paths.STUDIES)):
            print(f"{title} ({folder}):")
            for path in workspace.shipped(kind):
                doc = read_toml(path)
                print(f"  {path.stem:<28} {doc.get('description', '')}")
                for note in workspace.needs_not_shipped(path):   # FMUs we do not ship
                    print(f"  {'':<28} {note}")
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
