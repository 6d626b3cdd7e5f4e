"""Ctrl-C during `esoservo reproduce`: the running cases stop (each writes its partial result), no
other case starts, and the command exits 130 at once; a signal sent to the parent alone does the
same (the parent tells its workers)."""
import glob
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import REPO, SCENARIOS
from esoservo.build.python_fmi2 import build_all


@pytest.fixture(scope="module", autouse=True)
def fmus():
    # the FMUs beside the scenarios, built before: the test times the stop, not a build
    from esoservo.build import stamp
    stamp.build_all(SCENARIOS.parent / "fmus", versions=(2,), kinds=("python",))


def _started_cases(out):
    return glob.glob(str(out / "*" / ".result.npy.*.part"))


@pytest.mark.parametrize("whom", ["group", "parent"])
def test_ctrl_c_stops_the_running_cases_and_starts_no_other(tmp_path, whom):
    out = tmp_path / "paper"
    env = dict(os.environ, PYTHONPATH=str(REPO), TMPDIR=str(tmp_path))
    proc = subprocess.Popen([sys.executable, "-m", "esoservo.cli", "reproduce", "--scenarios",
                             str(SCENARIOS), "--out", str(out), "--stop-time", "40", "--jobs", "2"],
                            cwd=REPO, env=env, text=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)
    end = time.monotonic() + 120
    while len(_started_cases(out)) < 2 and time.monotonic() < end:
        time.sleep(0.05)
    assert len(_started_cases(out)) == 2, proc.poll()
    time.sleep(0.5)
    signalled = time.monotonic()
    if whom == "group":   # what a terminal's Ctrl-C does: the parent and its workers
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    took = time.monotonic() - signalled
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err, err
    # the two running cases wrote their partial results; no third one started (a case of 40 s
    # runs for several seconds: a started one leaves its folder)
    cases = sorted(Path(p).name for p in glob.glob(str(out / "case*")))
    assert len(cases) == 2, cases
    for case in cases:
        run = json.loads((out / case / "run.json").read_text())
        assert run["completed"] is False, case
    assert not (out / "run.json").exists()
    assert took < 15, took   # stopped, not one more case of 40 s run to its end
