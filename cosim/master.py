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

import numpy as np

from . import interrupt
from .errors import ConfigurationError, CosimError, DivergedError, TimeLimitExceeded, fmt_time
from .fmu import Instance, value_class
from .guard import Guard, check_limits
from .result import CsvSink, Result
from .version import VERSION

ALGORITHMS = ("gauss-seidel", "jacobi")
INIT_PASSES = 20      # bound on the output -> input propagation during initialization
_CHUNK = 1000         # ticks between progress updates and checks for a signal
MAX_STEPS = 2 ** 53   # beyond, k*step_size is no longer exact in a double


def _multiple(x, step, what):
    """x / step as an integer, or ConfigurationError if x is not a multiple within 1e-9."""
    ratio = x / step
    if not math.isfinite(ratio) or ratio > MAX_STEPS:
        raise ConfigurationError(
            f"{what} = {fmt_time(x)} s is {ratio:.6g} steps of step_size = {fmt_time(step)} s; "
            f"accepted: at most "
            f"2**53 steps (a longer step or a shorter run)")
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * n:
        raise ConfigurationError(
            f"{what} = {fmt_time(x)} s is not an integer multiple of step_size = "
            f"{fmt_time(step)} s ({ratio:.6g} steps); choose a step that divides it")
    return n


class TickGrid:
    """Communication points on an integer grid: time(k) = start_time + k*step_size.

    No float accumulates: time(n_steps) is exactly stop_time.
    """

    def __init__(self, start_time, stop_time, step_size, output_interval=None):
        for label, x in (("start_time", start_time), ("stop_time", stop_time),
                         ("step_size", step_size)):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise ConfigurationError(f"{label} must be a finite number, got {x!r}")
        if step_size <= 0:
            raise ConfigurationError(f"step_size must be > 0, got {step_size!r}")
        if stop_time <= start_time:
            raise ConfigurationError(
                f"stop_time = {fmt_time(stop_time)} s must be greater than start_time = "
                f"{fmt_time(start_time)} s")
        self.start_time = float(start_time)
        self.stop_time = float(stop_time)
        self.step_size = float(step_size)
        self.n_steps = _multiple(self.stop_time - self.start_time, self.step_size,
                                 "stop_time - start_time")
        if output_interval is None:
            self.record_every = 1
        else:
            if (isinstance(output_interval, bool) or not isinstance(output_interval, (int, float))
                    or not output_interval > 0):
                raise ConfigurationError(f"output_interval must be > 0, got {output_interval!r}")
            self.record_every = _multiple(float(output_interval), self.step_size, "output_interval")
        self.output_interval = self.record_every * self.step_size
        # every communication point must be a distinct double
        span = max(abs(self.start_time), abs(self.stop_time))
        if self.step_size <= 4 * math.ulp(span):
            raise ConfigurationError(
                f"step_size = {step_size!r} is below the resolution of the times around "
                f"{span!r} s (spacing of doubles {math.ulp(span)!r}); accepted: step_size > "
                f"{4 * math.ulp(span)!r} or times nearer 0")

    @property
    def n_rows(self):
        """Number of recorded rows: record_ticks() without building the list."""
        return self.n_steps // self.record_every + 1 + (1 if self.n_steps % self.record_every else 0)

    def next_record_tick(self, k):
        """The record tick after tick k, or -1 after the last one."""
        if k >= self.n_steps:
            return -1
        return min(k + self.record_every - k % self.record_every, self.n_steps)

    def time(self, k):
        return self.stop_time if k == self.n_steps else self.start_time + k * self.step_size

    def record_ticks(self):
        """Ticks where values are recorded: 0, every record_every, and the last one."""
        ticks = list(range(0, self.n_steps + 1, self.record_every))
        if ticks[-1] != self.n_steps:
            ticks.append(self.n_steps)
        return ticks


def _check_order(system, order):
    names = list(system.instances)
    if order is None:
        return names
    order = list(order)
    missing = [n for n in names if n not in order]
    unknown = [n for n in order if n not in system.instances]
    dup = sorted({n for n in order if order.count(n) > 1})
    if missing or unknown or dup:
        raise ConfigurationError(
            f"order must list each instance exactly once; instances are {names}"
            + (f"; missing {missing}" if missing else "")
            + (f"; unknown {unknown}" if unknown else "")
            + (f"; repeated {dup}" if dup else ""))
    return order


