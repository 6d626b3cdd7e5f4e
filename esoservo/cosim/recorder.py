"""What a run leaves: the recorded rows (filled at the record ticks, handed to the sinks in blocks,
kept in memory or not), the output's size and the memory check before a run, and the Result
with its metadata."""

import datetime
import os
import time as _time

import numpy as np

from .errors import ConfigurationError
from .result import CsvSink, Result
from .values import value_class
from .version import VERSION


class Recorder:
    """Fills float64 rows at the record ticks and hands them to the sinks in blocks.

    keep=True: one table of all rows (the in-memory Result), blocks are views of it;
    keep=False: a buffer of BLOCK_ROWS rows, reused, so memory does not grow with the run.
    """

    BLOCK_ROWS = CsvSink.BLOCK_ROWS

    def __init__(self, grid, columns, sinks=(), keep=True):
        self.grid = grid
        self.sources = []      # (ctypes array, index) per recorded column but time
        self.sinks = list(sinks)
        self.keep = keep
        size = grid.n_rows if keep else min(grid.n_rows, self.BLOCK_ROWS)
        self.data = np.zeros((size, columns))
        self.rows = 0          # rows taken in all
        self.fill = 0          # rows in self.data
        self.flushed = 0       # rows of self.data already given to the sinks
        self.last_tick = None
        self.sink_time = 0.0   # seconds spent in the sinks (not the master's step time)
        self.next_tick = 0
        self.guard = None      # esoservo.cosim.guard.Guard: checks each block before the sinks get it

    def take(self, k):
        # grid.time(k) and grid.next_record_tick(k) written out: this runs once per row
        g = self.grid
        n = g.n_steps
        row = self.data[self.fill]
        row[0] = g.start_time + k * g.step_size if k != n else g.stop_time
        if self.sources:
            row[1:] = [a[i] for a, i in self.sources]
        self.fill += 1
        self.rows += 1
        self.last_tick = k
        following = k + g.record_every - k % g.record_every
        self.next_tick = following if following < n else (n if k < n else -1)
        if self.fill - self.flushed == self.BLOCK_ROWS:
            self.flush()

    def flush_until(self, time):
        """Flush the rows not given to the sinks yet up to `time` [s] (None: all)."""
        if time is not None:
            times = self.data[self.flushed:self.fill, 0]
            self.fill = self.flushed + int(np.searchsorted(times, time, side="right"))
        self.flush()

    def flush(self):
        if self.guard is not None:
            self.guard.scan(self)   # DivergedError: the rows end at the offending one
        if self.fill > self.flushed and self.sinks:
            t0 = _time.perf_counter()
            block = self.data[self.flushed:self.fill]
            for sink in self.sinks:
                sink.write(block)
            self.sink_time += _time.perf_counter() - t0
        if self.keep:
            self.flushed = self.fill
        else:
            self.fill = self.flushed = 0
        if self.guard is not None:
            self.guard.checked = self.fill


VALUE_KINDS = {"float": "f", "int": "i", "bool": "b"}   # sink column kind of each value class
_CSV_WIDTH = {"f": 20, "i": 12, "b": 2}   # typical characters per value, with the comma


def output_size(grid, kinds):
    """(rows, columns, CSV bytes, bytes in memory with keep=True) of a run's recording;
    kinds as for the sinks ("f", "i", "b"), time included. The CSV size is an estimate."""
    rows, cols = grid.n_rows, len(kinds)
    return rows, cols, rows * sum(_CSV_WIDTH[k] for k in kinds), 2 * 8 * rows * cols


def available_memory():
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def memory_text(grid, cols, available=None):
    need = output_size(grid, ["f"] * cols)[3]
    have = "" if available is None else f", more than the {available / 1e6:,.0f} MB available"
    return (f"recording {grid.n_rows:,} rows x {cols} columns in memory needs about "
            f"{need / 1e6:,.0f} MB{have}; record fewer variables, a longer output_interval, "
            "or stream to a file (keep=False with a sink, as the command line does)")


def check_memory(grid, cols):
    need = output_size(grid, ["f"] * cols)[3]
    available = available_memory()
    if available is not None and need > available:
        raise ConfigurationError(memory_text(grid, cols, available))


def numeric(system, ref):
    try:
        return value_class(system.variable(ref)[1].type) in VALUE_KINDS
    except ConfigurationError:
        return False


def run_result(rec, meta, system, record, wall0, loop_time, steps):
    fields = [("time", np.float64)]
    for ref in record:
        _, var = system.variable(ref)
        cls = value_class(var.type)
        fields.append((ref, {"float": np.float64, "int": np.int64, "bool": np.bool_}[cls]))
    rows = rec.rows if rec is not None else 0
    kept = rec.fill if rec is not None and rec.keep else 0
    dtype = np.dtype(fields)
    if kept and all(t == np.float64 for _, t in fields):
        # every column a float64: the recorder's rows are the table already (a view, no copy)
        values = rec.data[:kept].view(dtype)[:, 0]
    else:
        values = np.zeros(kept, dtype=dtype)
        for j, (name, _) in enumerate(fields):
            values[name] = rec.data[:kept, j]
    sink_time = rec.sink_time if rec is not None else 0.0
    meta["wall_time_s"] = _time.perf_counter() - wall0
    meta["recorded_rows"] = rows
    meta["output_time_s"] = sink_time
    if meta.get("completed"):
        meta["completed_steps"] = steps
        # the master's own time per step: what the sinks (writing the CSV) took is not in it
        meta["us_per_step"] = 1e6 * max(loop_time - sink_time, 0.0) / steps if steps else None
    else:
        # the last recorded tick: how far the run is known to have come
        meta["completed_steps"] = None if rows == 0 else rec.last_tick
    meta.setdefault("error", None)
    return Result(values, meta)


def run_metadata(system, grid, alg, order, record):
    inst = {}
    for n in order:
        spec = system.instances[n]
        md = spec.model_description
        inst[n] = {
            "fmu": os.path.abspath(spec.fmu_path),
            "guid": md.guid,
            "fmi_version": md.fmiVersion,
            "model_name": md.modelName,
            "generation_tool": md.generationTool,
            "parameters": dict(spec.parameters),
            "step_multiple": spec.step_multiple,
        }
    return {
        "cosim_version": VERSION,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "instances": inst,
        "signals": {n: spec.metadata() for n, spec in system.signals.items()},
        "connections": [{"from": c.src, "to": c.dst, "factor": c.factor, "offset": c.offset}
                        for c in system.connections],
        "start_time": grid.start_time,
        "stop_time": grid.stop_time,
        "step_size": grid.step_size,
        "output_interval": grid.output_interval,
        "n_steps": grid.n_steps,
        "algorithm": alg,
        "order": list(order),
        "record": list(record),
        "completed": False,
        "error": None,
    }
