"""What every command handler shares: UsageError (bad input from the command line), the exit
codes, the --set and --signal parsers, and `handle`, the one place where an error becomes one
line on stderr and an exit code (0, 1 failed run, 2 bad input, 128+signal), never a traceback."""
from __future__ import annotations

import signal
import sys

EXIT_FAILED, EXIT_BAD_INPUT = 1, 2


class UsageError(Exception):
    """Bad input from the command line: one line, no traceback."""


def parse_overrides(pairs) -> dict:
    out = {}
    for pair in pairs or ():
        name, sep, value = pair.partition("=")
        if not sep or "." not in name:
            raise UsageError(f"--set {pair!r}: expected instance.variable=value, "
                             f"e.g. --set plant.m=0.03 or --set simulation.stop_time=5")
        out[name.strip()] = value.strip()
    return out


def parse_signals(pairs) -> dict:
    out = {}
    for pair in pairs or ():
        name, sep, path = pair.partition("=")
        if not sep or not name.strip() or not path.strip():
            raise UsageError(f"--signal {pair!r}: expected NAME=FILE.csv, e.g. --signal U=voltage.csv")
        out[name.strip()] = path.strip()
    return out


def handle(handler, args) -> int:
    """Run one parsed command's handler; its exit status."""
    from esoservo.cosim import ConfigurationError, CosimError, Interrupted
    from esoservo.cosim.errors import DivergedError
    from esoservo.base.tempdirs import remove_all
    try:
        return handler(args) or 0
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
    except BrokenPipeError:
        # the reader of our output went away (`esoservo scenarios | head`): nothing to say to
        # it; stdout goes to /dev/null so that Python's flush at exit does not fail again
        # (the Python documentation's recipe, "Note on SIGPIPE")
        import os
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_FAILED
    finally:
        release_fmus()
        remove_all()


def release_fmus():
    """Free the FMUs esoservo.cosim.pool keeps loaded and remove their folders (never raises: it
    runs in a finally, after the command's own error was reported)."""
    from esoservo.cosim.pool import release_all
    try:
        release_all()
    except Exception:
        pass