class _Plan:
    """Precomputed per-instance call lists for the macro step loop."""

    def __init__(self, system, order, record, instances, grid):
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
                for g in ports:
                    for j, i in enumerate(g[5]):
                        pos[(n, vars_[i].name)] = (g[2], j)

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
            setters = [(g[1], g[4]) for g in in_ports[n]]
            getters = [(g[0], g[3]) for g in pub_ports[n]]
            step = inst.stepper()
            call = "fmi3DoStep" if inst.fmi3 else "fmi2DoStep"
            self.entries.append((inst, m, m * grid.step_size, copies[n][0], copies[n][1],
                                 setters, getters, step, call))
        self.record = [pub_pos[tuple(ref.split(".", 1))] for ref in record]
        self.pub_pos = pub_pos
        self.pub_arrays = [g[2] for n in order for g in pub_ports[n]]

    def snapshot(self):
        return [list(a) for a in self.pub_arrays]

    def read_all(self, t):
        """Fetch every published variable (initial outputs, before the first pass)."""
        for inst, m, hm, plain, scaled, setters, getters, step, call in self.entries:
            inst.time = t
            for fn, name in getters:
                st = fn()
                if st > 1:
                    raise inst._error(name, st)

    def exchange(self, t):
        """One Gauss-Seidel pass without stepping: set inputs, read outputs (initialization)."""
        for inst, m, hm, plain, scaled, setters, getters, step, call in self.entries:
            inst.time = t
            _transfer(inst, plain, scaled, setters)
            for fn, name in getters:
                st = fn()
                if st > 1:
                    raise inst._error(name, st)


def _transfer(inst, plain, scaled, setters):
    for dst, di, src, si in plain:
        dst[di] = src[si]
    for dst, di, src, si, f, o in scaled:
        dst[di] = src[si] * f + o
    for fn, name in setters:
        st = fn()
        if st > 1:
            raise inst._error(name, st)


def _step_failed(inst, call, st, t):
    inst.time = t
    if st == 5 and inst.fmi3:
        return inst._error(call, st, "asked to terminate the simulation")
    return inst._error(call, st)


# The two stepping loops below write the input transfer and the output fetch out
# in place rather than calling _transfer: they run once per instance per macro step.
def _run_gauss_seidel(entries, t0, h, k0, k1, rec):
    for k in range(k0, k1):
        t = t0 + k * h
        k_next = k + 1
        for inst, m, hm, plain, scaled, setters, getters, step, call in entries:
            if m == 1 or k % m == 0:
                for dst, di, src, si in plain:
                    dst[di] = src[si]
                for dst, di, src, si, f, o in scaled:
                    dst[di] = src[si] * f + o
                for fn, name in setters:
                    st = fn()
                    if st > 1:
                        inst.time = t
                        raise inst._error(name, st)
                st = step(t, hm, 1)
                if st > 1:
                    raise _step_failed(inst, call, st, t)
            if m == 1 or k_next % m == 0:
                for fn, name in getters:
                    st = fn()
                    if st > 1:
                        inst.time = t + h
                        raise inst._error(name, st)
        if k_next == rec.next_tick:
            rec.take(k_next)


