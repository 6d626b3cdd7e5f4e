"""The result writers: CsvSink.write (C, native_csv.c) writes the text of the Python
formatter (write_rows: repr of each float, integers for integer and boolean columns)."""
from __future__ import annotations

import math
import struct

import numpy as np

from esoservo.cosim.result import CsvSink, read_csv

SPECIAL = [0.0, -0.0, 1.0, -1.5, 0.1, 1 / 3, 1e16, 1e15 + 0.5, 9007199254740993.0, 1e22, 1e-4,
           9.999999999999999e-05, 1e-5, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
           math.inf, -math.inf, math.nan, 123456789.125, 2.0 ** -1074, 2.0 ** 60, 0.30000000000000004]


def _texts(tmp_path, block, kinds):
    out = []
    for name, write in (("c", lambda s, b: s.write(b)), ("py", lambda s, b: s.write_rows(b.tolist()))):
        sink = CsvSink(tmp_path / f"{name}.csv")
        sink.open(["time"] + [f"x{j}" for j in range(1, block.shape[1])], kinds)
        for start in range(0, len(block), 700):
            write(sink, block[start:start + 700])
        info = sink.finish()
        out.append(((tmp_path / f"{name}.csv").read_bytes(), info))
    return out


def test_c_csv_text_is_pythons_repr(tmp_path):
    rng = np.random.default_rng(16)
    bits = rng.integers(0, 2 ** 63, size=3000, dtype=np.uint64) * np.uint64(2) + \
        rng.integers(0, 2, size=3000, dtype=np.uint64)
    random_doubles = [struct.unpack("<d", struct.pack("<Q", int(b)))[0] for b in bits]
    values = np.array(SPECIAL * 20 + random_doubles + list(rng.normal(size=2000) * 1e-3))
    values = values[: len(values) // 4 * 4]
    block = values.reshape(-1, 4)
    (c, c_info), (py, py_info) = _texts(tmp_path, block, ["f"] * 4)
    assert c == py and c_info == py_info
    back = read_csv(tmp_path / "c.csv")
    assert back.values["x3"].tobytes() == block[:, 3].tobytes() or np.isnan(block[:, 3]).any()


def test_integer_and_boolean_columns_are_integers(tmp_path):
    block = np.array([[0.0, 3.0, 1.0, -0.0], [0.5, -(2.0 ** 62), 0.0, 2.0 ** 63],
                      [1.0, 2.0 ** 53, 1.0, -1e19]])
    (c, _), (py, _) = _texts(tmp_path, block, ["f", "i", "b", "i"])
    assert c == py
    assert c.splitlines()[1:] == [b"0.0,3,1,0", b"0.5,-4611686018427387904,0,9223372036854775808",
                                  b"1.0,9007199254740992,1,-10000000000000000000"]


def test_npy_result_is_the_results_array_bit_for_bit(tmp_path):
    from test_cosim_master import build_all
    from esoservo.cosim import System, run_scenario, simulate
    from esoservo.cosim.result import NpySink
    (tmp_path / "fmus").mkdir()
    fmus = build_all(tmp_path / "fmus")
    s = System()
    s.add("ramp", fmus["ramp"], parameters={"slope": 0.3})
    s.add("integ", fmus["integrator"])
    s.connect("ramp.y", "integ.u", factor=1 / 3)
    s.connect("ramp.n", "integ.k_in")
    s.connect("ramp.odd", "integ.b_in")
    record = ["integ.x", "integ.k_out", "integ.b_out", "ramp.y"]
    sink = NpySink(tmp_path / "r.npy")
    kept = simulate(s, 2.0, 1e-3, record=record, sinks=[sink], progress=False)
    info = sink.finish()
    loaded = np.load(tmp_path / "r.npy")
    assert loaded.dtype == kept.values.dtype and loaded.dtype["integ.b_out"] == np.bool_
    assert loaded.tobytes() == kept.values.tobytes() and len(loaded) == 2001 == info["rows"]
    # the last step (tick 1999) got ramp.n = 2000 (even) from ramp, stepped before it
    assert loaded["integ.k_out"][-1] == 2000 and not loaded["integ.b_out"][-1]
    assert loaded["integ.b_out"][-2]
    assert info["bytes"] == (tmp_path / "r.npy").stat().st_size


def test_an_unknown_result_extension_is_one_line(tmp_path):
    import pytest
    from esoservo.cosim import ConfigurationError
    from esoservo.cosim.result import result_sink
    with pytest.raises(ConfigurationError, match=r"unknown format \.parquet; accepted: \.csv, \.npy"):
        result_sink(tmp_path / "result.parquet")
