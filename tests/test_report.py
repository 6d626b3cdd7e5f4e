"""`esoservo report DIR`: the decimation keeps every slice's extremes; the page is one
self-contained file (no network); a run's, several runs', a tune's and a study's folders give
the figures and tables they should; opened in headless Chromium (Debian's chromium; skipped,
saying why, where it is absent) the plots render with no script error, in the expected
number, and a screenshot is saved and is not blank."""
from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from esoservo import api
from esoservo.cli import main
from esoservo.report import ReportError, read_folder, write_report
from esoservo.report.figures import decimate, points_per_trace
from esoservo.report.page import build

REPO = Path(__file__).resolve().parent.parent
EXAMPLE_STUDY = REPO / "examples" / "observer_gain.toml"
MOTOR = Path(__file__).parent / "data" / "motor_example.toml"
CHROMIUM = shutil.which("chromium") or (shutil.which("chromium-browser"))


# ---- the decimation ------------------------------------------------------------------------
def test_decimation_keeps_each_slices_minimum_and_maximum():
    rng = np.random.default_rng(5)
    n, points = 100_003, 1000
    t = np.linspace(0.0, 10.0, n)
    y = np.sin(t) + 1e-3 * rng.standard_normal(n)
    y[31_337], y[77_001] = 5.0, -4.0                       # one-sample spikes
    y[50_000:50_010] = np.nan                              # a gap
    keep = decimate(t, y, points)
    assert np.all(np.diff(keep) > 0) and keep[0] == 0 and keep[-1] == n - 1
    assert len(keep) <= points + 2
    assert 31_337 in keep and 77_001 in keep
    # every one of the points // 2 slices (ceil(n / slices) samples each) keeps its extremes
    size = -(-n // (points // 2))
    for start in range(0, n, size):
        chunk = y[start:start + size]
        if np.all(np.isnan(chunk)):
            continue
        kept = y[keep[(keep >= start) & (keep < start + size)]]
        assert np.nanmax(kept) == np.nanmax(chunk) and np.nanmin(kept) == np.nanmin(chunk)
    assert list(decimate(t[:900], y[:900], points)) == list(range(900))   # short: every sample
    assert points_per_trace(1) == 4000 and points_per_trace(600) == 500


# ---- folders and pages ---------------------------------------------------------------------
@pytest.fixture
def workspace(scenario_dir, monkeypatch):
    monkeypatch.chdir(scenario_dir.parent)
    return scenario_dir.parent


@pytest.fixture
def run_dir(workspace, tmp_path):
    return api.run("case1_ofceso", stop_time=0.6, out=tmp_path / "run").out


def _figures(markup: str) -> list[dict]:
    """The plotly figures of a page: the data and layout given to each Plotly.newPlot, the
    arrays decoded (plotly writes numpy arrays as base64 "bdata" of their dtype)."""
    import base64
    decoder, found = json.JSONDecoder(), []

    def arrays(x):
        if isinstance(x, dict) and "bdata" in x and "dtype" in x:
            return np.frombuffer(base64.b64decode(x["bdata"]), dtype=x["dtype"]).tolist()
        if isinstance(x, dict):
            return {k: arrays(v) for k, v in x.items()}
        return [arrays(v) for v in x] if isinstance(x, list) else x

    for m in re.finditer(r'Plotly\.newPlot\(\s*"(figure-\d+)",\s*', markup):
        data, end = decoder.raw_decode(markup, m.end())
        layout, _ = decoder.raw_decode(markup, markup.index("{", end))
        found.append({"id": m.group(1), "data": arrays(data), "layout": layout})
    return found


def test_a_runs_page_is_self_contained_with_its_traces_metrics_and_units(run_dir):
    path = write_report(run_dir)
    assert path == run_dir / "report.html"
    markup = path.read_text(encoding="utf-8")
    # no network: no script, style or image is fetched (plotly.js is inlined)
    assert not re.search(r'<(script|img|link|iframe)[^>]+(src|href)="(https?:)?//', markup)
    assert "<script src" not in markup and len(markup) > 3_000_000   # plotly.js is in it
    assert not [p for p in run_dir.iterdir() if ".part" in p.name or p.name.startswith(".")]
    figs = _figures(markup)
    assert len(figs) == 1
    data = figs[0]["data"]
    recorded = json.loads((run_dir / "run.json").read_text())["record"]
    assert [d["name"] for d in data] == recorded              # a panel per recorded column
    assert all(len(d["x"]) == 3001 for d in data)              # 3,001 rows: all kept (< 4,000)
    metrics = json.loads((run_dir / "metrics.json").read_text())
    for name, value in metrics["metrics"].items():
        if isinstance(value, float):
            assert f"<td>{name}</td><td class=\"num\">{value:.4g}</td><td>{metrics['units'][name]}</td>" in markup
    assert metrics["windows"]                  # a 0.6 s run does not fill the 10 s windows:
    for note in metrics["windows"].values():   # each note is on the page
        assert html.escape(note) in markup
    assert "Every recorded row (3,001 per run)" in markup


def test_long_traces_are_decimated_and_the_page_says_so(workspace, tmp_path):
    run = api.run("case1_ofceso", stop_time=4.0, out=tmp_path / "long")   # 20,001 rows
    markup, count = build(read_folder(run.out))
    data = _figures(markup)[0]["data"]
    assert count == 1 and all(len(d["x"]) <= 4002 for d in data)
    z1 = next(d for d in data if d["name"] == "controller.z1")
    assert max(z1["y"]) == run["controller.z1"].max() and min(z1["y"]) == run["controller.z1"].min()
    assert "each trace keeps at most 4,000 of its samples" in markup and "20,001 rows" in markup


def test_several_runs_overlaid_with_a_metrics_row_each(workspace, tmp_path, capsys):
    """A folder of runs (as reproduce writes one per case): one figure, a line per run in each
    panel, one legend entry per run, a metrics row per run."""
    for name in ("case1_ofceso", "case1_pid"):
        api.run(name, stop_time=0.5, out=tmp_path / "cases" / name)
    contents = read_folder(tmp_path / "cases")
    assert list(contents.runs) == ["case1_ofceso", "case1_pid"] and contents.command == "runs"
    markup, count = build(contents)
    data = _figures(markup)[0]["data"]
    assert count == 1 and len(data) == 2 * 9
    assert [d["name"] for d in data if d["showlegend"]] == ["case1_ofceso", "case1_pid"]
    assert markup.count("<tr><td>case1_") == 2 * 2        # the runs table, the metrics table
    assert main(["report", str(tmp_path / "cases")]) == 0      # the command writes the same page
    assert capsys.readouterr().out == f"wrote {tmp_path / 'cases' / 'report.html'}\n"
    assert len(_figures((tmp_path / "cases" / "report.html").read_text())[0]["data"]) == 18


def test_a_folder_without_output_is_one_line_exit_2(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    for folder, words in ((tmp_path / "empty", "holds no output of esoservo run, reproduce, tune or study"),
                          (tmp_path / "nothing", "not a folder")):
        with pytest.raises(ReportError, match=words):
            read_folder(folder)
        assert main(["report", str(folder)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0] and err[0].startswith("esoservo: error: ")
    assert not (tmp_path / "empty" / "report.html").exists()


# ---- in headless Chromium ------------------------------------------------------------------
PROBE = """<script>
window.__errors = [];
window.addEventListener('error', function (e) { window.__errors.push('error: ' + e.message); });
(function () { var original = console.error; console.error = function () {
  window.__errors.push('console.error: ' + Array.prototype.join.call(arguments, ' '));
  original.apply(console, arguments); }; })();
window.addEventListener('load', function () { setTimeout(function () {
  var root = document.documentElement, plots = document.querySelectorAll('.js-plotly-plot');
  root.setAttribute('data-errors', JSON.stringify(window.__errors));
  root.setAttribute('data-plots', plots.length);
  root.setAttribute('data-main-svg', document.querySelectorAll('.js-plotly-plot .main-svg').length);
  root.setAttribute('data-panels', JSON.stringify(Array.prototype.map.call(plots,
    function (p) { return p.querySelectorAll('g.cartesianlayer > g.subplot').length; })));
  root.setAttribute('data-points', document.querySelectorAll('.js-plotly-plot g.points path.point').length);
}, 300); });
</script>"""


def render(report: Path, screenshot: Path, tmp_path: Path) -> dict:
    """Open `report` in headless Chromium with the probe above injected first in its head (it
    records script errors and counts what was drawn), no network (every host name fails to
    resolve); the DOM's counts and a screenshot."""
    if CHROMIUM is None:
        pytest.skip("chromium is not installed (Debian: apt-get install chromium): the report "
                    "is not opened in a browser here")
    probe = report.with_name("probe-" + report.name)   # beside it: its relative links as they are
    probe.write_text(report.read_text(encoding="utf-8").replace("<head>", "<head>" + PROBE, 1),
                     encoding="utf-8")
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--disable-extensions", f"--user-data-dir={tmp_path / 'chromium-profile'}",
           "--host-resolver-rules=MAP * ~NOTFOUND", "--hide-scrollbars", "--window-size=1280,1800",
           "--virtual-time-budget=2000", f"--screenshot={screenshot}", "--dump-dom", probe.as_uri()]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=180,
                          env={**os.environ, "HOME": str(tmp_path)})
    probe.unlink()
    m = re.search(r"<html[^>]*>", done.stdout)
    assert done.returncode == 0 and m, (done.returncode, done.stderr[-2000:])
    attributes = dict(re.findall(r'(data-[a-z-]+)="([^"]*)"', m.group(0)))
    assert "data-plots" in attributes, ("the probe did not run", done.stderr[-2000:])
    decode = lambda text: json.loads(text.replace("&quot;", '"'))   # noqa: E731
    uncaught = [line for line in done.stderr.splitlines() if "Uncaught" in line]
    return {"errors": decode(attributes["data-errors"]) + uncaught,
            "plots": int(attributes["data-plots"]), "main_svg": int(attributes["data-main-svg"]),
            "panels": decode(attributes["data-panels"]), "points": int(attributes["data-points"])}


def _not_blank(png: Path) -> float:
    """The fraction of the screenshot's pixels that are not white (a blank page: 0)."""
    import matplotlib.image
    pixels = matplotlib.image.imread(png)[..., :3]
    return float(np.mean(np.any(pixels < 0.95, axis=-1)))


def test_a_tune_and_its_run_render_in_chromium(workspace, tmp_path):
    """A tune's folder with its scenario run below it (the report's tune section says so):
    the trials figure and the run's traces, a panel per recorded column."""
    tuned = api.tune(MOTOR, out=tmp_path / "tune", log=None)
    assert tuned.met
    run = api.run(tuned.scenario, out=tmp_path / "tune" / "run")
    path = api.report(tmp_path / "tune")
    shot = tmp_path / "tune.png"
    seen = render(path, shot, tmp_path)
    assert seen["errors"] == []
    assert seen["plots"] == 2                                # trials, traces
    assert seen["panels"] == [1, len(run.names)]
    assert seen["main_svg"] >= 2 * seen["plots"]              # plotly's layers of each plot drawn
    assert seen["points"] >= len(tuned.doc["trials"])         # the trials' markers
    assert shot.stat().st_size > 20_000 and _not_blank(shot) > 0.05
    markup = path.read_text()
    assert "spec <span class=\"met\">met</span>" in markup and "<h3>bode.png</h3>" in markup


def test_a_studys_points_render_in_chromium_and_link_their_runs(workspace, tmp_path):
    study = tmp_path / "observer_gain.toml"   # the example, its scenario the tests' copy
    study.write_text(EXAMPLE_STUDY.read_text().replace('"../scenarios/', f'"{workspace}/scenarios/'))
    points = api.study(study, out=tmp_path / "study", log=None)
    assert points.counts == {"ok": 8}
    path = api.report(points.out)
    markup = path.read_text()
    # the metrics a point has values of (the after-5 s ones have none in 4 s runs): a figure
    # each, a panel per factor; then the stored traces
    with_values = [m for m in points.study.metric_names
                   if any(np.isfinite(r[m]) for r in points.rows)]
    without = set(points.study.metric_names) - set(with_values)
    assert without and all("after_5s" in m for m in without)
    figs = _figures(markup)
    assert len(figs) == len(with_values) + 1
    first = figs[0]["data"]
    hover = [t for d in first for t in d["text"]]
    for rec in points.records.values():   # each point's hover names its parameters and run
        alpha = float(rec["overrides"]["controller.alpha"])
        assert sum(f"alpha = {alpha:g}" in t and f"runs/{rec['key']}.json" in t for t in hover) == 2
        given = ", ".join(f"{k} = {v}" for k, v in rec["overrides"].items())   # e.g. controller.beta
        assert sum(given in t for t in hover) == 2
        assert (path.parent / "runs" / f"{rec['key']}.json").is_file()
        assert f'<a href="runs/{rec["key"]}.json">' in markup
    assert {c for d in first for c in d["customdata"]} == {f"runs/{k}.json" for k in points.records}
    shot = tmp_path / "study.png"
    seen = render(path, shot, tmp_path)
    assert seen["errors"] == []
    assert seen["plots"] == len(with_values) + 1
    assert seen["panels"] == [2] * len(with_values) + [1]    # alpha and law; the one traced signal
    assert seen["points"] == 2 * 8 * len(with_values)        # every point in both panels
    assert _not_blank(shot) > 0.05


def test_a_runs_spec_verdict_is_a_table_of_its_bounds(run_dir):
    """A run that stored its [spec] verdict (Verdict.to_dict() in metrics.json): the page says
    met or MISSED and lists each bound's value, limit and margin, as the verdict has them."""
    from esoservo.cosim import read_csv
    from esoservo.runs.spec import Spec
    spec = Spec.from_table({"settling_time": 0.3, "max_error": 1e-3, "max_chatter": 1e-6})
    verdict = spec.result_verdict(read_csv(run_dir / "result.csv"))
    assert [b.met for b in verdict.bounds] == [False, False]   # case 1's error and chattering
    doc = json.loads((run_dir / "metrics.json").read_text())
    doc["spec"] = verdict.to_dict()
    (run_dir / "metrics.json").write_text(json.dumps(doc))
    markup = write_report(run_dir).read_text()
    assert 'Spec: <span class="missed">MISSED</span>' in markup
    for b in verdict.bounds:
        assert (f"<td>{b.key}</td><td>{html.escape(b.what)}</td><td class=\"num\">{b.value:.4g}</td>"
                f"<td class=\"num\">{b.limit:.4g}</td><td class=\"num\">{b.margin:.3g}</td>") in markup
