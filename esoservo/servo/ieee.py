"""The math of the Python models as C's libm computes it (IEEE 754), so that the Python and
the native build of every model give the same values, and so the same FMI answer, for any
value a host may set: where CPython's math raises, C returns a non-finite number, which flows
to the outputs and is refused there by the C layer for both builds alike ("output theta = nan
[rad] is not finite", at the step).

One rule per operation (the C ports call libm directly and need none of this):
- sin, cos of +-inf: NaN (CPython: ValueError "math domain error");
- exp overflow: +inf (CPython: OverflowError "math range error");
- x ** y overflow: +-inf (CPython: OverflowError); C uses py_pow (pyfloat.h), CPython's power;
- a / b with b == 0: +-inf or NaN, the signs' product (CPython: ZeroDivisionError);
- floor: a float as C's floor, never an integer conversion: NaN and +-inf stay themselves,
  -0.0 stays -0.0 (CPython's math.floor: ValueError / OverflowError, and an int).
"""
from __future__ import annotations

import math

_sin, _cos, _exp, _floor, _isfinite, _copysign = math.sin, math.cos, math.exp, math.floor, math.isfinite, math.copysign
NAN, INF = math.nan, math.inf


def sin(x: float) -> float:
    try:
        return _sin(x)
    except ValueError:   # +-inf
        return NAN


def cos(x: float) -> float:
    try:
        return _cos(x)
    except ValueError:   # +-inf
        return NAN


def exp(x: float) -> float:
    try:
        return _exp(x)
    except OverflowError:
        return INF


def power(x: float, y: float) -> float:
    try:
        return x ** y
    except OverflowError:
        return -INF if x < 0.0 and y % 2.0 == 1.0 else INF


def divide(a: float, b: float) -> float:
    try:
        return a / b
    except ZeroDivisionError:
        if a != a or a == 0.0:
            return NAN
        return _copysign(INF, a) * _copysign(1.0, b)


def floor(x: float) -> float:
    if x == 0.0 or not _isfinite(x):
        return x
    return float(_floor(x))   # exact: |x| < 2**53 is a whole float, above it x is whole already
