"""benchmarks/mutation.py --quick: universalmutator's mutants of runs/metrics.window_start (the
one window rule), each against tests/test_boundaries_py.py: every one is killed. Skipped where
the `mutation` extra (universalmutator) is not installed."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def test_the_mutation_tool_kills_the_quick_mutants():
    if shutil.which("mutate", path=str(Path(sys.executable).parent)) is None:
        pytest.skip("universalmutator is not installed (pip install -e .[mutation])")
    r = subprocess.run([sys.executable, str(REPO / "benchmarks" / "mutation.py"), "--quick"], cwd=REPO,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    score = json.loads(r.stdout.strip().splitlines()[-1])
    assert score["total"] >= 2 and score["killed"] == score["total"], r.stdout
    assert (REPO / "esoservo" / "runs" / "metrics.py").read_text().count('side="left"') == 1   # restored
