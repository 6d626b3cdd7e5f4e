"""SIGINT and SIGTERM during a run: a flag the master checks between chunks of macro steps.

Python delivers a signal to the main thread between two bytecodes, often inside the Python
code of a pythonfmu FMU; an exception raised there kills the FMU instance (pythonfmu turns
it into fmi2Fatal). So while a run is `deferred()`, the handler only records the signal;
the master raises `Interrupted` at the next chunk boundary (esoservo.cosim.master: `check`), where
nothing of an FMU is on the stack. The same signal a second time before that stops at once.

Outside a run (the command line installs the handlers for its whole life with `install()`)
the handler raises `Interrupted` at once, so `finally` clauses and atexit hooks run on
SIGTERM too (Python's default for SIGTERM ends the process without them).
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

from .errors import Interrupted

SIGNALS = (signal.SIGINT, signal.SIGTERM)
_pending = [None]        # the signal number recorded while deferred, else None
_depth = [0]             # nesting of deferred()
_installed = [False]     # install() was called: handlers stay for the process


def _handler(signum, frame):
    if _depth[0] > 0:
        if _pending[0] is None:
            _pending[0] = signum
            return
        if _pending[0] != signum:
            return    # another signal (e.g. SIGTERM passed on by a parent after Ctrl-C): one stop
    _pending[0] = None
    raise Interrupted(signum)


def install() -> None:
    """Our handlers for SIGINT and SIGTERM for the rest of the process (command line)."""
    for s in SIGNALS:
        signal.signal(s, _handler)
    _installed[0] = True


@contextmanager
def installed():
    """install() for the duration (a command line's main); the previous handlers after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in SIGNALS}
    was = _installed[0]
    install()
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        _installed[0] = was


def pending():
    """The recorded signal number, or None."""
    return _pending[0]


def check(time=None) -> None:
    """Raise Interrupted(signal, time) if a signal was recorded (and forget it)."""
    signum = _pending[0]
    if signum is not None:
        _pending[0] = None
        raise Interrupted(signum, time)


def _ours_to_take(s, current) -> bool:
    default = signal.default_int_handler if s == signal.SIGINT else signal.SIG_DFL
    return current is default or current is _handler


@contextmanager
def deferred():
    """Within: SIGINT/SIGTERM only set the flag. Without install(), our handlers replace the
    default ones for the duration (a handler of the caller's own is left alone; off the
    main thread nothing changes). A signal still pending at the outermost exit is raised
    there as Interrupted (time unknown: None)."""
    previous = {}
    if (_depth[0] == 0 and not _installed[0]
            and threading.current_thread() is threading.main_thread()):
        for s in SIGNALS:
            current = signal.getsignal(s)
            if _ours_to_take(s, current):
                previous[s] = current
                signal.signal(s, _handler)
    _depth[0] += 1
    try:
        yield
    except BaseException:
        if _depth[0] == 1:
            _pending[0] = None   # the run ends with this exception; do not stop the next one
        raise
    finally:
        _depth[0] -= 1
        for s, handler in previous.items():
            signal.signal(s, handler)
    if _depth[0] == 0:
        check()