def _run_jacobi(entries, t0, h, k0, k1, rec):
    for k in range(k0, k1):
        t = t0 + k * h
        k_next = k + 1
        for inst, m, hm, plain, scaled, setters, getters, step, call in entries:
            if m == 1 or k % m == 0:
                for dst, di, src, si in plain:
                    dst[di] = src[si]
                for dst, di, src, si, f, o in scaled:
                    dst[di] = src[si] * f + o
                for fn, name in setters:
                    st = fn()
                    if st > 1:
                        inst.time = t
                        raise inst._error(name, st)
        for inst, m, hm, plain, scaled, setters, getters, step, call in entries:
            if m == 1 or k % m == 0:
                st = step(t, hm, 1)
                if st > 1:
                    raise _step_failed(inst, call, st, t)
        for inst, m, hm, plain, scaled, setters, getters, step, call in entries:
            if m == 1 or k_next % m == 0:
                for fn, name in getters:
                    st = fn()
                    if st > 1:
                        inst.time = t + h
                        raise inst._error(name, st)
        if k_next == rec.next_tick:
            rec.take(k_next)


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
        self.guard = None      # cosim.guard.Guard: checks each block before the sinks get it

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
    DivergedError (cosim.guard; limited variables are added to `record`).
    Signal tables (system.signals) are stepped after every FMU: see cosim.signals.
    sinks: objects with open(columns, kinds) (called once the settings are checked, before
    any FMU is loaded) and write(block) (2-D float64 rows, time first) that receive the
    recorded rows in blocks during the run (e.g. cosim.result.CsvSink). keep: also keep
    every row in memory for the returned Result (False: its values have no rows and
    memory stays flat for any run length; metadata["recorded_rows"] says how many).
    time_limit: wall-clock seconds for the run; beyond, TimeLimitExceeded (with the
    partial result) at the next chunk boundary.

    SIGINT/SIGTERM during the run stop it between two chunks of steps with
    cosim.Interrupted (see cosim.interrupt). Returns a Result. On failure (CosimError,
    Interrupted, ...) the exception is re-raised with `.result` set to the partial
    Result; every instance is freed.
    """
    system.check()
    grid = TickGrid(start_time, stop_time, step_size, output_interval)
    alg = str(algorithm).lower().replace("_", "-")
    if alg not in ALGORITHMS:
        raise ConfigurationError(f"unknown algorithm {algorithm!r}; accepted: {list(ALGORITHMS)}")
    order = _check_order(system, order)
    for spec in system.instances.values():
        if grid.n_steps % spec.step_multiple:
            raise ConfigurationError(
                f"instance '{spec.name}': step_multiple {spec.step_multiple} does not divide "
                f"the {grid.n_steps} base steps")
    record = list(record)
    limits = check_limits(system, limits)
    record += [ref for ref in limits if ref not in record]
    for ref in record:
        _, var = system.variable(ref)
        if value_class(var.type) == "str":
            raise ConfigurationError(f"record: {ref} is a String; only numbers and booleans are recorded")
    dups = sorted({r for r in record if record.count(r) > 1})
    if dups:
        raise ConfigurationError(f"record: names repeated: {dups}")
    if time_limit is not None and (isinstance(time_limit, bool) or not isinstance(
            time_limit, (int, float)) or not time_limit > 0):
        raise ConfigurationError(f"time_limit must be a number of seconds > 0, got {time_limit!r}")
    kinds = ["f"] + [_KIND[value_class(system.variable(r)[1].type)] for r in record]
    if keep:
        _check_memory(grid, len(kinds))
    if progress is None:
        show = sys.stderr.isatty() and grid.n_steps >= 10 * _CHUNK
    else:
        show = bool(progress)

    meta = _metadata(system, grid, alg, order, record)
    meta["limits"] = {ref: list(b) for ref, b in limits.items()}
    meta.update(metadata or {})
    instances = {}
    rec = guard = None
    k = 0
    wall0 = _time.perf_counter()
    loop_time = 0.0
    with interrupt.deferred():
        try:
            for sink in sinks:
                sink.open(["time"] + record, kinds)
            try:
                rec = _Recorder(grid, len(kinds), sinks, keep)   # sources: once the FMUs are loaded
            except MemoryError:
                raise ConfigurationError(_memory_text(grid, len(kinds))) from None
            for n in order:
                spec = system.instances[n]
                instances[n] = Instance(n, spec.fmu_path, model_description=spec.model_description,
                                        log_size=log_size, logging_on=logging_on)
                instances[n].instantiate()
            signals = {n: spec.instance() for n, spec in system.signals.items()}
            for sig in signals.values():
                sig.start(grid)
            # signals last: an FMU stepping from t_k sees a table's value at t_k
            plan = _Plan(system, order + list(signals), record, {**instances, **signals}, grid)
            rec.sources = plan.record
            rec.guard = guard = Guard(system, record, limits, plan.pub_pos)

            # initialization: parameters, then propagate connected outputs until stable
            t0 = grid.start_time
            for n in order:
                inst = instances[n]
                inst.setup(t0, grid.stop_time, tolerance)
                inst.apply(system.instances[n].parameters)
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

            run = _run_gauss_seidel if alg == "gauss-seidel" else _run_jacobi
            bar = _Progress(show, grid.n_steps)
            loop0 = _time.perf_counter()
            h = grid.step_size
            pending = interrupt._pending
            deadline = math.inf if time_limit is None else wall0 + float(time_limit)
            while k < grid.n_steps:
                if pending[0] is not None:   # a signal: stop here, between two steps
                    interrupt.check(grid.time(k))
                if _time.perf_counter() > deadline:
                    raise TimeLimitExceeded(
                        f"the run exceeded its time limit of {time_limit!r} s (wall clock) at "
                        f"t = {fmt_time(grid.time(k))} s", time=grid.time(k))
                k_end = min(k + _CHUNK, grid.n_steps)
                run(plan.entries, t0, h, k, k_end, rec)
                k = k_end
                guard.check(rec, grid.time(k))
                bar.update(k, grid.time(k))
            interrupt.check(grid.time(k))
            loop_time = _time.perf_counter() - loop0
            bar.update(k, grid.time(k), done=True)
            for n in order:
                instances[n].time = grid.stop_time
                instances[n].terminate()
            rec.flush()
            meta["completed"] = True
            meta["status"] = "completed"
        except BaseException as e:
            if show:
                sys.stderr.write("\n")
            err = _diverged_cause(guard, rec, e)   # e, or the divergence that led to it
            meta["completed"] = False
            meta["status"] = ("diverged" if isinstance(err, DivergedError) else
                              "interrupted" if isinstance(err, KeyboardInterrupt) else "failed")
            if isinstance(e, interrupt.Interrupted) and e.time is None and rec is not None \
                    and rec.last_tick is not None:
                e.time = grid.time(rec.last_tick)
            meta["error"] = f"{type(err).__name__}: {err}".split("\n")[0]
            if loop_time == 0.0:
                loop_time = _time.perf_counter() - wall0
            if rec is not None:
                try:   # the rows still in the buffer belong to the partial result
                    rec.flush()
                except Exception:
                    pass
            try:  # never let building the partial result hide the original error
                err.result = _result(rec, meta, system, record, wall0, loop_time, k)
            except Exception:
                pass
            if err is e:
                raise
            raise err from e
        finally:
            for inst in instances.values():
                inst.close()
    return _result(rec, meta, system, record, wall0, loop_time, grid.n_steps)


_KIND = {"float": "f", "int": "i", "bool": "b"}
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
    values = np.zeros(kept, dtype=fields)
    if kept:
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
