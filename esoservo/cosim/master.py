"""Fixed-step co-simulation master: Gauss-Seidel or Jacobi, multi-rate, on an integer tick grid.

A macro step is one base step from t_k to t_{k+1}, t_k = start_time + k*step_size
computed from the integer k. An instance with step_multiple m steps at ticks
k % m == 0 over m*step_size; its outputs are fetched ("published") in the macro step
where that step ends, and held in between (zero-order hold for faster consumers).

Gauss-Seidel: for each instance in `order`: set its inputs from the published outputs
(already updated in this macro step for instances earlier in the order), step, publish.
Jacobi: set every instance's inputs from the outputs published at t_k, then step all,
then publish all.
"""

import datetime
import math
import os
import sys
import time as _time
import warnings
from typing import NamedTuple

import numpy as np

from . import interrupt
from .errors import ConfigurationError, CosimError, DivergedError, TimeLimitExceeded, fmt_time
from .instance import Instance
from .values import value_class
from .grid import TickGrid
from .guard import Guard, check_limits
from .loop import NativeLoop, no_step
from .loop import library as native_loop
from .result import CsvSink, Result
from .settings import algorithm_name, check_order, record_problems, step_multiple_problems
from .version import VERSION

INIT_PASSES = 20      # bound on the output -> input propagation during initialization
_CHUNK = 1000         # ticks between progress updates and checks for a signal


class _Entry(NamedTuple):
    """What the loop does for one instance (an FMU or a signal table) in a macro step."""
    inst: object       # esoservo.cosim.instance.Instance or esoservo.cosim.signals.SignalInstance
    m: int             # step_multiple: it steps at ticks k % m == 0 ...
    hm: float          # ... over m * step_size seconds
    plain: list        # (dst array, index, src array, index): input = published output
    scaled: list       # (dst, di, src, si, factor, offset): input = factor * output + offset
    setters: list      # esoservo.cosim.instance.Port per FMI type of its connected inputs (Port.set)
    getters: list      # Port per FMI type of what it publishes (Port.get)
    step: object       # Instance.stepper(): step(t, h, 1) -> status
    call: str          # "fmi2DoStep" / "fmi3DoStep", named in errors


class _Plan:
    """Precomputed per-instance call lists for the macro step loop.

    entries: one _Entry per instance, in stepping order (signals last). loop: what the
    native loop (esoservo.cosim.loop) runs: the entries (Gauss-Seidel) or _jacobi_entries of them.
    """

    def __init__(self, system, order, record, instances, grid, algorithm):
        self.instances = instances
        inputs = {n: [] for n in order}     # connected inputs per instance (variables)
        pubs = {n: [] for n in order}       # connected outputs + recorded variables
        for c in system.connections:
            s_spec, s_var = system.variable(c.src)
            d_spec, d_var = system.variable(c.dst)
            if s_var not in pubs[s_spec.name]:
                pubs[s_spec.name].append(s_var)
            inputs[d_spec.name].append(d_var)
        for ref in record:
            spec, var = system.variable(ref)
            if var not in pubs[spec.name]:
                pubs[spec.name].append(var)

        in_pos, pub_pos, in_ports, pub_ports = {}, {}, {}, {}
        for n in order:
            inst = instances[n]
            in_ports[n] = inst.port(inputs[n]) if inputs[n] else []
            pub_ports[n] = inst.port(pubs[n]) if pubs[n] else []
            for ports, vars_, pos in ((in_ports[n], inputs[n], in_pos),
                                      (pub_ports[n], pubs[n], pub_pos)):
                for port in ports:
                    for j, i in enumerate(port.indices):
                        pos[(n, vars_[i].name)] = (port.values, j)

        copies = {n: ([], []) for n in order}
        for c in system.connections:
            si_n, si_v = c.src.split(".", 1)
            di_n, di_v = c.dst.split(".", 1)
            src, si = pub_pos[(si_n, si_v)]
            dst, di = in_pos[(di_n, di_v)]
            if c.factor == 1.0 and c.offset == 0.0:
                copies[di_n][0].append((dst, di, src, si))
            else:
                copies[di_n][1].append((dst, di, src, si, c.factor, c.offset))

        self.entries = []
        for n in order:
            inst = instances[n]
            m = (system.instances.get(n) or system.signals[n]).step_multiple
            self.entries.append(_Entry(
                inst, m, m * grid.step_size, copies[n][0], copies[n][1],
                in_ports[n], pub_ports[n],
                inst.stepper(), inst.step_call))
        self.loop = self.entries if algorithm == "gauss-seidel" else _jacobi_entries(self.entries)
        self.record = [pub_pos[tuple(ref.split(".", 1))] for ref in record]
        self.pub_pos = pub_pos
        self.pub_arrays = [p.values for n in order for p in pub_ports[n]]

    def snapshot(self):
        return [list(a) for a in self.pub_arrays]

    def read_all(self, t):
        """Fetch every published variable (initial outputs, before the first pass)."""
        for e in self.entries:
            _publish(e, t)

    def exchange(self, t):
        """One Gauss-Seidel pass without stepping: set inputs, read outputs (initialization)."""
        for e in self.entries:
            _transfer(e, t)
            _publish(e, t)


