"""The mutation command (benchmarks/mutation.py, README "Tests") runs and scores, with the
field's tools: mutmut on a small Python module, universalmutator on a sample of a C file of the
layer. Slow (a minute or two) and needs the `mutation` extra (pip install -e .[mutation]):
skipped without it. The scores themselves (hours) are the README's; here the command's modes
are kept working, and a module whose every mutant the tests kill must score 100 %."""
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SCRIPT = REPO / "benchmarks" / "mutation.py"
BIN = Path(sys.executable).parent
SCORE = re.compile(r"killed / non-equivalent mutants = (\d+) / (\d+)")

pytestmark = pytest.mark.slow


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=REPO, capture_output=True, text=True,
                          timeout=3600)


@pytest.mark.skipif(not (BIN / "mutmut").exists(), reason="mutmut not installed: pip install -e .[mutation]")
def test_mutmut_scores_the_law_registry_at_100_percent():
    done = _run("python", "esoservo/tune/laws/__init__.py", "tests/test_mutants_laws.py")
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    killed, total = map(int, SCORE.search(done.stdout).groups())
    assert total >= 10 and killed == total, done.stdout[-2000:]


@pytest.mark.skipif(not (BIN / "mutate").exists(), reason="universalmutator not installed: pip install -e .[mutation]")
def test_universalmutator_scores_a_sample_of_the_saved_state_functions():
    done = _run("c", "esoservo/fmi_layer/c/fmu_states.c", "tests/test_mutants_c.py", "--limit", "4",
                "-k", "state")
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    killed, total = map(int, SCORE.search(done.stdout).groups())
    assert "sample 4 of" in done.stdout and total >= 1 and killed == total, done.stdout[-2000:]
