"""Sobol' (Saltelli) and Morris designs of esoservo study: the indices of the Ishigami function
(known in closed form) through the whole study machinery (design, points, stored records, the
analysis), and on our loop a ranking that agrees with a one-at-a-time grid."""
import json
import math

import pytest

from esoservo import study as st
from conftest import python_fmus
from conftest import FMUS
from test_study import quiet, write_study


@pytest.fixture(scope="module", autouse=True)
def paper_fmus():
    return python_fmus(FMUS)   # built once per session (conftest)


# Ishigami: f = sin x1 + a sin^2 x2 + b x3^4 sin x1, x_i ~ U(-pi, pi); with a = 7, b = 0.1
# (Ishigami & Homma 1990; Saltelli et al., Global Sensitivity Analysis: The Primer, 2008):
A, B = 7.0, 0.1
_V = A**2 / 8 + B * math.pi**4 / 5 + B**2 * math.pi**8 / 18 + 0.5
_V1 = 0.5 * (1 + B * math.pi**4 / 5) ** 2
_V2 = A**2 / 8
_V13 = B**2 * math.pi**8 * (1 / 18 - 1 / 50)
S1 = {"x1": _V1 / _V, "x2": _V2 / _V, "x3": 0.0}
ST = {"x1": (_V1 + _V13) / _V, "x2": _V2 / _V, "x3": _V13 / _V}

# three settable parameters of the plant stand for x1..x3: each uniform over a range of
# width 2 pi; the fake run maps it back to [-pi, pi] (indices do not change under a shift)
STAND_IN = {"x1": ("plant.B", 1.0), "x2": ("plant.kf", 1.0), "x3": ("plant.l2", 1.0)}


def ishigami_study(tmp_path, design, samples, extra=""):
    body = f'design = "{design}"\n[random]\nsamples = {samples}\nseed = 11\n{extra}'
    for name, (key, low) in STAND_IN.items():
        body += (f'[[factor]]\nname = "{name}"\nkey = "{key}"\n'
                 f'uniform = {{ low = {low}, high = {low + 2 * math.pi!r} }}\n')
    body += '[metrics]\nscenario = false\nsignals = { "plant.omega" = ["final"] }\n'
    body += '[figures]\nmetrics = ["final(plant.omega)"]\n'
    return st.load_study(write_study(tmp_path, body, f"{design}.toml"))


def ishigami(overrides):
    x1, x2, x3 = (float(overrides[key]) - low - math.pi for key, low in STAND_IN.values())
    return math.sin(x1) + A * math.sin(x2) ** 2 + B * x3**4 * math.sin(x1)


@pytest.fixture
def no_fsync(monkeypatch):
    """Thousands of stored points in a few seconds: the durability of each file is another
    test's business (test_study.py), 4 ms of fsync each is not this one's."""
    import os
    monkeypatch.setattr(os, "fsync", lambda fd: None)


def fake_run(scenario, overrides, spec):
    return {"status": "ok", "reason": "", "metrics": {"final(plant.omega)": ishigami(overrides)},
            "trace": None, "wall_time_s": 0.0, "worker": "test"}


def test_sobol_indices_of_the_ishigami_function(tmp_path, monkeypatch, no_fsync):
    s = ishigami_study(tmp_path, "sobol", 2048)
    assert len(s.points) == 2048 * (2 * 3 + 2)
    monkeypatch.setattr(st.runner, "run_point", fake_run)
    out = tmp_path / "out"
    st.run_study(s, out, workers=0, progress=False, log=quiet)
    doc = json.loads((out / "sensitivity.json").read_text())
    rows = doc["final(plant.omega)"][""]["rows"]
    assert [r["factor"] for r in rows] == ["x1", "x2", "x3"]    # by total index
    for r in rows:
        name = r["factor"]
        # within the bootstrap interval (plus a little: SALib's intervals are 95 %) and 0.03
        assert abs(r["S1"] - S1[name]) < max(1.5 * r["S1_conf"], 0.01) and abs(r["S1"] - S1[name]) < 0.03, r
        assert abs(r["ST"] - ST[name]) < max(1.5 * r["ST_conf"], 0.01) and abs(r["ST"] - ST[name]) < 0.03, r
    summary = (out / "summary.md").read_text()
    assert "| x1 | " in summary and "Sobol" in summary
    assert (out / "fig_sensitivity_final_plant.omega_.png").exists()


def test_morris_ranks_the_ishigami_factors(tmp_path, monkeypatch, no_fsync):
    s = ishigami_study(tmp_path, "morris", 200)
    assert len(s.points) == 200 * (3 + 1)
    grid = sorted({round(p.values["x1"] - 1.0, 9) for p in s.points})   # 4 levels over the range
    assert grid == pytest.approx([0, 2 * math.pi / 3, 4 * math.pi / 3, 2 * math.pi])
    monkeypatch.setattr(st.runner, "run_point", fake_run)
    out = tmp_path / "out"
    st.run_study(s, out, workers=0, progress=False, log=quiet)
    rows = json.loads((out / "sensitivity.json").read_text())["final(plant.omega)"][""]["rows"]
    mu = {r["factor"]: r["mu_star"] for r in rows}
    sigma = {r["factor"]: r["sigma"] for r in rows}
    # x2 enters alone and strongly, x1 alone and with x3, x3 only with x1 (its sigma > its mu*)
    assert mu["x1"] > mu["x3"] and mu["x2"] > mu["x3"]
    assert sigma["x3"] > 0.5 * mu["x3"]