def _transfer(e, t):
    """The entry's inputs from the published outputs (slow path: the loop has it inline)."""
    for dst, di, src, si in e.plain:
        dst[di] = src[si]
    for dst, di, src, si, f, o in e.scaled:
        dst[di] = src[si] * f + o
    for p in e.setters:
        st = p.set()
        if st > 1:
            raise e.inst.fail(p.set_name, st, time=t)


def _publish(e, t):
    for p in e.getters:
        st = p.get()
        if st > 1:
            raise e.inst.fail(p.get_name, st, time=t)


def _jacobi_entries(entries):
    """Jacobi as a Gauss-Seidel pass over split entries: first each instance's input
    transfer and step, without its output fetch, then each one's output fetch alone. Only
    the fetch changes the published outputs, so every input comes from the outputs at t_k
    (as if all inputs were set before any step), and one loop serves both algorithms."""
    return ([e._replace(getters=[]) for e in entries]
            + [e._replace(plain=[], scaled=[], setters=[], step=no_step) for e in entries])


class _Recorder:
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


class _Progress:
    def __init__(self, enabled, total):
        self.enabled = enabled
        self.total = total
        self.last = 0.0
        self.start = _time.perf_counter()

    def update(self, k, t, done=False):
        if not self.enabled:
            return
        now = _time.perf_counter()
        if not done and now - self.last < 0.2:
            return
        self.last = now
        frac = k / self.total
        width = 30
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        eta = (now - self.start) * (1 - frac) / frac if frac > 0 else 0.0
        sys.stderr.write(f"\rcosim [{bar}] {frac * 100:5.1f}%  t={t:.6g} s  eta {eta:5.1f} s ")
        if done:
            sys.stderr.write("\n")
        sys.stderr.flush()


