"""The report's HTML page: the folder's tables (metrics with units, the spec verdict, a tune's
gains and verification, a study's points with links to their stored runs) around the plotly
figures, plotly.js inlined once in the head; written atomically as DIR/report.html."""
from __future__ import annotations

import base64
import html
import math
import time
from pathlib import Path

from esoservo.base.files import atomic_write
from esoservo.report import figures
from esoservo.report.folder import Contents, read_folder

REPORT = "report.html"
TABLE_ROWS = 1000          # at most this many points in a study's table (all: runs.csv)

STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1200px; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.25em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
h3 { font-size: 1.05em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.met { color: #1a7f37; font-weight: bold; } .missed { color: #c62828; font-weight: bold; }
.note { color: #555; font-size: 0.9em; } pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; }
img { max-width: 100%; } .wide { overflow-x: auto; }
"""
# a click on a point or line that carries a link (a study's stored run) opens it
CLICK_SCRIPT = ("var plot = document.getElementById('{plot_id}');"
                "plot.on('plotly_click', function (event) {"
                " var p = event.points && event.points[0];"
                " if (p && typeof p.customdata === 'string') { window.open(p.customdata, '_blank'); } });")


def _e(text) -> str:
    return html.escape(str(text))


def _num(value, digits: int = 4) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return "-" if value is None else _e(value)
    if isinstance(value, float) and not math.isfinite(value):
        return "-" if math.isnan(value) else _e(str(value))
    return f"{value:.{digits}g}"


def _table(head, rows, numeric=()) -> str:
    """An HTML table; cells are escaped text unless given as ("html", markup)."""
    out = ["<table><tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>"]
    for row in rows:
        cells = []
        for j, cell in enumerate(row):
            css = ' class="num"' if j in numeric else ""
            cells.append(f"<td{css}>{cell[1] if isinstance(cell, tuple) else _e(cell)}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    return "\n".join(out + ["</table>"])


class Page:
    """The page's parts, in order, and its figures (each a div of plotly's)."""

    def __init__(self):
        self.parts: list[str] = []
        self.figures = 0

    def add(self, markup: str):
        self.parts.append(markup)

    def figure(self, fig, clickable: bool = False):
        self.figures += 1
        self.parts.append(fig.to_html(full_html=False, include_plotlyjs=False, config=figures.CONFIG,
                                      div_id=f"figure-{self.figures}",
                                      post_script=CLICK_SCRIPT if clickable else None))

    def html(self, title: str) -> str:
        import plotly
        from plotly.offline import get_plotlyjs
        return "\n".join([
            "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
            f"<title>{_e(title)}</title>", f"<style>{STYLE}</style>",
            # plotly.js inlined (plotly's include_plotlyjs=True, once for every figure):
            # the page opens with no network
            f'<script type="text/javascript">{get_plotlyjs()}</script>',
            "</head><body>", f"<h1>{_e(title)}</h1>",
            f'<p class="note">Written by <code>esoservo report</code> at '
            f'{time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())}. Self-contained: plotly.js '
            f'{_e(plotly.__version__)} is inlined, the page needs no network. Figures: drag to zoom, '
            "double-click to reset, hover for values; units SI, radians.</p>",
            *self.parts, "</body></html>", ""])


def _verdict_html(verdict) -> str:
    head = (f'<p>Spec: <span class="{"met" if verdict.met else "missed"}">'
            f'{"met" if verdict.met else "MISSED"}</span>'
            + (f" ({_e(verdict.empty_window)})" if verdict.empty_window else "") + "</p>")
    rows = [(b.key, b.what, _num(b.value), _num(b.limit), _num(b.margin, 3), b.unit,
             ("html", f'<span class="{"met" if b.met else "missed"}">{"met" if b.met else "MISSED"}</span>'))
            for b in verdict.bounds]
    return head + _table(["bound", "what", "value", "limit", "margin", "unit", "verdict"], rows,
                         numeric=(2, 3, 4))


def _state(run) -> str:
    return "completed" if run.metadata.get("completed", True) else \
        '<span class="missed">partial: the run did not complete</span>'


def _runs_section(page: Page, runs: dict):
    if len(runs) == 1:
        (label, run), = runs.items()
        page.add(f"<h2>Run: {_e(run.description or label or run.out.name)}</h2><p class=\"note\">"
                 f"{len(run.time):,} rows of {_e(run.result_file.name)} in "
                 f"{_e(run.out.name if label else run.out)}, {_state(run)}</p>")
        if run.verdict is not None:
            page.add(_verdict_html(run.verdict))
        rows = [(k, _num(v), run.metric_units.get(k, ""), run.windows.get(k, ""))
                for k, v in run.metrics.items()]
        if rows:
            page.add(_table(["metric", "value", "unit", "window"], rows, numeric=(1,)))
        for w in run.warnings:
            page.add(f'<p class="note">warning: {_e(w)}</p>')
    else:
        page.add("<h2>Runs</h2>" + _table(
            ["run", "description", "rows", "state", "spec"],
            [(label, run.description, f"{len(run.time):,}", ("html", _state(run)),
              ("html", "-" if run.verdict is None else
               f'<span class="{"met" if run.verdict.met else "missed"}">{"met" if run.verdict.met else "MISSED"}</span>'))
             for label, run in runs.items()], numeric=(2,)))
        names = []
        for run in runs.values():
            names += [k for k in run.metrics if k not in names]
        units = {k: u for run in runs.values() for k, u in run.metric_units.items()}
        head = ["run"] + [f"{k} [{units[k]}]" if units.get(k) else k for k in names]
        rows = [[label] + [_num(run.metrics.get(k)) for k in names] for label, run in runs.items()]
        page.add('<h3>Metrics</h3><div class="wide">' + _table(head, rows, numeric=range(1, len(head)))
                 + "</div>")
        for label, run in runs.items():
            if run.verdict is not None:
                page.add(f"<h3>Spec of {_e(label)}</h3>" + _verdict_html(run.verdict))
            for w in run.warnings:
                page.add(f'<p class="note">{_e(label)}: warning: {_e(w)}</p>')
    traces = sum(len(r.columns) for r in runs.values())
    points = figures.points_per_trace(traces)
    fig, decimated = figures.traces_figure(runs, points)
    rows = max(len(r.time) for r in runs.values())
    page.add("<h3>Traces</h3><p class=\"note\">"
             + (f"Decimated for the page: each trace keeps at most {points:,} of its samples, the "
                f"minimum and maximum of each of {points // 2:,} equal slices (peaks and chattering "
                f"bands stay visible); the result files hold every one of the up to {rows:,} rows."
                if decimated else f"Every recorded row ({rows:,} per run).")
             + (" Click a run in the legend to hide or show it in every panel." if len(runs) > 1 else "")
             + "</p>")
    page.figure(fig)


def _tune_section(page: Page, tune, has_runs: bool):
    doc = tune.doc
    spec = doc.get("spec", {})
    met = bool(spec.get("met"))
    page.add(f"<h2>Tune ({_e(doc.get('law', ''))})</h2><p>Motor file {_e(doc.get('motor_file', ''))}: "
             f'spec <span class="{"met" if met else "missed"}">{"met" if met else "NOT met"}</span>'
             + (f"; binding limit {_e(spec.get('binding_limit'))}: {_e(spec.get('why', ''))}"
                if not met and spec.get("binding_limit") else "") + "</p>")
    units = doc.get("gain_units", {})
    chosen = doc.get("final") or doc.get("best_attempt")
    if chosen:
        title = "Final tuning" if doc.get("final") else "Best attempt (does NOT meet the spec)"
        rows = [(k, _num(v), figures.unit_text(units.get(k))) for k, v in chosen.get("gains", {}).items()]
        rows.append(("Ts", _num(chosen.get("Ts_s")), "s"))
        page.add(f"<h3>{title}</h3>" + _table(["parameter", "value", "unit"], rows, numeric=(1,)))
    ver = doc.get("verification")
    if ver:
        rows = [("max |x1d - theta_true| after the settling time", _num(ver.get("max_error")), "rad",
                 _num(spec.get("max_error_rad"))),
                ("RMS error after the settling time", _num(ver.get("rms_error")), "rad", ""),
                ("chattering: mean |u_k - u_(k-1)| after the settling time", _num(ver.get("chatter")), "V",
                 _num(spec.get("max_chatter_V"))),
                ("peak error (whole run)", _num(ver.get("peak_error")), "rad", ""),
                ("max |u|", _num(ver.get("u_peak")), "V", ""),
                ("fraction of samples at the voltage limit", _num(ver.get("saturated")), "", "0")]
        page.add(f"<h3>Verification (scenario.toml; settling time {_num(spec.get('settling_time_s'))} s)</h3>"
                 + _table(["metric", "value", "unit", "spec"], rows, numeric=(1, 3)))
    for w in doc.get("warnings", []):
        page.add(f'<p class="note">warning: {_e(w)}</p>')
    page.add('<p class="note">tune keeps no traces of its runs: <code>esoservo run DIR/scenario.toml '
             '--out DIR/run</code>, then <code>esoservo report DIR</code>, adds them here.</p>'
             if doc.get("final") and not has_runs else "")
    fig = figures.trials_figure(doc)
    if fig is not None:
        page.add(f"<h3>Refinement runs ({len(doc['trials'])})</h3><p class=\"note\">Each run of our "
                 "FMUs against the spec (dashed); hover a run for its gains and sample time.</p>")
        page.figure(fig)
    for image in tune.images:
        data = base64.b64encode(image.read_bytes()).decode()
        page.add(f"<h3>{_e(image.name)}</h3><img alt=\"{_e(image.name)}\" src=\"data:image/png;base64,{data}\">")
    if tune.markdown:
        page.add(f"<details><summary>tuning.md</summary><pre>{_e(tune.markdown)}</pre></details>")


def _study_section(page: Page, study):
    counts = {}
    for r in study.rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    page.add(f"<h2>Study</h2><p>{len(study.rows)} points in runs.csv ("
             + ", ".join(f"{n} {_e(s)}" for s, n in counts.items()) + f"), {len(study.records)} "
             "stored runs. Hover a point for its parameters; a click opens its stored run "
             "(runs/&lt;key&gt;.json: overrides, status, metrics, trace), the same link as in "
             "the table below.</p>")
    empty = [m for m in study.metrics if not any(
        isinstance(r.get(m[0]), float) and math.isfinite(r[m[0]]) for r in study.rows)]
    if empty:
        page.add('<p class="note">No point has a value of ' + ", ".join(_e(m[0]) for m in empty)
                 + " (e.g. a window after the runs' end): no figure.</p>")
    for metric in (m for m in study.metrics if m not in empty):
        fig, missing = figures.study_figure(study, metric)
        page.add(f"<h3>{_e(figures.axis_label(*metric))}</h3>"
                 + (f'<p class="note">{missing} points without a value (not ok or NaN) are not '
                    "drawn; the table lists them.</p>" if missing else ""))
        page.figure(fig, clickable=True)
    fig, traced, shown = figures.study_traces_figure(study)
    if fig is not None:
        page.add(f"<h3>Stored traces</h3><p class=\"note\">{shown} of the {traced} points' stored "
                 "traces (down-sampled by the study's [trace] points); hover a line for its point, "
                 "click to open its run.</p>")
        page.figure(fig, clickable=True)
    head = ["point"] + [figures.axis_label(f, u) for f, u in study.factors] + ["status", "reason", "run"]
    rows = [[r["point"]] + [figures.value_text(r[f]) for f, _ in study.factors]
            + [r["status"], r["reason"], ("html", f'<a href="{_e(study.link(r["key"]))}">{_e(r["key"])}</a>'
                                          if r["key"] in study.records else _e(r["key"]))]
            for r in study.rows[:TABLE_ROWS]]
    page.add("<h3>Points</h3>" + ("" if len(study.rows) <= TABLE_ROWS else
                                  f'<p class="note">The first {TABLE_ROWS} of {len(study.rows)}; '
                                  "all are in runs.csv.</p>") + _table(head, rows))
    if study.summary:
        page.add(f"<details><summary>summary.md</summary><pre>{_e(study.summary)}</pre></details>")


def build(contents: Contents) -> tuple[str, int]:
    """(the page's HTML, its number of figures)."""
    page = Page()
    if contents.tune is not None:
        _tune_section(page, contents.tune, bool(contents.runs))
    if contents.study is not None:
        _study_section(page, contents.study)
    if contents.runs:
        _runs_section(page, contents.runs)
    title = f"esoservo {contents.command}: {contents.folder.resolve().name}"
    return page.html(title), page.figures


def write_report(folder) -> Path:
    """DIR/report.html of the output folder `folder` (esoservo.report.folder.read_folder
    says what it may hold), written atomically; its path."""
    contents = read_folder(folder)
    markup, _ = build(contents)
    path = Path(folder) / REPORT
    atomic_write(path, markup.encode("utf-8"))
    return path
