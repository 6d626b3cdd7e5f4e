"""The boundaries of the Python checks, each at its limit from both sides:

* every windowed metric (runs/metrics.py: after = T, last = L; runs/spec.py's verdict, which
  uses the same rule) with a sample exactly on the window's edge and one ulp either side
  (math.nextafter): the rule is t >= edge, so the edge sample is in, the one before is out;
  the same from the streamed figures (MetricsSink's streams), for every block split;
* the random laws of a study (study/factors.py) at their limits (0 and the smallest positive
  double, low == high and one ulp apart), and a lognormal factor of a Sobol design
  (study/sensitivity.py): SALib is given ln(median) and sigma, so the design's column has
  the factor's median and its ln has the factor's sigma;
* tune's PID (tune/laws/pid.py): the pole placement gives m (s + wc)^3 exactly, the
  derivative gain is positive (and clamped to 0 where the friction alone damps enough),
  and the controller's state space is the PID difference equation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from esoservo.runs import metrics
from esoservo.runs.spec import Spec

T, L = 5.0, 10.0
BEFORE, AFTER_EDGE = math.nextafter(T, -math.inf), math.nextafter(T, math.inf)


def _grid(edge, end=20.0):
    """a grid with samples at edge - 1 ulp, edge, edge + 1 ulp (and the ends)"""
    return np.array([0.0, math.nextafter(edge, -math.inf), edge, math.nextafter(edge, math.inf), end])


def test_window_start_is_t_at_or_after_the_edge():
    time = _grid(T)
    assert metrics.window_start(time, T) == 2
    assert metrics.window_start(time, BEFORE) == 1
    assert metrics.window_start(time, AFTER_EDGE) == 3
    assert metrics.window_start(time, 21.0) == len(time)


@pytest.mark.parametrize("peak_at", (1, 2, 3))
def test_after_T_holds_the_edge_sample_not_the_one_before(peak_at):
    time = _grid(T)
    error = np.array([0.5, 0.25, 0.125, 0.0625, 0.03125])
    error[peak_at] = 9.0
    f = metrics.error_figures(time, error, T, L)
    inside = error[2:]
    assert f["n_after"] == 3
    assert f["max_after"] == (9.0 if peak_at >= 2 else 0.125)
    assert f["rms_after"] == pytest.approx(math.sqrt(np.mean(inside ** 2)), rel=1e-15)
    assert f["max"] == 9.0


@pytest.mark.parametrize("peak_at", (1, 2, 3))
def test_last_L_holds_the_sample_at_t_end_minus_L_not_the_one_before(peak_at):
    end = 20.0
    time = _grid(end - L, end)
    error = np.array([0.5, 0.25, 0.125, 0.0625, 0.03125])
    error[peak_at] = 9.0
    f = metrics.error_figures(time, error, 100.0, L)
    assert f["max_last"] == (9.0 if peak_at >= 2 else 0.125)
    assert f["n_after"] == 0 and math.isnan(f["max_after"])


def test_the_input_step_counts_only_when_both_samples_are_in_the_window():
    time = np.array([0.0, BEFORE, T, 6.0])
    u = np.array([0.0, 0.0, 5.0, 6.0])      # |du| = 0, 5 (crosses the edge), 1
    f = metrics.input_figures(time, u, T)
    assert f["mean_abs_du_after"] == 1.0
    assert f["mean_abs_du"] == 2.0
    f = metrics.input_figures(np.array([0.0, T, AFTER_EDGE, 6.0]), u, T)
    assert f["mean_abs_du_after"] == 3.0      # (5 + 1) / 2: the step from the edge sample is in


def _stream(time, error, u, after, last, split):
    es, us = metrics._ErrorStream(after, last), metrics._InputStream(after)
    for i in range(0, len(time), split):
        es.write(time[i:i + split], error[i:i + split])
        us.write(time[i:i + split], u[i:i + split])
    return es.figures(), us.figures()


@pytest.mark.parametrize("split", (1, 2, 3, 5))
@pytest.mark.parametrize("edge_of", ("after", "last"))
def test_the_streamed_figures_agree_at_the_edges(split, edge_of):
    end = 20.0
    edge = T if edge_of == "after" else end - L
    time = _grid(edge, end)
    for peak_at in range(len(time)):
        error = np.array([0.5, 0.25, 0.125, 0.0625, 0.03125])
        error[peak_at] = 9.0
        u = np.array([0.0, 1.0, 3.0, 7.0, 15.0]) * (peak_at + 1)
        streamed = _stream(time, error, u, T, L, split)
        whole = metrics.error_figures(time, error, T, L), metrics.input_figures(time, u, T)
        assert streamed[0] == pytest.approx(whole[0], rel=1e-15, nan_ok=True), (peak_at, split)
        assert streamed[1] == pytest.approx(whole[1], rel=1e-15, nan_ok=True), (peak_at, split)


def test_the_spec_verdict_reads_the_window_from_the_settling_time():
    spec = Spec.from_table({"settling_time": T, "max_error": 1.0})
    time = np.array([0.0, BEFORE, T, 6.0])
    assert spec.verdict(time, np.array([0.0, 5.0, 0.5, 0.5])).met          # 5.0 just before: out
    assert not spec.verdict(time, np.array([0.0, 0.5, 5.0, 0.5])).met      # 5.0 on the edge: in
    assert not spec.verdict(np.array([0.0, T, AFTER_EDGE, 6.0]), np.array([0.0, 5.0, 0.5, 0.5])).met


# ---- the study's random laws and the Sobol design ---------------------------------------------
TINY = math.nextafter(0.0, 1.0)


def _refused(kind, a, b):
    from esoservo.study import factors
    why = []

    def fail(where, text):
        why.append((where, text))
        raise ValueError(text)

    try:
        factors.random_law(kind, dict(zip(factors.RANDOM_LAWS[kind], (a, b))), "factor", fail)
    except ValueError:
        return why
    return None


@pytest.mark.parametrize("kind, accepted, refused", [
    ("lognormal", [(TINY, 1.0), (1.0, TINY)], [(0.0, 1.0), (1.0, 0.0), (-TINY, 1.0), (1.0, -TINY)]),
    ("normal", [(0.0, TINY), (-1.0, TINY)], [(0.0, 0.0), (0.0, -TINY)]),
    ("uniform", [(1.0, math.nextafter(1.0, 2.0))], [(1.0, 1.0), (1.0, math.nextafter(1.0, 0.0))]),
])
def test_the_random_laws_at_their_limits(kind, accepted, refused):
    for a, b in accepted:
        assert _refused(kind, a, b) is None, (kind, a, b)
    for a, b in refused:
        why = _refused(kind, a, b)
        assert why and why[0][0] == "factor", (kind, a, b, why)


def test_the_grids_at_their_limits():
    from esoservo.study import factors

    def fail(where, text):
        raise ValueError(f"{where}: {text}")

    assert factors.grid_values("linspace", {"start": 0.0, "stop": 1.0, "count": 1}, "f", fail, 1) == [0.0]
    assert factors.grid_values("linspace", {"start": 0.0, "stop": 1.0, "count": 3}, "f", fail, 3) == [0.0, 0.5, 1.0]
    for count, limit in ((0, 10), (4, 3)):
        with pytest.raises(ValueError, match="f.count"):
            factors.grid_values("linspace", {"start": 0.0, "stop": 1.0, "count": count}, "f", fail, limit)
    assert factors.grid_values("logspace", {"start": TINY, "stop": 1.0, "count": 2}, "f", fail, 2)[1] == 1.0
    for start in (0.0, -1.0):
        with pytest.raises(ValueError, match="logspace"):
            factors.grid_values("logspace", {"start": start, "stop": 1.0, "count": 2}, "f", fail, 2)


class _Factor:
    def __init__(self, name, law):
        self.name, self.law = name, law


def test_a_lognormal_factor_of_a_sobol_design_has_its_median_and_sigma():
    from scipy import stats
    from esoservo.study import sensitivity
    median, sigma = 2.5, 0.3
    factors = [_Factor("m", ("lognormal", [median, sigma])), _Factor("k", ("uniform", [1.0, 3.0]))]
    assert sensitivity.salib_problem(factors)["bounds"] == [[math.log(median), sigma], [1.0, 3.0]]
    x = sensitivity.design_matrix("sobol", factors, 256, seed=1)
    assert x.shape == (sensitivity.design_rows("sobol", 2, 256), 2)
    column = x[:, 0]
    assert np.all(column > 0)
    # the empirical quantiles of a low-discrepancy design are close to the law's
    for q in (0.1, 0.5, 0.9):
        assert np.quantile(column, q) == pytest.approx(stats.lognorm.ppf(q, sigma, scale=median), rel=0.02)
    assert np.std(np.log(column)) == pytest.approx(sigma, rel=0.05)
    assert 1.0 <= x[:, 1].min() and x[:, 1].max() <= 3.0


def test_lognormal_draws_have_the_factors_median():
    from esoservo.study import factors
    x = np.array(factors.draws("lognormal", [2.5, 0.3], 20000, (1, 2)))
    assert np.median(x) == pytest.approx(2.5, rel=0.01)
    assert np.std(np.log(x)) == pytest.approx(0.3, rel=0.02)


# ---- tune's PID ------------------------------------------------------------------------------
class _Nominal:
    def __init__(self, m, kf, B):
        self.m, self.kf, self.B = m, kf, B


def test_the_pid_pole_placement_and_its_derivative_gain_sign():
    from esoservo.tune.laws.pid import PID_WCTS_MAX, TUNE
    m, kf, B, Ts = 2e-4, 0.05, 1e-4, 1e-4
    sets = list(TUNE.gain_sets(None, _Nominal(m, kf, B), Ts))
    assert sets
    for g in sets:
        wc = g.kp * kf / (3.0 * m)
        wc = math.sqrt(wc)
        assert wc * Ts <= PID_WCTS_MAX * (1 + 1e-12)
        assert g.kd > 0
        ours = [m, B + kf * g.kd, kf * g.kp, kf * g.ki]
        assert ours == pytest.approx(list(m * np.poly([-wc] * 3)), rel=1e-12)
    # friction that alone gives more than 3 m wc of damping: no negative derivative gain
    heavy = list(TUNE.gain_sets(None, _Nominal(m, kf, 10.0), Ts))
    assert heavy and all(g.kd == 0.0 for g in heavy)


def test_the_pid_controller_state_space_is_the_difference_equation():
    from esoservo.controller_fmu.laws import Gains
    from esoservo.tune.laws.pid import TUNE
    kp, ki, kd, Ts = 3.0, 20.0, 0.05, 1e-3
    rng = np.random.default_rng(3)
    for Tf in (0.0, 2e-3):
        Ac, Bw, Bu, Cc, Dc = TUNE.controller(Gains(kp=kp, ki=ki, kd=kd, Tf=Tf), None, Ts)
        c = np.zeros(3)
        integral = derivative = z_prev = 0.0
        for _ in range(50):
            theta, x1d = rng.normal(size=2)
            w = np.array([theta, x1d, 0.0, 0.0])
            z = x1d - theta
            integral += Ts * z
            derivative = (Tf * derivative + z - z_prev) / (Tf + Ts)
            z_prev = z
            u = kp * z + ki * integral + kd * derivative
            assert float((Cc @ c + Dc @ w)[0]) == pytest.approx(u, rel=1e-12, abs=1e-12)
            c = Ac @ c + Bw @ w + (Bu @ np.array([u])).ravel()
