"""Progress bars appear on a terminal only: not in pipes, CI or tests (esoservo.base.progress)."""
import io

from esoservo.base import progress as p


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_no_bar_in_a_pipe_or_under_pytest(monkeypatch):
    monkeypatch.delenv("ESOSERVO_PROGRESS", raising=False)
    assert not p.enabled(io.StringIO())
    assert not p.enabled(_Tty())          # PYTEST_CURRENT_TEST is set while a test runs
    monkeypatch.delenv("PYTEST_CURRENT_TEST")
    monkeypatch.delenv("CI", raising=False)
    assert p.enabled(_Tty()) and not p.enabled(io.StringIO())
    monkeypatch.setenv("CI", "true")
    assert not p.enabled(_Tty())


def test_a_drawn_bar_counts_and_a_silent_one_writes_nothing(monkeypatch):
    monkeypatch.setenv("ESOSERVO_PROGRESS", "1")
    tty = _Tty()
    with p.progress(total=3, desc="work", unit="run", stream=tty) as bar:
        for _ in range(3):
            bar.update(1)
    assert "work" in tty.getvalue() and "/3 [" in tty.getvalue() and bar.n == 3
    monkeypatch.setenv("ESOSERVO_PROGRESS", "0")
    quiet = _Tty()
    with p.progress(total=3, desc="work", stream=quiet) as bar:
        bar.update(3)
    assert quiet.getvalue() == "" and bar.n == 3
