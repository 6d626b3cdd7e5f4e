"""The report's plotly figures: a run's traces (one panel per recorded column, the time axes
linked), a study's metric against each factor (hover: the point's parameters; click: its
stored run), a study's stored traces, a tune's trials against the spec.

Long traces are decimated for the page, never averaged: each trace keeps the minimum and the
maximum of each of `points / 2` equal slices of its samples (and the first and last), so
peaks, chattering bands and spikes stay visible at any zoom level the page allows.
"""
from __future__ import annotations

import math

import numpy as np

from esoservo.runs.metrics import heading as axis_label   # a name [unit]; none for "1"
from esoservo.runs.metrics import unit_text

TRACE_POINTS = 4000        # at most this many points per trace of one run
PAGE_POINTS = 240_000      # at most this many trace points in a page (SVG stays responsive)
STUDY_TRACES = 200         # at most this many stored traces of a study in one figure
PANEL_HEIGHT = 170         # px per panel of stacked traces
CONFIG = {"displaylogo": False, "responsive": True, "scrollZoom": False}


def decimate(time, values, points: int):
    """(indices into time/values) of the min-max decimation to about `points` samples: the
    first and last sample and, in each of points // 2 equal slices, its minimum and maximum
    (in time order). All indices when there are no more than `points` samples."""
    n = len(values)
    if n <= points:
        return np.arange(n)
    slices = max(points // 2, 1)
    size = math.ceil(n / slices)
    padded = np.pad(np.asarray(values, dtype=float), (0, slices * size - n), mode="edge")
    blocks = padded.reshape(slices, size)
    nan = np.isnan(blocks)   # a NaN is no extreme (a slice of NaN only keeps its first: a gap)
    low = np.argmin(np.where(nan, np.inf, blocks), axis=1)
    high = np.argmax(np.where(nan, -np.inf, blocks), axis=1)
    offsets = np.arange(slices) * size
    keep = np.concatenate(([0, n - 1], offsets + low, offsets + high))
    return np.unique(np.clip(keep, 0, n - 1))


def points_per_trace(traces: int) -> int:
    """The decimation target of each of `traces` traces in one page."""
    return int(max(500, min(TRACE_POINTS, PAGE_POINTS // max(traces, 1))))


def traces_figure(runs: dict, points: int):
    """One figure: a panel per recorded column (of any run), a line per run in it, the time
    axes linked (zoom one, all follow). runs: {label: RunFiles}. Returns (figure, decimated):
    decimated True when some trace has fewer points than its run."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots
    names = []
    for run in runs.values():
        names += [n for n in run.columns if n not in names]
    fig = make_subplots(rows=len(names), cols=1, shared_xaxes=True,
                        vertical_spacing=min(0.04, 0.3 / max(len(names), 1)))
    decimated = False
    palette = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2",
               "#7f7f7f", "#bcbd22", "#17becf")
    for i, (label, run) in enumerate(runs.items()):
        color = palette[i % len(palette)]
        shown = False
        for row, name in enumerate(names, 1):
            if name not in run.columns:
                continue
            values = run.columns[name]
            keep = decimate(run.time, values, points)
            decimated = decimated or len(keep) < len(values)
            unit = run.units.get(name, "")
            fig.add_trace(go.Scatter(
                x=run.time[keep], y=np.asarray(values, dtype=float)[keep], mode="lines",
                name=label or name, legendgroup=label, showlegend=len(runs) > 1 and not shown,
                line={"width": 1.2, "color": color},
                hovertemplate=(f"{label + ': ' if label else ''}{name}<br>t = %{{x:.6g}} s<br>"
                               f"%{{y:.6g}} {unit}<extra></extra>")), row=row, col=1)
            shown = True
    for row, name in enumerate(names, 1):
        unit = next((r.units.get(name, "") for r in runs.values() if name in r.columns), "")
        fig.update_yaxes(title_text=axis_label(name, unit), title_font={"size": 11}, row=row, col=1)
    fig.update_xaxes(title_text="time [s]", row=len(names), col=1)
    fig.update_layout(height=PANEL_HEIGHT * len(names) + 90, margin={"l": 80, "r": 20, "t": 30, "b": 50},
                      hovermode="closest", legend={"orientation": "h", "y": 1.0, "yanchor": "bottom"})
    return fig, decimated


def _log_axis(values) -> bool:
    x = np.asarray([v for v in values if isinstance(v, float) and math.isfinite(v)])
    return len(x) > 1 and bool(np.all(x > 0)) and x.max() / x.min() > 100


def study_figure(study, metric: tuple[str, str]):
    """A metric against each factor (a panel per factor, the y axes shared), a marker per
    point that has the metric; colour: the series (the values of the factors that are not
    numbers, e.g. the law). Hover: every factor's value, status, the metric; customdata: the
    stored point's file (the page opens it on click). Returns (figure, not plotted count)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots
    name, unit = metric
    factors = study.factors
    levels = [f for f, _ in factors if not all(isinstance(r[f], float) for r in study.rows)]
    fig = make_subplots(rows=1, cols=max(len(factors), 1), shared_yaxes=True,
                        horizontal_spacing=0.06 if len(factors) < 4 else 0.03)
    ok = [r for r in study.rows if isinstance(r.get(name), float) and math.isfinite(r[name])]
    series = {}
    for r in ok:
        series.setdefault(" / ".join(str(r[f]) for f in levels), []).append(r)
    palette = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2")
    for col, (factor, factor_unit) in enumerate(factors, 1):
        for i, (label, rows) in enumerate(series.items()):
            text = ["<br>".join([f"point {r['point']} ({r['status']})"]
                                + [f"{f} = {value_text(r[f])} {unit_text(u)}".rstrip() for f, u in factors]
                                + [f"{name} = {r[name]:.4g} {unit_text(unit)}".rstrip()]
                                + _overrides(study, r["key"])
                                + [f"click: {study.link(r['key'])}"]) for r in rows]
            fig.add_trace(go.Scatter(
                x=[r[factor] for r in rows], y=[r[name] for r in rows], mode="markers",
                name=label or name, legendgroup=label, showlegend=bool(label) and col == 1,
                marker={"size": 8, "opacity": 0.8, "color": palette[i % len(palette)],
                        "symbol": ["circle" if r["status"] == "ok" else "x" for r in rows]},
                text=text, hovertemplate="%{text}<extra></extra>",
                customdata=[study.link(r["key"]) for r in rows]), row=1, col=col)
        fig.update_xaxes(title_text=axis_label(factor, factor_unit), row=1, col=col,
                         type="log" if _log_axis([r[factor] for r in ok]) else None)
    fig.update_yaxes(title_text=axis_label(name, unit), row=1, col=1,
                     type="log" if _log_axis([r[name] for r in ok]) else None)
    fig.update_layout(height=360, margin={"l": 80, "r": 20, "t": 30, "b": 60}, hovermode="closest",
                      legend={"orientation": "h", "y": 1.02, "yanchor": "bottom"})
    return fig, len(study.rows) - len(ok)


def _overrides(study, key: str) -> list[str]:
    """The parameters the point's run was given (its stored overrides), for its hover."""
    overrides = (study.records.get(key) or {}).get("overrides")
    if not isinstance(overrides, dict):
        return []
    return ["set: " + ", ".join(f"{k} = {v}" for k, v in list(overrides.items())[:12])]


def study_traces_figure(study, limit: int = STUDY_TRACES):
    """The traces the study stored (its [trace] signals), a line per point (the first `limit`
    points with one), a panel per signal; hover names the point and its factors. None when
    the study stored none. Returns (figure or None, traced count, shown count)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots
    traced = [r for r in study.rows if isinstance((study.records.get(r["key"]) or {}).get("trace"), dict)]
    if not traced:
        return None, 0, 0
    signals = []
    for r in traced:
        signals += [s for s in study.records[r["key"]]["trace"] if s != "time" and s not in signals]
    fig = make_subplots(rows=len(signals), cols=1, shared_xaxes=True, vertical_spacing=0.05)
    shown = traced[:limit]
    for r in shown:
        trace = study.records[r["key"]]["trace"]
        params = ", ".join(f"{f} = {value_text(r[f])}" for f, _ in study.factors)
        for row, signal in enumerate(signals, 1):
            if signal not in trace or "time" not in trace:
                continue
            fig.add_trace(go.Scatter(
                x=trace["time"], y=trace[signal], mode="lines", line={"width": 1},
                name=f"point {r['point']}", legendgroup=str(r["point"]), showlegend=False,
                customdata=[study.link(r["key"])] * len(trace["time"]),
                hovertemplate=(f"point {r['point']}: {params}<br>t = %{{x:.6g}} s<br>{signal} = "
                               f"%{{y:.6g}}<br>click: {study.link(r['key'])}<extra></extra>")),
                row=row, col=1)
    for row, signal in enumerate(signals, 1):
        fig.update_yaxes(title_text=signal, title_font={"size": 11}, row=row, col=1)
    fig.update_xaxes(title_text="time [s]", row=len(signals), col=1)
    fig.update_layout(height=PANEL_HEIGHT * len(signals) + 110, hovermode="closest",
                      margin={"l": 80, "r": 20, "t": 30, "b": 50})
    return fig, len(traced), len(shown)


def trials_figure(doc: dict):
    """A tune's refinement runs: max error against chattering (log-log), a marker per run;
    hover: its gains and Ts; the spec's bounds dashed. None without trials."""
    import plotly.graph_objects as go
    trials = [t for t in doc.get("trials", []) if isinstance(t, dict) and isinstance(t.get("metrics"), dict)]
    if not trials:
        return None
    units = doc.get("gain_units", {})
    x = [t["metrics"].get("chatter") for t in trials]
    y = [t["metrics"].get("max_error") for t in trials]
    text = []
    for i, t in enumerate(trials, 1):
        gains = "<br>".join(f"{k} = {v:.4g} {unit_text(units.get(k))}".rstrip() for k, v in t.get("gains", {}).items())
        text.append(f"run {i}<br>{gains}<br>Ts = {t.get('Ts_s', float('nan')):.4g} s<br>"
                    f"wall time {t.get('wall_time_s', float('nan')):.2f} s")
    fig = go.Figure(go.Scatter(x=x, y=y, mode="markers+text", text=[str(i) for i in range(1, len(trials) + 1)],
                               textposition="top center", hovertext=text,
                               hovertemplate="%{hovertext}<br>chattering %{x:.4g} V<br>"
                                             "max error %{y:.4g} rad<extra></extra>",
                               marker={"size": 10}, name="refinement runs"))
    spec = doc.get("spec", {})
    limit_error, limit_chatter = spec.get("max_error_rad"), spec.get("max_chatter_V")
    numbers = [v for v in x + y if isinstance(v, (int, float))]
    positive = bool(numbers) and len(numbers) == len(x + y) and all(v > 0 for v in numbers)
    xs = [v for v in x if isinstance(v, (int, float))] + ([limit_chatter] if isinstance(limit_chatter, (int, float)) else [])
    ys = [v for v in y if isinstance(v, (int, float))] + ([limit_error] if isinstance(limit_error, (int, float)) else [])
    # the spec's bounds as lines of their own (named in the legend and on hover: plotly's
    # hline/vline annotations land in the wrong place on log axes)
    spread = (lambda v: [min(v) / 3, max(v) * 3]) if positive else (lambda v: [min(v), max(v)])
    if isinstance(limit_error, (int, float)) and xs:
        fig.add_trace(go.Scatter(x=spread(xs), y=[limit_error] * 2, mode="lines",
                                 name=f"spec: max error {limit_error:g} rad",
                                 line={"dash": "dash", "color": "#d62728"}))
    if isinstance(limit_chatter, (int, float)) and ys:
        fig.add_trace(go.Scatter(x=[limit_chatter] * 2, y=spread(ys), mode="lines",
                                 name=f"spec: chattering {limit_chatter:g} V",
                                 line={"dash": "dot", "color": "#d62728"}))
    fig.update_xaxes(title_text="chattering: mean |u_k - u_(k-1)| after the settling time [V]",
                     type="log" if positive else None)
    fig.update_yaxes(title_text="max |x1d - theta_true| after the settling time [rad]",
                     type="log" if positive else None)
    fig.update_layout(height=420, margin={"l": 80, "r": 20, "t": 30, "b": 60},
                      legend={"orientation": "h", "y": 1.02, "yanchor": "bottom"})
    return fig


def value_text(x) -> str:
    if isinstance(x, float):
        return str(int(x)) if x.is_integer() and abs(x) < 1e9 else f"{x:.4g}"
    return str(x)
