"""python -m esoservo.cosim SCENARIO.toml [--out DIR] [--set NAME=VALUE ...] [--no-progress]
                                         [--format csv|npy]

Runs a scenario; NAME is "instance.variable" or "simulation.key" (e.g. simulation.stop_time).
Exit status: 0 done, 1 the run failed (partial results written), 2 configuration error
(or an unusable --out), 130 / 143 interrupted by SIGINT / SIGTERM (partial results written).
"""

import sys

from ..base.arguments import Parser   # no abbreviated options
from . import interrupt
from .errors import ConfigurationError, CosimError, Interrupted
from .scenario import check_output, load_scenario, output_size_of, run_scenario


def main(argv=None):
    p = Parser(prog="python -m esoservo.cosim", description="Run a co-simulation scenario.")
    p.add_argument("scenario", help="TOML scenario file")
    p.add_argument("--out", help="folder for result.csv and run.json")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter (instance.variable) or simulation.key")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--format", choices=("csv", "npy"), default="csv",
                   help="result.csv (text) or result.npy (NumPy: numpy.load reads it)")
    a = p.parse_args(argv)
    overrides = {}
    for item in a.set:
        if "=" not in item:
            p.error(f"--set {item!r}: expected NAME=VALUE")
        k, v = item.split("=", 1)
        overrides[k.strip()] = v.strip()
    with interrupt.installed():
        return _run(a, overrides)


def _run(a, overrides):
    try:
        sc = load_scenario(a.scenario, overrides)
        if a.out is not None:
            check_output(sc, a.out)
            rows, cols, size, _ = output_size_of(sc)
            print(f"{rows:,} rows x {cols} columns, about {size / 1e6:,.1f} MB of CSV", flush=True)
        r = run_scenario(sc, out_dir=a.out, progress=False if a.no_progress else None, keep=False,
                         result_file=f"result.{a.format}")
    except ConfigurationError as e:
        for line in str(e).split("\n"):   # a scenario's mistakes: one line each
            print(f"error: {line}", file=sys.stderr)
        return 2
    except CosimError as e:
        print(f"run failed: {e}", file=sys.stderr)
        return 1
    except Interrupted as e:
        print(f"{e}", file=sys.stderr)
        return e.exit_code
    m = r.metadata
    print(f"{m['recorded_rows']} rows, {m['n_steps']} steps in {m['wall_time_s']:.2f} s "
          f"({m['us_per_step']:.1f} us per macro step)" + (f"; wrote {a.out}" if a.out else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
