"""`esoservo study STUDY.toml`: the command's checks of its options, then load, run, report;
its exit code (points left without a result: `exit_failed`)."""
from __future__ import annotations

import sys

from esoservo.study.cluster import connect
from esoservo.study.loader import load_study
from esoservo.study.runner import run_study
from esoservo.study.coverage import coverage_text
from esoservo.study.report import spec_coverage
from esoservo.study.spec import MAX_POINTS, RERUN, StudyError
from esoservo.study.store import counts, counts_text


def main(args, overrides, exit_failed) -> int:
    """`esoservo study` (wired in esoservo/cli.py, which parses --set into `overrides` and
    gives its exit code for points left without a result): returns the exit code."""
    if args.workers is not None and args.workers < 0:
        raise StudyError(f"--workers {args.workers}: needs 0 (in this process) or more")
    if args.limit is not None and args.limit < 1:
        raise StudyError(f"--limit {args.limit}: needs 1 or more points")
    if args.scheduler and args.workers is not None:
        raise StudyError("--scheduler and --workers exclude each other: the cluster has its workers")
    max_points = getattr(args, "max_points", None)   # 0 is a value (refused), not "unset"
    max_points = MAX_POINTS if max_points is None else max_points
    if args.scheduler:   # a scheduler that does not answer is an input error: first (it takes
        connect(args.scheduler)[0].close()   # CONNECT_TIMEOUT s to tell, the whole refusal's time)
    from esoservo.build.native import NativeBuildError
    try:
        study = load_study(args.study, overrides, native=args.native, max_points=max_points)
    except NativeBuildError as e:   # --native without a compiler, ...
        raise StudyError(f"--native: {str(e).splitlines()[0]}") from None
    from esoservo.base import paths
    out = args.out or paths.out_dir("studies", args.study.stem)
    runs = len({p.key for p in study.points})
    print(f"{study.path}: {len(study.points)} points"
          + (f" = {runs} distinct runs" if runs != len(study.points) else "")
          + (f", running the first {args.limit} points" if args.limit else "")
          + f" -> {out}", file=sys.stderr)
    try:
        records = run_study(study, out, scheduler=args.scheduler, workers=args.workers,
                            limit=args.limit, formats=tuple(getattr(args, "format", None) or ("png",)))
    except KeyboardInterrupt:
        stored = len(list((out / "runs").glob("*.json")))
        print(f"esoservo: study interrupted; {stored} distinct runs are stored in {out / 'runs'}, "
              "the same command runs the rest", file=sys.stderr)
        return 130
    c = counts(study, records, study.points[:args.limit] if args.limit else None)
    print(counts_text(study, c))
    for label, fraction in spec_coverage(study, records).items():
        print("spec met in " + coverage_text(fraction, label))
    results = sum(n for s, n in c["statuses"].items() if s not in RERUN)
    return 0 if results == c["runs_done"] else exit_failed


def command(args) -> int:
    """The handler of `esoservo study` (esoservo/cli.py): the study file found by name, --set."""
    from esoservo.runs import workspace
    from esoservo.runs.commandline import EXIT_FAILED, UsageError, parse_overrides
    args.study = workspace.find(args.study, "study")
    if not args.study.is_file():
        raise UsageError(workspace.missing_line(args.study, "study"))
    return main(args, parse_overrides(args.set), EXIT_FAILED)   # --format: args.format