def test_a_failed_point_leaves_a_series_without_indices(tmp_path, monkeypatch):
    s = ishigami_study(tmp_path, "sobol", 8)
    victim = s.points[5].overrides

    def run(scenario, overrides, spec):
        row = fake_run(scenario, overrides, spec)
        return dict(row, status="failed", reason="test", metrics={}) if overrides == victim else row
    monkeypatch.setattr(st.runner, "run_point", run)
    st.run_study(s, tmp_path / "out", workers=0, progress=False, log=quiet, limit=3)   # --limit 3
    doc = json.loads((tmp_path / "out" / "sensitivity.json").read_text())
    assert doc["final(plant.omega)"][""]["note"].startswith("no indices: 61 of 64 points not run")
    st.run_study(s, tmp_path / "out", workers=0, progress=False, log=quiet)
    doc = json.loads((tmp_path / "out" / "sensitivity.json").read_text())
    assert doc["final(plant.omega)"][""] == {"rows": [], "note": "no indices: 1 not ok (every row of the design is needed)"}


@pytest.mark.parametrize("body,expected", [
    ('design = "sobol"\n[random]\nsamples = 100\n', "power of 2"),
    ('design = "sobol"\n[random]\nsamples = 8\n[[factor]]\nname = "w0"\nkey = "controller.w0"\nvalues = [1e3]\n',
     "make ['w0'] levels"),
    ('design = "morris"\n[random]\nsamples = 8\n', "needs uniform"),
    ('design = "sobol"\ncombine = "zip"\n[random]\nsamples = 8\n', "combine = \"product\""),
    ('design = "latin"\n[random]\nsamples = 8\n', "accepted: monte_carlo, sobol, morris"),
])
def test_design_mistakes(tmp_path, body, expected):
    two = ('[[factor]]\nname = "m"\nkey = "plant.m"\nnormal = { mean = 0.02, std = 0.001 }\n'
           '[[factor]]\nname = "B"\nkey = "plant.B"\nuniform = { low = 8.0, high = 12.0 }\n')
    with pytest.raises(st.StudyError, match=expected.replace("[", r"\[").replace("(", r"\(")):
        st.load_study(write_study(tmp_path, body + two))


def test_on_our_loop_sobol_ranks_the_factors_as_a_one_at_a_time_grid(tmp_path):
    """Inertia m and viscous friction B within +-20 % (case 1, OFCESO, 1 s): the factor with
    the larger total index is the one whose one-at-a-time swing moves the metric more."""
    from esoservo.build.native import NativeBuildError
    metrics = ["rms(reference.x1d - plant.theta_true)", "max_abs_z1"]
    common = ('[set]\n"simulation.stop_time" = 1.0\n'
              '[metrics]\nsignals = { "reference.x1d - plant.theta_true" = ["rms"] }\n'
              f'[figures]\nmetrics = {json.dumps(metrics)}\n')
    ranges = {"m": ("plant.m", 0.016, 0.024), "B": ("plant.B", 8.0, 12.0)}
    sobol = 'design = "sobol"\n[random]\nsamples = 8\nseed = 5\n' + common + "".join(
        f'[[factor]]\nname = "{n}"\nkey = "{k}"\nuniform = {{ low = {a}, high = {b} }}\n'
        for n, (k, a, b) in ranges.items())
    oat = 'combine = "zip"\n' + common + "".join(   # nominal, then each factor at its two ends
        f'[[factor]]\nname = "{n}"\nkey = "{k}"\nvalues = {vals}\n'
        for n, k, vals in (("m", "plant.m", [0.02, 0.016, 0.024, 0.02, 0.02]),
                           ("B", "plant.B", [10.0, 10.0, 10.0, 8.0, 12.0])))
    try:
        s = st.load_study(write_study(tmp_path, sobol, "sobol.toml"), native=True)
        g = st.load_study(write_study(tmp_path, oat, "oat.toml"), native=True)
    except NativeBuildError as e:
        pytest.skip(f"no native builds here: {e}")
    st.run_study(s, tmp_path / "sobol", workers=0, progress=False, log=quiet)
    records = st.run_study(g, tmp_path / "oat", workers=0, progress=False, log=quiet)
    indices = json.loads((tmp_path / "sobol" / "sensitivity.json").read_text())
    for metric in metrics:
        y = [records[p.key]["metrics"][metric] for p in g.points]
        swing = {"m": abs(y[2] - y[1]), "B": abs(y[4] - y[3])}
        rows = indices[metric][""]["rows"]
        assert rows[0]["factor"] == max(swing, key=swing.get), (metric, rows, swing)
        assert rows[0]["ST"] > rows[1]["ST"]
