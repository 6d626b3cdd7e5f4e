"""The communication points of a run: an integer tick grid, time(k) = start_time + k*step_size."""

import math

from .errors import ConfigurationError, fmt_time

MAX_STEPS = 2 ** 53   # beyond, k*step_size is no longer exact in a double


def _multiple(x, step, what):
    """x / step as an integer, or ConfigurationError if x is not a multiple within 1e-9."""
    ratio = x / step
    if not math.isfinite(ratio) or ratio > MAX_STEPS:
        raise ConfigurationError(
            f"{what} = {fmt_time(x)} s is {ratio:.6g} steps of step_size = {fmt_time(step)} s; "
            f"accepted: at most "
            f"2**53 steps (a longer step or a shorter run)")
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * n:
        raise ConfigurationError(
            f"{what} = {fmt_time(x)} s is not an integer multiple of step_size = "
            f"{fmt_time(step)} s ({ratio:.6g} steps); choose a step that divides it")
    return n


class TickGrid:
    """Communication points on an integer grid: time(k) = start_time + k*step_size.

    No float accumulates: time(n_steps) is exactly stop_time.
    """

    def __init__(self, start_time, stop_time, step_size, output_interval=None):
        for label, x in (("start_time", start_time), ("stop_time", stop_time),
                         ("step_size", step_size)):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise ConfigurationError(f"{label} must be a finite number, got {x!r}")
        if step_size <= 0:
            raise ConfigurationError(f"step_size must be > 0, got {step_size!r}")
        if stop_time <= start_time:
            raise ConfigurationError(
                f"stop_time = {fmt_time(stop_time)} s must be greater than start_time = "
                f"{fmt_time(start_time)} s")
        self.start_time = float(start_time)
        self.stop_time = float(stop_time)
        self.step_size = float(step_size)
        self.n_steps = _multiple(self.stop_time - self.start_time, self.step_size,
                                 "stop_time - start_time")
        if output_interval is None:
            self.record_every = 1
        else:
            if (isinstance(output_interval, bool) or not isinstance(output_interval, (int, float))
                    or not output_interval > 0):
                raise ConfigurationError(f"output_interval must be > 0, got {output_interval!r}")
            self.record_every = _multiple(float(output_interval), self.step_size, "output_interval")
        self.output_interval = self.record_every * self.step_size
        # every communication point must be a distinct double
        span = max(abs(self.start_time), abs(self.stop_time))
        if self.step_size <= 4 * math.ulp(span):
            raise ConfigurationError(
                f"step_size = {step_size!r} is below the resolution of the times around "
                f"{span!r} s (spacing of doubles {math.ulp(span)!r}); accepted: step_size > "
                f"{4 * math.ulp(span)!r} or times nearer 0")

    @property
    def n_rows(self):
        """Number of recorded rows: record_ticks() without building the list."""
        return self.n_steps // self.record_every + 1 + (1 if self.n_steps % self.record_every else 0)

    def next_record_tick(self, k):
        """The record tick after tick k, or -1 after the last one."""
        if k >= self.n_steps:
            return -1
        return min(k + self.record_every - k % self.record_every, self.n_steps)

    def time(self, k):
        return self.stop_time if k == self.n_steps else self.start_time + k * self.step_size

    def record_ticks(self):
        """Ticks where values are recorded: 0, every record_every, and the last one."""
        ticks = list(range(0, self.n_steps + 1, self.record_every))
        if ticks[-1] != self.n_steps:
            ticks.append(self.n_steps)
        return ticks
