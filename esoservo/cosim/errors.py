"""Exceptions raised by the co-simulation master, and the wording their messages share
(times as a user writes them, suggestions of the closest names)."""


class CosimError(RuntimeError):
    """An FMU call failed (status error, discard or fatal) or the run could not go on.

    Carries the instance name, the FMI call, the simulation time, the FMU's
    last log messages and, when raised out of `simulate`, the partial `result`.
    """

    def __init__(self, message, *, instance=None, call=None, time=None,
                 status=None, log=()):
        self.instance = instance
        self.call = call
        self.time = time
        self.status = status
        self.log = list(log)
        self.result = None  # set by simulate() to the partial Result
        text = message
        if self.log:
            text += "\n  last FMU log messages:\n" + "\n".join("    " + m for m in self.log)
        super().__init__(text)


class TimeLimitExceeded(CosimError):
    """The run took longer than its wall-clock limit (simulate(time_limit=...)); checked
    between chunks of macro steps, like a signal. `.result` is the partial Result."""


class ConfigurationError(ValueError):
    """The system or the run settings are inconsistent (found before anything runs)."""


class ScenarioError(ConfigurationError):
    """A scenario file is wrong: one line naming the file, the key and what is accepted."""


class OutputError(ConfigurationError):
    """An output folder or file cannot be used (a file, read-only, used by another run, ...)."""


class Interrupted(KeyboardInterrupt):
    """The run was stopped by SIGINT or SIGTERM between two chunks of macro steps.

    A KeyboardInterrupt, so code that stops on Ctrl-C stops on it too. `signum` is the
    signal, `time` the simulation time [s] reached; `result` the partial Result (set by
    simulate). exit_code follows the shell's convention 128 + signal number.
    """

    def __init__(self, signum, time=None):
        import signal
        self.signum = signum
        self.time = time
        self.result = None
        try:
            self.signal_name = signal.Signals(signum).name
        except ValueError:
            self.signal_name = f"signal {signum}"
        super().__init__(signum, time)   # args: so it pickles (a worker process raises it)

    def __str__(self):
        return self.message()

    @property
    def exit_code(self):
        return 128 + self.signum

    def message(self):
        where = "" if self.time is None else f" at t = {fmt_time(self.time)} s"
        return f"interrupted{where} ({self.signal_name})"


class DivergedError(CosimError):
    """The run left its limits or produced a non-finite Real (see esoservo.cosim.guard).

    Carries `variable`, `value`, `time` [s], `bounds` ((low, high) or None) and `reason`
    ("limits" or "non-finite"); `.result` is the partial result up to that row.
    """


def fmt_time(t):
    """A time [s] as a user writes it: 0.8842, not 0.8842000000000001."""
    if t is None:
        return "?"
    return f"{float(t):.12g}"


def closest_names(name, candidates, prefix=""):
    """'; did you mean ...?' with up to three names of `candidates` closest to `name` (one
    that differs only in case first and alone; otherwise difflib's ratio >= 0.6), or ''.
    `prefix` is put before each suggested name (e.g. "simulation.")."""
    import difflib
    candidates = list(candidates)
    lower = {c.lower(): c for c in candidates}
    if name.lower() in lower and lower[name.lower()] != name:
        close = [lower[name.lower()]]     # only the case differs: that one
    else:
        close = difflib.get_close_matches(name, candidates, n=3, cutoff=0.6)
    return f"; did you mean {', '.join(prefix + c for c in close[:3])}?" if close else ""
