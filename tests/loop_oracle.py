"""The master's macro-step loop as it was written in Python (esoservo/cosim/master.py up to
the native loop), kept as the oracle the native loop is compared with, bit for bit.

    with python_loop():      # simulate() steps with this loop instead of the native one
        result = simulate(...)

It runs on the master's plan (its entries of Port calls and the recorder), so everything
but the stepping itself (initialization, chunks, guard, sinks) is the product's own code.
"""
from __future__ import annotations

import contextlib

from esoservo.cosim import master


def macro_steps(entries, t0, h, k0, k1, rec):
    """Macro steps k0 .. k1-1: for each entry in order, when it is due at tick k, its
    inputs from the published outputs, then its step; when its step ends at k+1, its
    outputs published (Gauss-Seidel: one entry per instance; Jacobi: split entries)."""
    for k in range(k0, k1):
        t = t0 + k * h
        k_next = k + 1
        for e in entries:
            inst, m, hm = e.inst, e.m, e.hm
            if m == 1 or k % m == 0:
                for dst, di, src, si in e.plain:
                    dst[di] = src[si]
                for dst, di, src, si, f, o in e.scaled:
                    dst[di] = src[si] * f + o
                for p in e.setters:
                    st = p.set()
                    if st > 1:
                        raise inst.fail(p.set_name, st, time=t)
                st = e.step(t, hm, 1)
                if st > 1:
                    raise inst.fail(e.call, st, time=t)
            if m == 1 or k_next % m == 0:
                for p in e.getters:
                    st = p.get()
                    if st > 1:
                        raise inst.fail(p.get_name, st, time=t + h)
        if k_next == rec.next_tick:
            rec.take(k_next)


def _advance(run, k0, k1):
    g = run.grid
    macro_steps(run.plan.loop, g.start_time, g.step_size, k0, k1, run.rec)


@contextlib.contextmanager
def python_loop():
    saved = master._Run.advance
    master._Run.advance = _advance
    try:
        yield
    finally:
        master._Run.advance = saved
