"""Speed of the CSV text of recorded rows: our shortest round-trip formatter
(esoservo/cosim/native_csv.c) against CPython's own PyOS_double_to_string called from C for
every number (what the writer did before, compiled here from a few lines) and against
Python's repr (CsvSink.write_rows), on the same rows, side by side in one run.

The rows are case 2 OFCESO's first 20,000 recorded steps (10 columns) from a run of the
native builds (--seconds simulated), and random doubles of ordinary magnitudes. Prints
nanoseconds per number (best CPU time of --repeat), the ratios, and that the three texts are
the same bytes.

    python benchmarks/bench_csv.py [--seconds 4] [--repeat 7] [--quick]
"""
from __future__ import annotations

import argparse
import ctypes
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from esoservo.base import paths
from esoservo.runs.native_counterparts import use_native
from esoservo.base import cc
from esoservo.cosim import run_scenario
from esoservo.cosim.result import CsvSink, native_csv_rows
from esoservo.runs.workspace import load as load_scenario
from _our_fmus import current_fmus   # benchmarks/: the script's folder

# the writer as it was: one PyOS_double_to_string (David Gay's dtoa) per number
PYOS_WRITER = rb"""
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdint.h>
#include <string.h>
typedef char *(*to_string_fn)(double, char, int, int, int *);
typedef void (*free_fn)(void *);
static to_string_fn to_string;
static free_fn mem_free;
__attribute__((visibility("default"))) int pyos_init(void) {
    to_string = (to_string_fn)dlsym(RTLD_DEFAULT, "PyOS_double_to_string");
    mem_free = (free_fn)dlsym(RTLD_DEFAULT, "PyMem_Free");
    return to_string != NULL && mem_free != NULL;
}
__attribute__((visibility("default")))
int64_t pyos_rows(const double *data, int64_t rows, int64_t columns, char *out) {
    char *p = out;
    for (int64_t r = 0; r < rows; r++) {
        for (int64_t j = 0; j < columns; j++) {
            if (j) *p++ = ',';
            char *text = to_string(data[r * columns + j], 'r', 0, 2, NULL);
            size_t n = strlen(text);
            memcpy(p, text, n);
            p += n;
            mem_free(text);
        }
        *p++ = '\n';
    }
    return p - out;
}
"""


def case2_rows(seconds, project):
    shutil.copytree(paths.SCENARIOS, project / "scenarios")
    current_fmus(project / "fmus")   # ./fmus's (built there unless current), copied into the project
    scenario = use_native(load_scenario(project / "scenarios" / "case2_ofceso.toml",
                                        {"simulation.stop_time": repr(seconds)}))
    values = run_scenario(scenario, progress=False).values
    return np.column_stack([values[name] for name in values.dtype.names]).astype(np.float64)


def best(fn, repeat):
    times = []
    for _ in range(repeat):
        c0 = time.process_time()
        out = fn()
        times.append(time.process_time() - c0)
    return min(times), out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=4.0, help="simulated seconds of case 2")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--quick", action="store_true", help="a run of seconds (tests/test_benchmarks.py runs it): short runs, one round")
    args = ap.parse_args()
    if args.quick:
        args.seconds, args.repeat = 0.4, 1
    project = Path(tempfile.mkdtemp(prefix="bench-csv-"))
    try:
        rng = np.random.default_rng(1)
        blocks = {"case 2 OFCESO rows": case2_rows(args.seconds, project),
                  "random, 1e-12 .. 1e12": rng.normal(size=(20_000, 10))
                  * 10.0 ** rng.integers(-12, 12, size=(20_000, 10))}
        pyos = ctypes.PyDLL(cc.cached_shared_library("bench_pyos_writer", PYOS_WRITER,
                                                     libs=("-ldl",)))
        assert pyos.pyos_init()
        pyos.pyos_rows.restype = ctypes.c_int64
        ours = native_csv_rows()
        print(f"CSV text of recorded rows, ns per number (best CPU time of {args.repeat}); "
              f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        for label, block in blocks.items():
            block = np.ascontiguousarray(block)
            rows, cols = block.shape
            buf = ctypes.create_string_buffer(rows * (cols * CsvSink.VALUE_BYTES + 1))
            mask = (ctypes.c_uint8 * cols)()
            t_ours, n = best(lambda: ours(block.ctypes.data, rows, cols, mask, buf), args.repeat)
            text_ours = buf.raw[:n]
            t_pyos, n = best(lambda: pyos.pyos_rows(ctypes.c_void_p(block.ctypes.data),
                                                    ctypes.c_int64(rows), ctypes.c_int64(cols),
                                                    buf), args.repeat)
            text_pyos = buf.raw[:n]
            t_repr, text_repr = best(lambda: "".join(",".join(map(repr, r)) + "\n"
                                                     for r in block.tolist()).encode(),
                                     max(1, args.repeat // 3))
            per = 1e9 / block.size
            print(f"  {label} ({rows} x {cols}):")
            print(f"    ours (native_csv.c)             {t_ours * per:7.1f} ns")
            print(f"    PyOS_double_to_string from C    {t_pyos * per:7.1f} ns   "
                  f"/ ours = {t_pyos / t_ours:5.1f}")
            print(f"    Python repr (write_rows)        {t_repr * per:7.1f} ns   "
                  f"/ ours = {t_repr / t_ours:5.1f}")
            print(f"    the same bytes: {text_ours == text_pyos == text_repr}")
    finally:
        shutil.rmtree(project, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
