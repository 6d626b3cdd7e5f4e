"""What watches a run, in libcosim's style: an Observer is called by the stepping loop at fixed
points (before and after each chunk of macro steps, and once at the end), never inside a step;
one that raises stops the run there. The master's own: a pending signal, the time limit, the
divergence guard, the progress bar. The recorded values themselves reach the recorders (and
through them the sinks: CSV, metrics) from the native loop at the record ticks (recorder.py):
a call per step from C into Python would cost the stepping its speed."""

import sys
import time as _time

from . import interrupt
from .errors import TimeLimitExceeded, fmt_time


class Observer:
    """The seam: override what you watch. k: ticks done, t: the time reached [s]."""

    def before_chunk(self, k, t):
        """Before macro steps k, k+1, ...; raise to stop the run at t."""

    def after_chunk(self, k, t):
        """After the chunk that ended at tick k (time t)."""

    def finished(self, k, t):
        """The last macro step is done (k = n_steps)."""


class SignalWatch(Observer):
    """SIGINT/SIGTERM (esoservo.cosim.interrupt): stop between two chunks, and at the end."""

    def __init__(self):
        self.pending = interrupt._pending

    def before_chunk(self, k, t):
        if self.pending[0] is not None:
            interrupt.check(t)

    def finished(self, k, t):
        interrupt.check(t)


class TimeLimit(Observer):
    """A run's wall-clock limit: TimeLimitExceeded at the first chunk boundary beyond it."""

    def __init__(self, start, limit):
        self.limit = limit
        self.deadline = start + float(limit)

    def before_chunk(self, k, t):
        if _time.perf_counter() > self.deadline:
            raise TimeLimitExceeded(
                f"the run exceeded its time limit of {self.limit!r} s (wall clock) at "
                f"t = {fmt_time(t)} s", time=t)


class GuardWatch(Observer):
    """The divergence guard (esoservo.cosim.guard) over the rows recorded so far."""

    def __init__(self, guard, recorder):
        self.guard, self.recorder = guard, recorder

    def after_chunk(self, k, t):
        self.guard.check(self.recorder, t)


class Progress(Observer):
    """The progress bar on stderr (at most 5 updates a second)."""

    def __init__(self, enabled, total):
        self.enabled = enabled
        self.total = total
        self.last = 0.0
        self.start = _time.perf_counter()

    def after_chunk(self, k, t):
        self.update(k, t)

    def finished(self, k, t):
        self.update(k, t, done=True)

    def update(self, k, t, done=False):
        if not self.enabled:
            return
        now = _time.perf_counter()
        if not done and now - self.last < 0.2:
            return
        self.last = now
        frac = k / self.total
        width = 30
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        eta = (now - self.start) * (1 - frac) / frac if frac > 0 else 0.0
        sys.stderr.write(f"\rcosim [{bar}] {frac * 100:5.1f}%  t={t:.6g} s  eta {eta:5.1f} s ")
        if done:
            sys.stderr.write("\n")
        sys.stderr.flush()
