"""Figures and a Markdown summary of a study's table, written next to runs.csv.

The factors of levels (e.g. the law) make the series; of the other factors:
one grid factor -> a curve per series; two -> a heat map per series; random factors
(Monte Carlo) -> a histogram and an ECDF per series. Points that are not "ok" are
marked (x on the curves, grey cells in heat maps) and counted in the legends.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from esoservo.cosim.outdir import atomic_file


def _series(study, points):
    """Series label of each point: the level names of its level factors ('' if none)."""
    levels = [f for f in study.factors if f.kind == "levels"]
    return {p.key: " / ".join(str(p.values[f.name]) for f in levels) for p in points}, levels


def _safe(name):
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def _label(study, metric):
    unit = study.units.get(metric)
    return f"{metric} [{unit}]" if unit else metric


def _factor_label(f):
    return f"{f.name} [{f.unit}]" if f.unit else f.name


def _positive_spread(x):
    x = np.asarray([v for v in x if np.isfinite(v) and v > 0])
    return len(x) > 1 and x.max() / x.min() > 100


def study_figures(study, records, out: Path) -> list[Path]:
    """Write the figures for the points that have records; returns the paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    points = [p for p in study.points if p.key in records]
    if not points or not study.figure_metrics:
        return []
    series, _ = _series(study, points)
    labels = list(dict.fromkeys(series[p.key] for p in points))
    grids = [f for f in study.factors if f.kind == "grid"]
    random = [f for f in study.factors if f.kind == "random"]
    paths = []

    def value(p, metric):
        rec = records[p.key]
        if rec["status"] != "ok":
            return math.nan
        v = (rec.get("metrics") or {}).get(metric, math.nan)
        return float(v) if isinstance(v, (int, float)) else math.nan

    for metric in study.figure_metrics:
        path = out / f"fig_{_safe(metric)}.png"
        if random and not grids:
            fig, (ax_h, ax_e) = plt.subplots(1, 2, figsize=(11, 4.2))
            allv = [value(p, metric) for p in points]
            logx = _positive_spread(allv) and all(v > 0 for v in allv if np.isfinite(v))
            finite = np.array([v for v in allv if np.isfinite(v)])
            if logx and len(finite):
                bins = np.geomspace(finite.min(), finite.max(), 40)
            else:
                bins = 40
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
                ax.grid(True, alpha=0.3)
            ax_h.set_ylabel("runs")
            ax_e.set_ylabel("fraction of runs <= x")
            ax_h.legend(fontsize=8)
            ax_e.legend(fontsize=8, loc="lower right")
            fig.suptitle(f"{study.description}: {len(points)} runs")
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
            ax.set_xlabel(_factor_label(g))
            ax.set_ylabel(_label(study, metric))
            if logy:
                ax.set_yscale("log")
            if logx:
                ax.set_xscale("log")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
            ax.set_title(study.description, fontsize=10)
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
                cmap = matplotlib.colormaps["viridis"].copy()
                cmap.set_bad("0.75")
                image = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto",
                                  cmap=cmap, norm=norm, vmin=vmin, vmax=vmax)
                ax.set_xticks(range(len(xs)), [f"{v:.3g}" for v in xs], rotation=45, fontsize=8)
                ax.set_yticks(range(len(ys)), [f"{v:.3g}" for v in ys], fontsize=8)
                ax.set_xlabel(_factor_label(gx))
                if col == 0:
                    ax.set_ylabel(_factor_label(gy))
                if len(xs) <= 8 and len(ys) <= 8:   # the numbers themselves, for reading off
                    for (r, c), v in np.ndenumerate(grid):
                        red, green, blue, _ = image.cmap(image.norm(v)) if np.isfinite(v) else (1, 1, 1, 1)
                        dark = 0.3 * red + 0.6 * green + 0.1 * blue < 0.5
                        ax.text(c, r, f"{v:.2g}" if np.isfinite(v) else "-", ha="center",
                                va="center", fontsize=7, color="w" if dark else "k")
                ax.set_title(lab or metric, fontsize=10)
            if image is not None:
                fig.colorbar(image, ax=list(axes[0]), label=_label(study, metric) + " (grey: not ok)")
            fig.suptitle(study.description, fontsize=10)
            fig.savefig(path, dpi=110)
            plt.close(fig)
            paths.append(path)
            continue
        else:
            continue   # no standard figure for this mix of factors
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(path)
    return paths


def _fmt(v):
    return f"{v:.3g}" if np.isfinite(v) else "-"


def write_summary(study, records, out: Path) -> Path:
    """DIR/summary.md: the figure metrics per series, as the figures show them, in numbers."""
    points = [p for p in study.points if p.key in records]
    series, _ = _series(study, points)
    labels = list(dict.fromkeys(series[p.key] for p in points))
    grids = [f for f in study.factors if f.kind == "grid"]
    random = [f for f in study.factors if f.kind == "random"]
    counts = {s: sum(records[p.key]["status"] == s for p in points)
              for s in ("ok", "diverged", "failed", "timeout", "lost")}
    lines = [f"# {study.description}", "",
             f"{len(points)} of {len(study.points)} points: "
             + ", ".join(f"{n} {s}" for s, n in counts.items() if n) + ".", ""]

    def value(p, metric):
        rec = records[p.key]
        v = (rec.get("metrics") or {}).get(metric, math.nan) if rec["status"] == "ok" else math.nan
        return float(v) if isinstance(v, (int, float)) else math.nan

    def cell(p, metric):
        rec = records[p.key]
        return _fmt(value(p, metric)) if rec["status"] == "ok" else rec["status"]

    for metric in study.figure_metrics:
        lines += [f"## {_label(study, metric)}", ""]
        if random and not grids:
            lines += ["| series | ok / runs | median | 90 % | 95 % | max |", "|---|---|---|---|---|---|"]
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
                lines.append(f"| {x:.4g} | " + " | ".join(cells) + " |")
        elif len(grids) == 2 and not random:
            gx, gy = grids
            xs = list(dict.fromkeys(p.values[gx.name] for p in points))
            ys = list(dict.fromkeys(p.values[gy.name] for p in points))
            for lab in labels:
                lines += [f"{lab}:" if lab else "", "",
                          f"| {_factor_label(gy)} \\ {_factor_label(gx)} | "
                          + " | ".join(f"{x:.3g}" for x in xs) + " |", "|---" * (len(xs) + 1) + "|"]
                for y in ys:
                    cells = []
                    for x in xs:
                        mine = [p for p in points if series[p.key] == lab
                                and p.values[gx.name] == x and p.values[gy.name] == y]
                        cells.append(cell(mine[0], metric) if mine else "")
                    lines.append(f"| {y:.3g} | " + " | ".join(cells) + " |")
                lines.append("")
        lines.append("")
    path = out / "summary.md"
    with atomic_file(path, "w", newline="", encoding="utf-8") as f:
        f.write("\n".join(lines).rstrip() + "\n")
    return path