def simulate(system, stop_time, step_size, *, start_time=0.0, algorithm="gauss-seidel",
             order=None, record=(), output_interval=None, progress=None, tolerance=None,
             log_size=20, logging_on=False, metadata=None, sinks=(), keep=True,
             time_limit=None, limits=None):
    """Co-simulate `system` from start_time to stop_time with base step `step_size` [s].

    algorithm: "gauss-seidel" (default) or "jacobi". order: instance names in stepping
    order (default: the order they were added). record: "instance.variable" names,
    recorded at start_time and every `output_interval` seconds (default: every step).
    progress: None shows a bar on stderr when it is a TTY, True always, False never.
    tolerance: passed to the FMUs' setup. log_size: FMU log messages kept per instance.
    metadata: extra entries for Result.metadata. limits: {"instance.variable": (low, high)};
    leaving them, or any connected/recorded Real becoming non-finite, stops the run with
    DivergedError (esoservo.cosim.guard; limited variables are added to `record`).
    Signal tables (system.signals) are stepped after every FMU: see esoservo.cosim.signals.
    sinks: objects with open(columns, kinds) (called once the settings are checked, before
    any FMU is loaded) and write(block) (2-D float64 rows, time first) that receive the
    recorded rows in blocks during the run (e.g. esoservo.cosim.result.CsvSink). A sink with
    an attribute `samples` (a list of "instance.variable" names) gets instead the rows of
    every macro step of those of its names that the system has, whatever is recorded
    (e.g. esoservo.runs.metrics.MetricsSink: metrics on every sample). keep: also keep
    every row in memory for the returned Result (False: its values have no rows and
    memory stays flat for any run length; metadata["recorded_rows"] says how many).
    time_limit: wall-clock seconds for the run; beyond, TimeLimitExceeded (with the
    partial result) at the next chunk boundary.

    SIGINT/SIGTERM during the run stop it between two chunks of steps with
    esoservo.cosim.Interrupted (see esoservo.cosim.interrupt). Returns a Result. On failure (CosimError,
    Interrupted, ...) the exception is re-raised with `.result` set to the partial
    Result; every instance is freed.
    """
    run = _Run(system, stop_time, step_size, start_time, algorithm, order, record,
               output_interval, progress, keep, time_limit, limits, metadata)
    with interrupt.deferred():
        try:
            run.initialize(sinks, tolerance, log_size, logging_on)
            run.step_to_the_end()
            run.finish()
        except BaseException as e:
            err = run.failed(e)
            if err is e:
                raise
            raise err from e
        finally:
            for inst in run.instances.values():
                inst.close()
    return run.result()


