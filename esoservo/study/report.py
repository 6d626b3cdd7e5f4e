"""Figures and a Markdown summary of a study's table, written next to runs.csv.

The factors of levels (e.g. the law) make the series; of the other factors:
one grid factor -> a curve per series; two -> a heat map per series; random factors
(Monte Carlo) -> a histogram (Freedman-Diaconis bins) and an ECDF per series, and the metric
against each random factor (a scatter with a running median). A sensitivity design (sobol,
morris) adds a bar chart of its indices per metric. Points that are not "ok" are marked
(x on the curves, grey cells in heat maps) and counted in the legends; the nominal value of
each factor (the base scenario's) is a dotted line, the study's [spec] limits dashed red.

summary.md: the figures' numbers, the fraction of points within spec with its 95 % Wilson
interval (a point that is not ok is not within spec), the worst and best points with their
factor values, and the ranked sensitivity indices.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from esoservo.base.files import atomic_file
from esoservo.runs.figure_files import save_figure as write_figure
from esoservo.runs.spec import BOUNDS
from esoservo.study.coverage import coverage, meaning
from esoservo.study.sensitivity import analyse
from esoservo.study.store import (RERUN, counts, counts_text, metric_limit, metric_value,
                                  repeats_text, size_text, spec_bounds, spec_met)

SPEC_STYLE = {"color": "tab:red", "linestyle": "--", "linewidth": 1.2}
NOMINAL_STYLE = {"color": "0.35", "linestyle": ":", "linewidth": 1.2}


def _series(study, points):
    """Series label of each point: the level names of its level factors ('' if none)."""
    levels = [f for f in study.factors if f.kind == "levels"]
    return {p.key: " / ".join(str(p.values[f.name]) for f in levels) for p in points}, levels


def _safe(name):
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def _label(study, metric):
    unit = study.units.get(metric)
    return f"{metric} [{unit}]" if unit else metric


def _factor_label(f):
    return f"{f.name} [{f.unit}]" if f.unit else f.name


def _positive_spread(x):
    x = np.asarray([v for v in x if np.isfinite(v) and v > 0])
    return len(x) > 1 and x.max() / x.min() > 100


def _factor_text(x):
    """A factor value in a table heading: integers whole (4096 counts, not 4.1e+03)."""
    if isinstance(x, (int, float)) and float(x).is_integer() and abs(x) < 1e9:
        return str(int(x))
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def _nearest(values, x):
    """The index of x among grid values (a logspace's 0.019999999999999997 is 0.02), or None."""
    for i, v in enumerate(values):
        if math.isclose(v, x, rel_tol=1e-9, abs_tol=0.0):
            return i
    return None


def _value(records, p, metric):
    rec = records[p.key]
    return metric_value(rec, metric) if rec["status"] == "ok" else math.nan


def fd_bins(x, log=False):
    """Histogram bin edges by the Freedman-Diaconis rule (on log10 x for a log axis)."""
    x = np.asarray(x, dtype=float)
    if len(x) < 2 or x.min() == x.max():
        return 1 if not len(x) else np.array([x.min() - 0.5, x.max() + 0.5]) if not log \
            else np.array([x.min() / 1.1, x.max() * 1.1])
    if log:
        return 10 ** np.histogram_bin_edges(np.log10(x), bins="fd")
    return np.histogram_bin_edges(x, bins="fd")


def save_figure(fig, stem: Path, formats=("png",)) -> list[Path]:
    """The figure as stem.png, stem.svg ... (esoservo/runs/figure_files.py), cropped to its content."""
    return write_figure(fig, [stem.with_name(stem.name + "." + fmt) for fmt in formats],
                        bbox_inches="tight")


def running_median(x, y, bins=10):
    """(x centres, medians) of y over quantile bins of x: a trend robust to outliers."""
    order = np.argsort(x)
    x, y = np.asarray(x)[order], np.asarray(y)[order]
    groups = [g for g in np.array_split(np.arange(len(x)), min(bins, max(len(x) // 5, 1))) if len(g)]
    return (np.array([np.median(x[g]) for g in groups]), np.array([np.median(y[g]) for g in groups]))


def study_figures(study, records, out: Path, formats=("png",)) -> list[Path]:
    """Write the figures for the points that have records; returns the paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm
    from matplotlib.ticker import MaxNLocator

    points = [p for p in study.points if p.key in records]
    if not points or not study.figure_metrics:
        return []
    series, _ = _series(study, points)
    labels = list(dict.fromkeys(series[p.key] for p in points))
    grids = [f for f in study.factors if f.kind == "grid"]
    random = [f for f in study.factors if f.kind == "random"]
    paths = []

    def value(p, metric):
        return _value(records, p, metric)

    for metric in study.figure_metrics:
        stem = out / f"fig_{_safe(metric)}"
        limit = metric_limit(study, metric)
        if random and not grids:
            fig, (ax_h, ax_e) = plt.subplots(1, 2, figsize=(11, 4.2))
            allv = [value(p, metric) for p in points]
            finite = np.array([v for v in allv if np.isfinite(v)])
            logx = _positive_spread(allv) and all(v > 0 for v in finite)
            bins = fd_bins(finite, logx) if len(finite) else 10
            for lab in labels:
                v = np.array([value(p, metric) for p in points if series[p.key] == lab])
                ok = np.sort(v[np.isfinite(v)])
                name = f"{lab or 'all'} ({len(ok)} ok of {len(v)})"
                if not len(ok):
                    continue
                ax_h.hist(ok, bins=bins, histtype="step", linewidth=1.5, label=name)
                ax_e.step(np.r_[ok[0], ok], np.arange(len(ok) + 1) / len(v), where="post", label=name)
            for ax in (ax_h, ax_e):
                ax.set_xlabel(_label(study, metric))
                if logx:
                    ax.set_xscale("log")
                else:
                    ax.ticklabel_format(axis="x", style="sci", scilimits=(-2, 3))
                if limit is not None:
                    ax.axvline(limit, label=f"spec {limit:g}", **SPEC_STYLE)
                ax.grid(True, alpha=0.3)
            ax_h.yaxis.set_major_locator(MaxNLocator(integer=True))
            ax_h.set_ylabel("points (Freedman-Diaconis bins)")
            ax_e.set_ylabel("fraction of points <= x")
            ax_h.legend(fontsize=8)
            ax_e.legend(fontsize=8, loc="lower right")
            fig.suptitle(f"{study.description}: {size_text(counts(study, records))}")
            paths += save_figure(fig, stem, formats)
            paths += _against_factors(study, records, points, series, labels, metric, random,
                                      out / f"fig_{_safe(metric)}_vs_factors", formats)
        elif len(grids) == 1 and not random:
            g = grids[0]
            fig, ax = plt.subplots(figsize=(7, 4.5))
            ys = [value(p, metric) for p in points]
            logy = _positive_spread(ys) and all(v > 0 for v in ys if np.isfinite(v))
            xs_all = [p.values[g.name] for p in points]
            logx = _positive_spread(xs_all)
            for i, lab in enumerate(labels):
                mine = [p for p in points if series[p.key] == lab]
                x = np.array([p.values[g.name] for p in mine], dtype=float)
                y = np.array([value(p, metric) for p in mine])
                order = np.argsort(x)
                x, y = x[order], y[order]
                line, = ax.plot(x[np.isfinite(y)], y[np.isfinite(y)], "o-", label=lab or metric)
                bad = x[~np.isfinite(y)]
                if len(bad):   # not ok: an x near the top edge, one row per series
                    ax.plot(bad, np.full_like(bad, 1.0 - 0.035 * i), "x", color=line.get_color(), markersize=9,
                            transform=ax.get_xaxis_transform(), clip_on=False,
                            label=f"{lab}: not ok" if lab else "not ok")
            _marks(ax, study, g, limit)
            ax.set_xlabel(_factor_label(g))
            ax.set_ylabel(_label(study, metric))
            if logy:
                ax.set_yscale("log")
            if logx:
                ax.set_xscale("log")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
            ax.set_title(study.description, fontsize=10)
            paths += save_figure(fig, stem, formats)
        elif len(grids) == 2 and not random:
            gx, gy = grids
            xs, ys = list(dict.fromkeys(gx.values)), list(dict.fromkeys(gy.values))
            n = len(labels)
            fig, axes = plt.subplots(1, n, figsize=(4.2 * n + 1.5, 4.4), squeeze=False,
                                     sharey=True, constrained_layout=True)
            allv = np.array([value(p, metric) for p in points])
            finite = allv[np.isfinite(allv)]
            use_log = len(finite) and finite.min() > 0 and _positive_spread(finite)
            norm = LogNorm(finite.min(), finite.max()) if use_log else None
            vmin, vmax = (None, None) if use_log or not len(finite) else (finite.min(), finite.max())
            image = None
            for col, (ax, lab) in enumerate(zip(axes[0], labels)):
                grid = np.full((len(ys), len(xs)), np.nan)
                for p in points:
                    if series[p.key] == lab:
                        grid[ys.index(p.values[gy.name]), xs.index(p.values[gx.name])] = value(p, metric)
                cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.75")
                image = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto",
                                  cmap=cmap, norm=norm, vmin=vmin, vmax=vmax)
                ax.set_xticks(range(len(xs)), [_factor_text(v) for v in xs], rotation=45, fontsize=8)
                ax.set_yticks(range(len(ys)), [_factor_text(v) for v in ys], fontsize=8)
                ax.set_xlabel(_factor_label(gx))
                if col == 0:
                    ax.set_ylabel(_factor_label(gy))
                for g, axis in ((gx, "x"), (gy, "y")):   # the nominal cell's row and column
                    nominal = study.nominal.get(g.name)
                    grid_values = xs if axis == "x" else ys
                    at = None if nominal is None else _nearest(grid_values, nominal)
                    if at is not None:
                        (ax.axvline if axis == "x" else ax.axhline)(at, **NOMINAL_STYLE)
                if limit is not None:   # cells beyond spec: a red frame
                    for (r, c), v in np.ndenumerate(grid):
                        if np.isfinite(v) and v > limit:
                            ax.add_patch(matplotlib.patches.Rectangle(
                                (c - 0.5, r - 0.5), 1, 1, fill=False, edgecolor="tab:red", lw=1.2))
                if len(xs) <= 8 and len(ys) <= 8:   # the numbers themselves, for reading off
                    for (r, c), v in np.ndenumerate(grid):
                        red, green, blue, _ = image.cmap(image.norm(v)) if np.isfinite(v) else (1, 1, 1, 1)
                        dark = 0.3 * red + 0.6 * green + 0.1 * blue < 0.5
                        ax.text(c, r, f"{v:.2g}" if np.isfinite(v) else "-", ha="center",
                                va="center", fontsize=7, color="w" if dark else "k")
                ax.set_title(lab or metric, fontsize=10)
            if image is not None:
                note = " (grey: not ok" + (f"; red frame: over spec {limit:g}" if limit is not None
                                           else "") + ")"
                fig.colorbar(image, ax=list(axes[0]), label=_label(study, metric) + note)
            fig.suptitle(study.description + " (dotted: nominal)", fontsize=10)
            paths += save_figure(fig, stem, formats)
    paths += _sensitivity_figures(study, records, series, out, formats)
    return paths


def _marks(ax, study, factor, limit):
    """The nominal value of `factor` (vertical) and the spec limit (horizontal)."""
    nominal = study.nominal.get(factor.name)
    if nominal is not None:
        ax.axvline(nominal, label=f"nominal {factor.name} = {nominal:g}", **NOMINAL_STYLE)
    if limit is not None:
        ax.axhline(limit, label=f"spec {limit:g}", **SPEC_STYLE)


def _against_factors(study, records, points, series, labels, metric, factors, stem, formats):
    """The metric against each random factor: one panel per factor, a scatter per series with
    its running median, the nominal value and the spec limit."""
    import matplotlib.pyplot as plt
    n = len(factors)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols + 0.6, 2.9 * rows + 0.6),
                             squeeze=False, sharey=True)
    ys = np.array([_value(records, p, metric) for p in points])
    logy = _positive_spread(ys) and all(v > 0 for v in ys if np.isfinite(v))
    limit = metric_limit(study, metric)
    for ax, f in zip(axes.flat, factors):
        for i, lab in enumerate(labels):
            mine = [p for p in points if series[p.key] == lab]
            x = np.array([p.values[f.name] for p in mine], dtype=float)
            y = np.array([_value(records, p, metric) for p in mine])
            ok = np.isfinite(y)
            dots = ax.scatter(x[ok], y[ok], s=6, alpha=0.45, label=lab or metric)
            if ok.sum() >= 10:
                cx, cy = running_median(x[ok], y[ok])
                ax.plot(cx, cy, "-", color=dots.get_facecolor()[0][:3], lw=1.8)
            bad = x[~ok]
            if len(bad):
                ax.plot(bad, np.full_like(bad, 1.0 - 0.04 * i), "x", color=dots.get_facecolor()[0][:3],
                        transform=ax.get_xaxis_transform(), clip_on=False,
                        label=f"{lab}: not ok" if lab else "not ok")
        _marks(ax, study, f, limit)
        ax.set_xlabel(_factor_label(f), fontsize=9)
        if logy:
            ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.tick_params(labelsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel(_label(study, metric), fontsize=9)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    handles, names = axes.flat[0].get_legend_handles_labels()
    keep = [(h, t) for h, t in zip(handles, names) if not t.startswith("nominal")]
    fig.legend([h for h, _ in keep], [t for _, t in keep], loc="lower center",
               ncol=min(len(keep), 5), fontsize=8, bbox_to_anchor=(0.5, -0.02))
    fig.suptitle(f"{study.description}: {metric} against each factor (line: running median; "
                 "dotted: nominal)", fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return save_figure(fig, stem, formats)


def _sensitivity_figures(study, records, series, out, formats):
    """A bar chart of the indices per metric (sobol: S1 and ST with 95 % intervals; morris:
    mu* with its interval), one group of bars per series."""
    import matplotlib.pyplot as plt
    result = analyse(study, records, _series(study, study.points)[0])   # every point: a partial run too
    paths = []
    rand = [f.name for f in study.factors if f.kind == "random"]
    for metric, by_series in result.items():
        shown = {lab: r for lab, r in by_series.items() if r["rows"]}
        if not shown:
            continue
        sobol = study.design == "sobol"
        fig, axes = plt.subplots(1, len(shown), figsize=(max(3.2, 0.55 * len(rand) + 1.6) * len(shown), 3.8),
                                 squeeze=False, sharey=sobol)
        for ax, (lab, r) in zip(axes[0], shown.items()):
            by_name = {row["factor"]: row for row in r["rows"]}
            x = np.arange(len(rand))
            if sobol:
                for shift, key, name in ((-0.2, "S1", "first order S1"), (0.2, "ST", "total ST")):
                    ax.bar(x + shift, [by_name[n][key] for n in rand], 0.4, label=name,
                           yerr=[by_name[n][key + "_conf"] for n in rand], capsize=3)
                ax.set_ylabel("Sobol' index (95 % interval)")
            else:
                ax.bar(x, [by_name[n]["mu_star"] for n in rand], 0.6, label="mu*",
                       yerr=[by_name[n]["mu_star_conf"] for n in rand], capsize=3)
                ax.set_ylabel(f"Morris mu* [{study.units.get(metric, '')}]")
            ax.set_xticks(x, rand, rotation=45 if len(rand) > 5 else 0)
            ax.set_title(lab or metric, fontsize=10)
            ax.grid(True, axis="y", alpha=0.3)
        axes[0, 0].legend(fontsize=8)
        fig.suptitle(f"{study.description}: sensitivity of {metric}", fontsize=10)
        paths += save_figure(fig, out / f"fig_sensitivity_{_safe(metric)}", formats)
    if not result:   # not a sensitivity design
        return paths
    with atomic_file(out / "sensitivity.json", "w", encoding="utf-8") as f:
        json.dump({m: by for m, by in result.items()}, f, indent=1, allow_nan=True)
    return paths + [out / "sensitivity.json"]


def _fmt(v):
    return f"{v:.3g}" if np.isfinite(v) else "-"


def write_summary(study, records, out: Path) -> Path:
    """DIR/summary.md: the figure metrics per series, as the figures show them, in numbers."""
    points = [p for p in study.points if p.key in records]
    series, _ = _series(study, study.points)   # every point: the fractions count those not run
    labels = list(dict.fromkeys(series[p.key] for p in points))
    grids = [f for f in study.factors if f.kind == "grid"]
    random = [f for f in study.factors if f.kind == "random"]
    c = counts(study, records)
    lines = [f"# {study.description}", "", counts_text(study, c) + "."
             + (" " + repeats_text(study, c) if repeats_text(study, c) else ""), ""]
    lines += _run_spec_lines(study, records, series)

    def value(p, metric):
        return _value(records, p, metric)

    def cell(p, metric):
        rec = records[p.key]
        return _fmt(value(p, metric)) if rec["status"] == "ok" else rec["status"]

    for metric in study.figure_metrics:
        lines += [f"## {_label(study, metric)}", ""]
        if random and not grids:
            lines += ["| series | ok / points | median | 90 % | 95 % | max |", "|---|---|---|---|---|---|"]
            for lab in labels:
                v = np.array([value(p, metric) for p in points if series[p.key] == lab])
                ok = v[np.isfinite(v)]
                q = (np.percentile(ok, [50, 90, 95]).tolist() + [ok.max()]) if len(ok) else [math.nan] * 4
                lines.append(f"| {lab or 'all'} | {len(ok)} / {len(v)} | " + " | ".join(map(_fmt, q)) + " |")
        elif len(grids) == 1 and not random:
            g = grids[0]
            xs = list(dict.fromkeys(p.values[g.name] for p in points))
            lines += [f"| {_factor_label(g)} | " + " | ".join(lab or metric for lab in labels) + " |",
                      "|---" * (len(labels) + 1) + "|"]
            for x in xs:
                cells = []
                for lab in labels:
                    mine = [p for p in points if series[p.key] == lab and p.values[g.name] == x]
                    cells.append(cell(mine[0], metric) if mine else "")
                lines.append(f"| {_factor_text(x)} | " + " | ".join(cells) + " |")
        elif len(grids) == 2 and not random:
            gx, gy = grids
            xs = list(dict.fromkeys(p.values[gx.name] for p in points))
            ys = list(dict.fromkeys(p.values[gy.name] for p in points))
            for lab in labels:
                lines += [f"{lab}:" if lab else "", "",
                          f"| {_factor_label(gy)} \\ {_factor_label(gx)} | "
                          + " | ".join(_factor_text(x) for x in xs) + " |", "|---" * (len(xs) + 1) + "|"]
                for y in ys:
                    cells = []
                    for x in xs:
                        mine = [p for p in points if series[p.key] == lab
                                and p.values[gx.name] == x and p.values[gy.name] == y]
                        cells.append(cell(mine[0], metric) if mine else "")
                    lines.append(f"| {_factor_text(y)} | " + " | ".join(cells) + " |")
                lines.append("")
        lines.append("")
        lines += _spec_lines(study, records, series, metric)
        lines += _extremes(study, points, series, metric, value, records)
    lines += _sensitivity_lines(study, records, series)
    path = out / "summary.md"
    with atomic_file(path, "w", newline="", encoding="utf-8") as f:
        f.write("\n".join(lines).rstrip() + "\n")
    return path


def _interval(c):
    return f"[{c['low']:.3f}, {c['high']:.3f}]" if math.isfinite(c["low"]) else "-"


def _fraction_table(study, by_series, head):
    """The rows of a coverage table: series, met / runs, fraction, interval, left out."""
    lines = [f"| series | {head} / runs | fraction | 95 % interval | left out |", "|---|---|---|---|---|"]
    for lab, c in by_series.items():
        left = c["no_result"] + c["not_run"]
        lines.append(f"| {lab or 'all'} | {c['met']} / {c['runs']} | "
                     + (f"{c['fraction']:.3f}" if c["runs"] else "-")
                     + f" | {_interval(c)} | {left or ''} |")
    return lines


def _limit_met(metric, limit):
    """A record within a metric's upper limit: True / False (not ok: a miss) / None (no result)."""
    def met(rec):
        if rec["status"] in RERUN:
            return None
        v = (rec.get("metrics") or {}).get(metric, math.nan)
        return bool(rec["status"] == "ok" and isinstance(v, (int, float)) and v <= limit)
    return met


def _spec_lines(study, records, series, metric):
    limit = study.spec_limits.get(metric)
    if limit is None:
        return []
    by_series = coverage(study, records, series, _limit_met(metric, limit))
    said = study.run_spec is not None or next(m for m in study.figure_metrics
                                              if m in study.spec_limits) != metric
    return [f"Within the limit {metric} <= {limit:g} (a run that diverged or failed is not):", ""] \
        + _fraction_table(study, by_series, "within") \
        + ["", "Counted as above." if said else meaning(study), ""]


def _bound_met(key):
    """A record meeting one bound of the run spec: True / False / None (no result)."""
    def met(rec):
        if rec["status"] in RERUN:
            return None
        return bool(rec["status"] == "ok" and ((rec.get("spec") or {}).get("bounds", {})
                                               .get(key, {}).get("met")))
    return met


def spec_coverage(study, records):
    """{series: coverage} of the run spec over the study's records ({} without a run spec)."""
    if study.run_spec is None:
        return {}
    return coverage(study, records, _series(study, study.points)[0], spec_met)


def _run_spec_lines(study, records, series):
    """## Spec: the run spec, the fraction of runs meeting it per series with its meaning and
    interval, and how often each bound holds (which one binds)."""
    spec = study.run_spec
    if spec is None:
        return []
    words = ", ".join(f"{k} = {v:g} {BOUNDS[k][0] if k in BOUNDS else 's'}"
                      for k, v in spec.to_table().items())
    lines = [f"## Spec: {words}", "",
             "A run meets it when every bound holds (esoservo/runs/spec.py, as `esoservo run` "
             "says \"spec met\"); a run that diverged or failed does not.", ""]
    by_series = coverage(study, records, series, spec_met)
    lines += _fraction_table(study, by_series, "met") + ["", meaning(study), ""]
    bounds = spec_bounds(study)
    lines += ["Each bound alone (runs meeting it):", "",
              "| series | " + " | ".join(f"{k} ({BOUNDS[k][1].format(T=f'{spec.settling_time:g}')})"
                                          .replace("|", "\\|") for k, _ in bounds) + " |",
              "|---" * (len(bounds) + 1) + "|"]
    per_bound = {k: coverage(study, records, series, _bound_met(k)) for k, _ in bounds}
    for lab in by_series:
        lines.append(f"| {lab or 'all'} | " + " | ".join(
            f"{per_bound[k][lab]['met']} / {per_bound[k][lab]['runs']}" for k, _ in bounds) + " |")
    return lines + [""] + _closest_to_missing(study, records)


def _relative_margin(rec):
    """The smallest margin / limit over a verdict's bounds (< 0: missed; NaN: not measured)."""
    margins = [b["margin"] / b["limit"] for b in (rec.get("spec") or {}).get("bounds", {}).values()]
    return min(margins) if margins else math.nan


def _closest_to_missing(study, records, n=3):
    """The runs that miss the spec by most (or come closest to missing it): not ok first, then
    by the smallest relative margin of any bound, with their factor values."""
    unique = [p for p in {p.key: p for p in reversed(study.points)}.values() if p.key in records][::-1]
    with_result = [p for p in unique if records[p.key]["status"] not in RERUN]
    not_ok = [p for p in with_result if records[p.key]["status"] != "ok"]
    ok = sorted((p for p in with_result if records[p.key]["status"] == "ok"
                 and math.isfinite(_relative_margin(records[p.key]))),
                key=lambda p: _relative_margin(records[p.key]))
    worst = (not_ok + ok)[:n]
    if not worst:
        return []
    lines = ["Furthest from the spec (smallest margin / bound of any bound; < 0: missed):", "",
             "| point | status | margin / bound | factors |", "|---|---|---|---|"]
    for p in worst:
        rec = records[p.key]
        margin = f"{_relative_margin(rec):+.1%}" if rec["status"] == "ok" else "-"
        lines.append(f"| {p.index} | {rec['status']} | {margin} | {_describe_point(study, p)} |")
    return lines + [""]



def _describe_point(study, p):
    parts = []
    for f in study.factors:
        v = p.values[f.name]
        parts.append(f"{f.name} = {v:.4g}{' ' + f.unit if f.unit else ''}"
                     if isinstance(v, float) else f"{f.name} = {v}")
    return ", ".join(parts)


def _extremes(study, points, series, metric, value, records, n=3):
    """The worst points (not ok first, then the largest metric) and the best, with their
    factor values."""
    unique = list({p.key: p for p in reversed(points)}.values())[::-1]   # a design may repeat a point
    ok = sorted((p for p in unique if np.isfinite(value(p, metric))), key=lambda p: value(p, metric))
    not_ok = [p for p in unique if records[p.key]["status"] != "ok"]
    worst = (not_ok + ok[::-1])[:n]
    if not worst:
        return []
    lines = ["| | point | " + metric + " | factors |", "|---|---|---|---|"]
    for rank, p in enumerate(worst, 1):
        v = records[p.key]["status"] if records[p.key]["status"] != "ok" else _fmt(value(p, metric))
        lines.append(f"| worst {rank} | {p.index} | {v} | {_describe_point(study, p)} |")
    if ok:
        lines.append(f"| best | {ok[0].index} | {_fmt(value(ok[0], metric))} | "
                     f"{_describe_point(study, ok[0])} |")
    return lines + [""]


def _sensitivity_lines(study, records, series):
    result = analyse(study, records, _series(study, study.points)[0])   # every point: a partial run too
    if not result:
        return []
    sobol = study.design == "sobol"
    n = study.samples
    lines = [f"## Sensitivity ({'Sobol, Saltelli sampling' if sobol else 'Morris elementary effects'}, "
             f"N = {n}, SALib)", ""]
    for metric, by_series in result.items():
        for lab, r in by_series.items():
            lines += [f"### {metric}{' -- ' + lab if lab else ''}", ""]
            if not r["rows"]:
                lines += [r["note"], ""]
                continue
            if sobol:
                lines += ["| rank | factor | first order S1 | 95 % +- | total ST | 95 % +- |",
                          "|---|---|---|---|---|---|"]
                lines += [f"| {i} | {row['factor']} | {row['S1']:.3f} | {row['S1_conf']:.3f} | "
                          f"{row['ST']:.3f} | {row['ST_conf']:.3f} |" for i, row in enumerate(r["rows"], 1)]
            else:
                unit = study.units.get(metric, "")
                lines += [f"| rank | factor | mu* [{unit}] | 95 % +- | sigma [{unit}] |",
                          "|---|---|---|---|---|"]
                lines += [f"| {i} | {row['factor']} | {row['mu_star']:.3g} | {row['mu_star_conf']:.3g} | "
                          f"{row['sigma']:.3g} |" for i, row in enumerate(r["rows"], 1)]
            lines.append("")
    return lines
