"""python -m cosim SCENARIO.toml [--out DIR] [--set NAME=VALUE ...] [--no-progress]

Runs a scenario; NAME is "instance.variable" or "simulation.key" (e.g. simulation.stop_time).
Exit status: 0 done, 1 the run failed (partial results written), 2 configuration error.
"""

import argparse
import sys

from .errors import ConfigurationError, CosimError
from .scenario import load_scenario, run_scenario


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m cosim", description="Run a co-simulation scenario.")
    p.add_argument("scenario", help="TOML scenario file")
    p.add_argument("--out", help="folder for result.csv and run.json")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter (instance.variable) or simulation.key")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    overrides = {}
    for item in a.set:
        if "=" not in item:
            p.error(f"--set {item!r}: expected NAME=VALUE")
        k, v = item.split("=", 1)
        overrides[k.strip()] = v.strip()
    try:
        sc = load_scenario(a.scenario, overrides)
        r = run_scenario(sc, out_dir=a.out, progress=False if a.no_progress else None)
    except ConfigurationError as e:
        for line in str(e).split("\n"):   # a scenario's mistakes: one line each
            print(f"error: {line}", file=sys.stderr)
        return 2
    except CosimError as e:
        print(f"run failed: {e}", file=sys.stderr)
        return 1
    m = r.metadata
    print(f"{len(r)} rows, {m['n_steps']} steps in {m['wall_time_s']:.2f} s "
          f"({m['us_per_step']:.1f} us per macro step)" + (f"; wrote {a.out}" if a.out else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