class _Run:
    """One run of `simulate`: checked (the constructor: nothing runs yet), initialize,
    step_to_the_end, finish; on an exception, failed(e) gives what to raise."""

    def __init__(self, system, stop_time, step_size, start_time, algorithm, order, record,
                 output_interval, progress, keep, time_limit, limits, metadata):
        system.check()
        self.system = system
        self.grid = grid = TickGrid(start_time, stop_time, step_size, output_interval)
        self.algorithm = algorithm_name(algorithm)
        self.order = check_order(system, order)
        for name, line in step_multiple_problems(system, grid):
            raise ConfigurationError(f"instance '{name}': {line}")
        self.limits = check_limits(system, limits)
        self.record = list(record) + [ref for ref in self.limits if ref not in record]
        for line in record_problems(system, self.record):
            raise ConfigurationError(f"record: {line}")
        if time_limit is not None and (isinstance(time_limit, bool) or not isinstance(
                time_limit, (int, float)) or not time_limit > 0):
            raise ConfigurationError(f"time_limit must be a number of seconds > 0, got {time_limit!r}")
        self.time_limit = time_limit
        self.kinds = ["f"] + [VALUE_KINDS[value_class(system.variable(r)[1].type)] for r in self.record]
        self.keep = keep
        if keep:
            _check_memory(grid, len(self.kinds))
        self.show = (sys.stderr.isatty() and grid.n_steps >= 10 * _CHUNK if progress is None
                     else bool(progress))
        self.meta = _metadata(system, grid, self.algorithm, self.order, self.record)
        self.meta["limits"] = {ref: list(b) for ref, b in self.limits.items()}
        self.meta.update(metadata or {})
        native_loop()                # compiled (or found in the cache) before any work
        self.instances = {}
        self.rec = self.guard = self.plan = self.stepper = self.samples = None
        self.k = 0                   # ticks done
        self.wall0 = _time.perf_counter()
        self.loop_time = 0.0

    def initialize(self, sinks, tolerance, log_size, logging_on):
        """Open the sinks, load and instantiate the FMUs, set parameters, initialize,
        propagate connected outputs until stable, record t = start_time."""
        system, grid, order, meta = self.system, self.grid, self.order, self.meta
        per_step = [s for s in sinks if getattr(s, "samples", None) is not None]
        sinks = [s for s in sinks if getattr(s, "samples", None) is None]
        samples = []
        for sink in per_step:
            samples += [r for r in sink.samples if r not in samples and _numeric(system, r)]
        for sink in sinks:
            sink.open(["time"] + self.record, self.kinds)
        sample_kinds = ["f"] + [VALUE_KINDS[value_class(system.variable(r)[1].type)]
                                for r in samples]
        for sink in per_step:
            sink.open(["time"] + samples, sample_kinds)
        try:
            rec = self.rec = _Recorder(grid, len(self.kinds), sinks, self.keep)
        except MemoryError:
            raise ConfigurationError(_memory_text(grid, len(self.kinds))) from None
        every_step = TickGrid(grid.start_time, grid.stop_time, grid.step_size)
        self.samples = _Recorder(every_step, len(sample_kinds), per_step, keep=False) \
            if per_step else None
        instances = self.instances
        for n in order:
            spec = system.instances[n]
            instances[n] = Instance(n, spec.fmu_path, model_description=spec.model_description,
                                    log_size=log_size, logging_on=logging_on)
            instances[n].instantiate()
        signals = {n: spec.instance() for n, spec in system.signals.items()}
        for sig in signals.values():
            sig.start(grid)
        # signals last: an FMU stepping from t_k sees a table's value at t_k
        published = self.record + [r for r in samples if r not in self.record]
        plan = self.plan = _Plan(system, order + list(signals), published,
                                 {**instances, **signals}, grid, self.algorithm)
        rec.sources = plan.record[:len(self.record)]
        rec.guard = self.guard = Guard(system, self.record, self.limits, plan.pub_pos)

        t0 = grid.start_time
        for n in order:
            instances[n].setup(t0, grid.stop_time, tolerance)
            instances[n].apply(system.instances[n].parameters)
        for n in order:
            instances[n].enter_initialization()
        plan.read_all(t0)
        passes, converged = 0, False
        previous = plan.snapshot()
        while passes < INIT_PASSES:
            plan.exchange(t0)
            passes += 1
            now = plan.snapshot()
            if now == previous:
                converged = True
                break
            previous = now
        if not converged and plan.pub_arrays:
            warnings.warn(f"initialization did not settle in {INIT_PASSES} passes "
                          "(algebraic loop between FMUs?)", RuntimeWarning)
        meta["init_passes"], meta["init_converged"] = passes, converged
        for n in order:
            instances[n].exit_initialization()
        plan.exchange(t0)  # so the first step sees the values after initialization
        rec.take(0)
        recorders = [rec]
        if self.samples is not None:
            self.samples.sources = [plan.pub_pos[tuple(r.split(".", 1))] for r in samples]
            self.samples.take(0)
            recorders.append(self.samples)
        self.stepper = NativeLoop(plan.loop, grid, recorders)

    def step_to_the_end(self):
        """The macro steps, in chunks of _CHUNK; between two chunks: a signal, the time
        limit, the divergence guard, the progress bar."""
        grid, guard = self.grid, self.guard
        bar = _Progress(self.show, grid.n_steps)
        loop0 = _time.perf_counter()
        pending = interrupt._pending
        deadline = math.inf if self.time_limit is None else self.wall0 + float(self.time_limit)
        k = self.k
        while k < grid.n_steps:
            if pending[0] is not None:   # a signal: stop here, between two steps
                interrupt.check(grid.time(k))
            if _time.perf_counter() > deadline:
                raise TimeLimitExceeded(
                    f"the run exceeded its time limit of {self.time_limit!r} s (wall clock) at "
                    f"t = {fmt_time(grid.time(k))} s", time=grid.time(k))
            k_end = min(k + _CHUNK, grid.n_steps)
            self.advance(k, k_end)
            k = self.k = k_end
            guard.check(self.rec, grid.time(k))
            bar.update(k, grid.time(k))
        interrupt.check(grid.time(k))
        self.loop_time = _time.perf_counter() - loop0
        bar.update(k, grid.time(k), done=True)

    def advance(self, k0, k1):
        """Macro steps k0 .. k1-1, in C (esoservo.cosim.loop)."""
        self.stepper.run(k0, k1)

    def finish(self):
        for n in self.order:
            self.instances[n].terminate(self.grid.stop_time)
        self.rec.flush()
        if self.samples is not None:
            self.samples.flush()
        self.meta["completed"] = True
        self.meta["status"] = "completed"

    def failed(self, e):
        """The exception to raise for `e` (itself, or the divergence that led to it), with
        the partial Result as `.result`."""
        rec, meta = self.rec, self.meta
        if self.show:
            sys.stderr.write("\n")
        err = _diverged_cause(self.guard, rec, e)
        meta["completed"] = False
        meta["status"] = ("diverged" if isinstance(err, DivergedError) else
                          "interrupted" if isinstance(err, KeyboardInterrupt) else "failed")
        if isinstance(e, interrupt.Interrupted) and e.time is None and rec is not None \
                and rec.last_tick is not None:
            e.time = self.grid.time(rec.last_tick)
        meta["error"] = f"{type(err).__name__}: {err}".split("\n")[0]
        if self.loop_time == 0.0:
            self.loop_time = _time.perf_counter() - self.wall0
        if rec is not None:
            try:   # the rows still in the buffer belong to the partial result
                rec.flush()
            except Exception:
                pass
        if self.samples is not None:
            try:   # the samples of the partial result: up to its last recorded row
                last = None if rec is None or rec.last_tick is None else rec.last_tick
                self.samples.flush_until(None if last is None else self.grid.time(last))
            except Exception:
                pass
        try:  # never let building the partial result hide the original error
            err.result = self.result()
        except Exception:
            pass
        return err

    def result(self):
        steps = self.grid.n_steps if self.meta.get("completed") else self.k
        return _result(self.rec, self.meta, self.system, self.record, self.wall0,
                       self.loop_time, steps)


