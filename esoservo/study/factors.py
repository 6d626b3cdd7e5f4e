"""A study's factors and points: the grids (values, linspace, logspace) and random laws of
its factors, the draws of a Monte Carlo and the rows of a sensitivity design, the number of
points (known before any is made), and the points themselves with their override texts."""
from __future__ import annotations

import itertools
import math

import numpy as np

from esoservo.study.sensitivity import design_matrix as design_matrix_of
from esoservo.study.sensitivity import design_rows as design_rows_of
from esoservo.study.spec import Point

GRIDS = {"linspace": ("start", "stop", "count"), "logspace": ("start", "stop", "count")}
RANDOM_LAWS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "lognormal": ("median", "sigma")}


def override_text(value):
    """An override's text, read back exactly by load_scenario (repr of a float round-trips)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list):
        return ",".join(str(v) for v in value)
    return str(value)


def is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _params(table, names, where, fail):
    if not isinstance(table, dict) or set(table) != set(names):
        fail(where, f"needs exactly {{{', '.join(names)}}}, got {table!r}")
    for n in names:
        if not (is_number(table[n]) and math.isfinite(table[n])):
            fail(f"{where}.{n}", f"needs a finite number, got {table[n]!r}")
    return [table[n] for n in names]


def grid_values(kind, table, where, fail, max_points):
    start, stop, count = _params(table, GRIDS[kind], where, fail)
    if not isinstance(count, int) or count < 1:
        fail(f"{where}.count", f"empty range: needs an integer count >= 1, got {count!r}")
    if count > max_points:
        fail(f"{where}.count", f"{count:,} values are over the limit of {max_points:,} points; "
             "--max-points N raises it")
    if kind == "logspace":
        if not (start > 0 and stop > 0):
            fail(where, f"logspace needs start and stop > 0 (values, not exponents), got {start}, {stop}")
        return [float(x) for x in np.geomspace(start, stop, count)]
    return [float(x) for x in np.linspace(start, stop, count)]


def random_law(kind, table, where, fail):
    """The two parameters of a random law, checked."""
    a, b = _params(table, RANDOM_LAWS[kind], where, fail)
    if kind == "uniform" and not a < b:
        fail(where, f"empty range: needs low < high, got {a}, {b}")
    if kind == "normal" and not b > 0:
        fail(where, f"needs std > 0, got {b}")
    if kind == "lognormal" and not (a > 0 and b > 0):
        fail(where, f"needs median > 0 and sigma > 0 (of ln x), got {a}, {b}")
    return [a, b]


def draws(kind, params, n, seed):
    a, b = params
    rng = np.random.default_rng(list(seed))
    if kind == "uniform":
        x = rng.uniform(a, b, n)
    elif kind == "normal":
        x = rng.normal(a, b, n)
    else:
        x = rng.lognormal(math.log(a), b, n)
    return [float(v) for v in x]


def design_rows(study) -> int:
    """The number of rows (joint draws) of the random factors' design (1 without any)."""
    d = sum(f.kind == "random" for f in study.factors)
    return design_rows_of(study.design, d, study.samples) if d else 1


def design_matrix(study):
    """The random factors' values of a sensitivity design, one row per joint draw."""
    return design_matrix_of(study.design, [f for f in study.factors if f.kind == "random"],
                            study.samples, study.seed, study.morris_levels)


def study_size(study) -> int:
    """The number of points, from the factors' sizes (nothing expanded)."""
    sizes = [len(f.values) for f in study.factors if f.kind != "random"]
    if any(f.kind == "random" for f in study.factors):
        sizes.append(design_rows(study))
    return max(sizes) if study.combine == "zip" else math.prod(sizes)


def size_text(study):
    parts = [f"{f.name}: {len(f.values):,}" for f in study.factors if f.kind != "random"]
    rand = [f.name for f in study.factors if f.kind == "random"]
    if rand:
        parts.append(f"{', '.join(rand)}: {design_rows(study):,} {study.design} rows")
    return (" with " if study.combine == "zip" else " x ").join(parts)


_ROW = object()   # the design row's place in a point's values while the product is made


def expand(study, fail):
    """The points, in order: full factorial (last factor fastest) or zipped."""
    rand = [f for f in study.factors if f.kind == "random"]
    if study.combine == "zip":
        lengths = {f.name: len(f.values) for f in study.factors}
        if len(set(lengths.values())) > 1:
            fail("combine", f"zip needs factors of one length; got {lengths}")
        combos = [dict(zip((f.name for f in study.factors), vals))
                  for vals in zip(*(f.values for f in study.factors))]
        rows = list(range(len(combos))) if rand else [None] * len(combos)
    else:
        # the random factors form one axis (joint draws), at the place of the first of them
        axes, seen = [], False
        for f in study.factors:
            if f.kind == "random":
                if not seen:
                    n = len(f.values)
                    axes.append([{g.name: g.values[j] for g in rand} | {_ROW: j} for j in range(n)])
                    seen = True
            else:
                axes.append([{f.name: v} for v in f.values])
        combos = [dict(kv for part in parts for kv in part.items())
                  for parts in itertools.product(*axes)]
        rows = [values.pop(_ROW, None) for values in combos]
    points = []
    for i, values in enumerate(combos):
        over = {k: override_text(v) for k, v in study.fixed.items()}
        for f in study.factors:
            v = values[f.name]
            if f.kind == "levels":
                over.update({k: override_text(x) for k, x in f.levels[v].items()})
            else:
                over.update({k: override_text(v) for k in f.keys})
        points.append(Point(i, {f.name: values[f.name] for f in study.factors}, over, row=rows[i]))
    return points
