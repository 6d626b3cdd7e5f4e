"""`esoservo plot` reads what reproduce writes (result.npy) as it reads a run's result.csv, and
refuses a file that is neither in one line."""
import subprocess
import sys

import numpy as np

from conftest import REPO
from esoservo.cosim.result import NpySink, Result
from esoservo.runs.figures import read_result


def _npy(path, n=200):
    sink = NpySink(path)
    sink.open(["time", "controller.z1"], ["f", "f"])
    t = np.linspace(0.0, 1.0, n)
    sink.write(np.column_stack([t, np.sin(t)]))
    sink.finish()
    return t


def test_read_result_takes_npy_and_csv_alike(tmp_path):
    t = _npy(tmp_path / "result.npy")
    npy = read_result(tmp_path / "result.npy")
    assert npy.names == ["controller.z1"]
    assert np.array_equal(npy.time, t) and np.array_equal(npy["controller.z1"], np.sin(t))
    Result(npy.values).to_csv(tmp_path / "result.csv")
    csv = read_result(tmp_path / "result.csv")     # the same rows through the CSV reader
    assert np.array_equal(csv.time, t) and np.array_equal(csv["controller.z1"], np.sin(t))


def _plot(*args):
    done = subprocess.run([sys.executable, "-m", "esoservo.cli", "plot", *map(str, args)],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    return done.returncode, done.stderr


def test_plot_draws_a_npy_result_and_refuses_a_file_that_is_none(tmp_path):
    _npy(tmp_path / "result.npy")
    rc, err = _plot(tmp_path / "result.npy", "controller.z1", "-o", tmp_path / "z1.png")
    assert rc == 0, err
    assert (tmp_path / "z1.png").read_bytes()[:4] == b"\x89PNG"
    (tmp_path / "bad.npy").write_text("time,x\n0,1\n")
    rc, err = _plot(tmp_path / "bad.npy")
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err
    assert "bad.npy: not a NumPy .npy result" in lines[0]
