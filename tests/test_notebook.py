"""examples/quickstart.ipynb, the committed file, executed end to end by nbclient (the standard
notebook executor) on a Python kernel: every cell runs without error, draws what it should and
writes the files it says; the file is committed without outputs, so no stale result ships."""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat", reason="the notebook test needs nbformat (the test extra)")
nbclient = pytest.importorskip("nbclient", reason="the notebook test needs nbclient (the test extra)")

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
NOTEBOOK = EXAMPLES / "quickstart.ipynb"


def test_the_committed_notebook_has_no_outputs_to_go_stale():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert len(code) >= 8
    assert all(not c.outputs and c.execution_count is None for c in code)


def test_the_quickstart_notebook_runs_end_to_end(scenario_dir, tmp_path):
    """Run in a copy of examples/ inside the tests' project folder (the copied scenarios/ are
    ../scenarios from there, as in the checkout), with the session's FMUs as its ./fmus."""
    work = scenario_dir.parent / "examples"
    shutil.rmtree(work, ignore_errors=True)
    shutil.copytree(EXAMPLES, work, ignore=shutil.ignore_patterns("*.ipynb", "fmus", "out"))
    (work / "fmus").symlink_to(scenario_dir.parent / "fmus", target_is_directory=True)
    nb = nbformat.read(NOTEBOOK, as_version=4)        # the committed file itself
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(work)}})
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 4                                   # the four figures
    assert "<RunResult Case 1, OFCESO: 25001 rows x 9 columns, completed" in text
    assert "<TuneResult OFCESO: spec met" in text
    assert "8 of 8 points (8 ok)" in text
    error = re.search(r"max error after the settling time: (\S+) rad \(spec 0.002 rad\)", text)
    assert 0 < float(error.group(1)) <= 2e-3                 # the tuning meets its spec
    for folder in ("out/case1_ofceso", "out/tune/motor", "out/studies/observer_gain"):
        assert (work / folder / "report.html").stat().st_size > 3_000_000
    assert (work / "out" / "tune" / "motor" / "motor.toml").is_file()
    shutil.rmtree(work)
