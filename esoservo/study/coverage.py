"""In how much of the factor range the spec is met: the fraction of a study's runs that meet
it, per series (the level names of its level factors), with what the fraction means for the
study's design and, where the runs are a random sample, a 95 % Wilson score interval.

What is counted, by design (each distinct run once: a repeated point is the same run):
- monte_carlo: every distinct run. Each is an independent draw of the factors' laws, so k / n
  is an unbiased estimate of the probability that the spec is met when the factors follow
  their laws (for uniform laws: the share of the factors' box where it is met); with grid
  factors beside the random ones, that probability averaged over the grid's points.
- sobol: the base rows A and B of Saltelli's scheme only (2N per series, the first and last
  row of each base sample's block of 2D + 2): a scrambled Sobol' sample of the laws, each row
  a draw of the joint law. The cross rows AB_i and BA_i are draws too, but each shares all
  coordinates but one with A or B; counted as independent they would narrow the interval by a
  factor of about sqrt(D + 1) for no information, so they are left out.
- morris, or no random factor (a grid): every distinct run; the fraction of the grid's points
  (linspace weighs a range evenly, logspace evenly in log; Morris' grid has `levels` levels).
  Those points are not a random sample: no interval.

A run that diverged or failed is a result and a miss; a run without a result (timeout, lost)
and a point not run yet are left out of n and counted apart.
"""
from __future__ import annotations

import math

Z95 = 1.959963984540054   # the standard normal's 97.5 % quantile: a two-sided 95 % interval


def wilson(k, n, z=Z95):
    """The Wilson score interval of a proportion k / n (95 % by default): (low, high)."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def sampled(study) -> bool:
    """Whether the counted runs are a random sample of the factors' laws (an interval applies)."""
    return study.design in ("monte_carlo", "sobol") and any(f.kind == "random" for f in study.factors)


def counted(study, point) -> bool:
    """Whether a point's run counts in the fraction (sobol: the base rows A and B only)."""
    if study.design != "sobol" or point.row is None:
        return True
    block = 2 * sum(f.kind == "random" for f in study.factors) + 2
    return point.row % block in (0, block - 1)


def meaning(study) -> str:
    """One sentence: what the fraction counts and estimates, for this study's design."""
    if study.design == "sobol":
        return ("Counted: the 2N base rows A and B of Saltelli's design per series (each a draw "
                "of the factors' joint law; the cross rows AB_i, BA_i reuse their coordinates and "
                "are left out), so the fraction estimates the probability that the spec is met "
                "under the factors' laws; the 95 % Wilson interval treats the 2N rows as "
                "independent draws (a Sobol' sample spreads them more evenly than that).")
    if sampled(study):
        grid = any(f.kind == "grid" for f in study.factors)
        return ("Counted: every distinct run, each an independent draw of the factors' laws, so "
                "the fraction is an unbiased estimate of the probability that the spec is met "
                "under those laws (uniform laws: the share of the factors' box)"
                + (", averaged over the grid factors' values" if grid else "")
                + "; 95 % Wilson score interval.")
    if study.design == "morris":
        return (f"Counted: every distinct run, the points of Morris' grid of {study.morris_levels} "
                "levels per factor that its trajectories visit; they are no random sample: no "
                "interval.")
    return ("Counted: every distinct run, the fraction of the grid's points (linspace weighs a "
            "range evenly, logspace evenly in log); a grid is no random sample: no interval.")


def coverage(study, records, series, met, points=None) -> dict:
    """{series label: {"met" k, "runs" n, "fraction", "counted" (what n counts: "runs" or
    "base rows (A, B)"), "low", "high", "no_result", "not_run"}}:
    met(record) -> True / False / None (no result); series: {point key: label}; the runs
    counted as `counted` says, each distinct run once; low, high: the 95 % Wilson interval
    where `sampled`, else NaN."""
    points = study.points if points is None else points
    by_series = {}
    for p in points:
        if counted(study, p):
            by_series.setdefault(series[p.key], {})[p.key] = p
    interval = sampled(study)
    what = "base rows (A, B)" if study.design == "sobol" else "runs"
    out = {}
    for label, runs in by_series.items():
        verdicts = [met(records[k]) if k in records else "not run" for k in runs]
        k = sum(v is True for v in verdicts)
        n = sum(isinstance(v, bool) for v in verdicts)
        low, high = wilson(k, n) if interval else (math.nan, math.nan)
        out[label] = {"met": k, "runs": n, "fraction": k / n if n else math.nan, "counted": what,
                      "low": low, "high": high,
                      "no_result": sum(v is None for v in verdicts),
                      "not_run": sum(v == "not run" for v in verdicts)}
    return out


def coverage_text(c: dict, label: str = "") -> str:
    """"812 of 1024 runs: 79.3 % (95 % interval 76.7 .. 81.7 %)", with runs left out named."""
    if not c["runs"]:
        text = "no run with a result"
    else:
        text = f"{c['met']} of {c['runs']} {c['counted']}: {100 * c['fraction']:.1f} %"
        if math.isfinite(c["low"]):
            text += f" (95 % interval {100 * c['low']:.1f} .. {100 * c['high']:.1f} %)"
    left = [f"{c['no_result']} without a result (timeout, lost)" if c["no_result"] else "",
            f"{c['not_run']} not run yet" if c["not_run"] else ""]
    left = [t for t in left if t]
    return (f"{label}: " if label else "") + text + (f"; left out: {', '.join(left)}" if left else "")
