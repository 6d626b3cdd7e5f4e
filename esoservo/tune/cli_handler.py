"""The handler of `esoservo tune MOTOR.toml` and `esoservo analyze SCENARIO` (esoservo/cli.py
parses, then calls it): the options checked, tune or analyze run, a motor file's mistakes one
line each (exit 2)."""
from __future__ import annotations

import sys

from esoservo.base import paths
from esoservo.runs import workspace
from esoservo.runs.commandline import UsageError


def tune(args) -> int:
    """`esoservo tune MOTOR.toml` and `esoservo analyze SCENARIO` (esoservo/tune)."""
    from esoservo.cosim.outdir import check_folder
    from esoservo.runs.commandline import EXIT_BAD_INPUT
    from esoservo.tune.motorfile import MotorFileError, find_motor
    try:
        if args.command == "tune":
            from esoservo.tune.command import tune as tune_motor
            args.motor = find_motor(args.motor)       # a shipped example motor by name
            out = args.out or paths.out_dir("tune", args.motor.stem)
            check_folder(out, "--out")
            if args.workers is not None and args.workers < 0:
                raise UsageError(f"--workers {args.workers}: needs a number of workers >= 0 "
                                 "(0 or 1: no Dask cluster)")
            from esoservo.tune import DEFAULT_TARGET_SHARE
            share = DEFAULT_TARGET_SHARE if args.target_share is None else args.target_share
            if not 0.0 < share <= 1.0:
                raise UsageError(f"--target-share {share:g}: accepted: a number in (0, 1], the "
                                 "share of each spec bound a run is aimed to take (default "
                                 f"{DEFAULT_TARGET_SHARE:g})")
            return tune_motor(args.motor, out, law=args.law, native=args.native, fmu_dir=args.fmus,
                              workers=args.workers, target_share=share)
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
