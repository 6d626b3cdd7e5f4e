"""Progress bars for long work (run, reproduce, tune, study), on a terminal only.

tqdm draws them on stderr when stderr is a terminal and no CI is set; in pipes, CI and tests
nothing is drawn and nothing else changes. ESOSERVO_PROGRESS=1 / 0 forces them on / off.

    with progress(total=196, desc="tune: screening", unit="gain set") as bar:
        for ...: bar.update(1)
"""
from __future__ import annotations

import os
import sys


def enabled(stream=None) -> bool:
    """Whether bars are drawn on `stream` (default stderr)."""
    forced = os.environ.get("ESOSERVO_PROGRESS")
    if forced in ("0", "1"):
        return forced == "1"
    stream = sys.stderr if stream is None else stream
    if os.environ.get("CI") or "PYTEST_CURRENT_TEST" in os.environ:
        return False
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class _Silent:
    """The bar where none is drawn: every call does nothing."""
    n = 0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def update(self, n=1):
        self.n += n

    def set_postfix_str(self, s="", refresh=True):
        pass

    def write(self, s):
        print(s, file=sys.stderr)

    def close(self):
        pass


def progress(total=None, desc: str = "", unit: str = "it", stream=None):
    """A tqdm bar on stderr where `enabled()`, else a silent stand-in with the same calls
    (update, set_postfix_str, write, close; a context manager)."""
    stream = sys.stderr if stream is None else stream
    if not enabled(stream):
        return _Silent()
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit=unit, file=stream, leave=False, dynamic_ncols=True)