VALUE_KINDS = {"float": "f", "int": "i", "bool": "b"}   # sink column kind of each value class
_CSV_WIDTH = {"f": 20, "i": 12, "b": 2}   # typical characters per value, with the comma


def output_size(grid, kinds):
    """(rows, columns, CSV bytes, bytes in memory with keep=True) of a run's recording;
    kinds as for the sinks ("f", "i", "b"), time included. The CSV size is an estimate."""
    rows, cols = grid.n_rows, len(kinds)
    return rows, cols, rows * sum(_CSV_WIDTH[k] for k in kinds), 2 * 8 * rows * cols


def _available_memory():
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _memory_text(grid, cols, available=None):
    need = output_size(grid, ["f"] * cols)[3]
    have = "" if available is None else f", more than the {available / 1e6:,.0f} MB available"
    return (f"recording {grid.n_rows:,} rows x {cols} columns in memory needs about "
            f"{need / 1e6:,.0f} MB{have}; record fewer variables, a longer output_interval, "
            "or stream to a file (keep=False with a sink, as the command line does)")


def _check_memory(grid, cols):
    need = output_size(grid, ["f"] * cols)[3]
    available = _available_memory()
    if available is not None and need > available:
        raise ConfigurationError(_memory_text(grid, cols, available))


def _numeric(system, ref):
    try:
        return value_class(system.variable(ref)[1].type) in VALUE_KINDS
    except ConfigurationError:
        return False


def _diverged_cause(guard, rec, e):
    """A DivergedError when the recorded or connected values already diverged before `e`
    (an FMU failing on an infinite input, say); else `e` itself."""
    if guard is None or rec is None or isinstance(e, DivergedError) or not isinstance(e, CosimError):
        return e
    try:
        found = guard.find(rec, getattr(e, "time", None))
    except Exception:
        return e
    return e if found is None else found


def _result(rec, meta, system, record, wall0, loop_time, steps):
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


def _metadata(system, grid, alg, order, record):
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
