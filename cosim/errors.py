"""Exceptions raised by the co-simulation master."""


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


class ConfigurationError(ValueError):
    """The system or the run settings are inconsistent (found before anything runs)."""


class ScenarioError(ConfigurationError):
    """A scenario file is wrong: one line naming the file, the key and what is accepted."""


class DivergedError(CosimError):
    """The run left its limits or produced a non-finite Real (see cosim.guard).

    Carries `variable`, `value`, `time` [s], `bounds` ((low, high) or None) and `reason`
    ("limits" or "non-finite"); `.result` is the partial result up to that row.
    """


def fmt_time(t):
    """A time [s] as a user writes it: 0.8842, not 0.8842000000000001."""
    if t is None:
        return "?"
    return f"{float(t):.12g}"
