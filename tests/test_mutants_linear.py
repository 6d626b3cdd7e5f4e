"""tune's linear analysis (esoservo/tune/linear.py) pinned where mutation testing
(benchmarks/mutation.py) found it loose, against independent expectations: python-control's
frequency responses and poles of the same loops, margins of loops whose frequency response has
a closed form (found by scipy's brentq on that form, or written out), and the figures' documented
definitions (Analysis). Fast: no long simulation."""
from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from scipy.optimize import brentq

from esoservo.controller_fmu.laws import Gains
from esoservo.plant_fmu.motor import Armature
from esoservo.servo.model import MotorParameters
from esoservo.tune import linear

TS = 2e-4
PAPER = MotorParameters(l1=0.0, l3=0.0)                       # the paper's plant without friction
EXAMPLE = MotorParameters(m=1.2e-5, kf=0.0235 / 1.9, B=2e-6 + 0.0235 ** 2 / 1.9, l1=0.0, l2=0.0,
                          l3=0.0, l4=0.0, l5=0.0)
CIRCUIT = Armature(1e-3, 1.9, 0.0235)                        # L H, R Ohm, kt N.m/A


def freq(sys, w):
    """python-control's frequency response of a SISO system at w [rad/s]."""
    return np.asarray(ct.frequency_response(sys, np.atleast_1d(w)).complex).ravel()


def test_the_frequency_grid_is_log_spaced_from_a_hundredth_to_below_nyquist():
    w = linear.frequency_grid(TS)
    assert len(w) == 4000 and w[0] == pytest.approx(0.01, rel=1e-12)
    assert w[-1] == pytest.approx(0.999 * math.pi / TS, rel=1e-12)
    ratios = w[1:] / w[:-1]
    assert ratios == pytest.approx(np.full(3999, (w[-1] / w[0]) ** (1 / 3999)), rel=1e-9)
    assert len(linear.frequency_grid(1e-3, 7)) == 7


@pytest.mark.parametrize("law,gains,nominal", [("OFCESO", Gains(), PAPER), ("PID", Gains(Tf=1e-3), PAPER),
                                               ("LADRC", Gains(), PAPER)])
def test_response_is_python_controls_frequency_response(law, gains, nominal):
    """On the loop (no direct term) and on the noise-to-u path of the closed loop (a direct
    term: OFCESO and PID feed the measured position straight through to u)."""
    w = linear.frequency_grid(TS, 300)
    L = linear.loop(law, gains, nominal, TS)
    noise_u = linear.closed_loop(law, gains, nominal, TS)[1, 4]
    for sys in (L, noise_u):
        theirs = freq(sys, w)
        assert linear.response(sys, w) == pytest.approx(theirs, rel=1e-9)
    if law != "LADRC":
        assert abs(float(np.asarray(noise_u.D)[0, 0])) > 0.0
    # a scalar and a list of integers are frequencies too
    assert linear.response(L, 100)[0] == pytest.approx(freq(L, 100.0)[0], rel=1e-9)
    assert linear.response(L, [10, 100]) == pytest.approx(freq(L, [10.0, 100.0]), rel=1e-9)


# ---- margins of loops with a closed form ---------------------------------------------------------
def integrator(k, Ts):
    """L(z) = k Ts/(z - 1): |L| = k Ts/(2 sin(w Ts/2)), angle -90 deg - w Ts/2: no phase crossover
    below Nyquist."""
    return ct.ss(ct.tf([k * Ts], [1.0, -1.0], Ts))


def test_margins_of_an_integrator_loop_in_closed_form():
    Ts, k = 0.05, 2.0
    m = linear.margins(integrator(k, Ts))
    wc = 2.0 / Ts * math.asin(k * Ts / 2.0)
    assert m["crossover"] == pytest.approx(wc, rel=1e-12)
    assert m["phase_margin"] == pytest.approx(90.0 - math.degrees(wc * Ts / 2.0), rel=1e-12)
    assert m["gain_margin"] == math.inf and math.isnan(m["phase_crossover"])
    assert m["gain_margin_low"] == 0.0 and math.isnan(m["phase_crossover_low"])


def test_margins_of_a_delayed_integrator_in_closed_form():
    """L(z) = k/(z (z - 1)): angle -90 deg - 1.5 w Ts, -180 deg at w = pi/(3 Ts), where
    |L| = k/(2 sin(pi/6)) = k: gain margin 1/k."""
    Ts, k = 1e-3, 0.25
    L = ct.ss(ct.tf([k], [1.0, -1.0, 0.0], Ts))
    m = linear.margins(L)
    assert m["gain_margin"] == pytest.approx(1.0 / k, rel=1e-9)
    assert m["phase_crossover"] == pytest.approx(math.pi / (3.0 * Ts), rel=1e-12)
    wc = 2.0 / Ts * math.asin(k / 2.0)
    assert m["crossover"] == pytest.approx(wc, rel=1e-12)
    assert m["phase_margin"] == pytest.approx(90.0 - math.degrees(1.5 * wc * Ts), rel=1e-9)
    assert m["gain_margin_low"] == 0.0 and math.isnan(m["phase_crossover_low"])


def closed_form_margins(value, Ts):
    """Every crossing of a loop given by its frequency response value(w), found on a grid 5 times
    finer than margins' and refined by brentq: the documented margins from them."""
    w = linear.frequency_grid(Ts, 100_000)
    v = value(w)
    phase, gain = [], []
    for i in np.nonzero(np.sign(v.imag[:-1]) != np.sign(v.imag[1:]))[0]:
        x = brentq(lambda x: value(x).imag, w[i], w[i + 1], xtol=1e-14, rtol=1e-15)
        if value(x).real < 0:
            phase.append((-1.0 / value(x).real, x))
    for i in np.nonzero(np.sign(np.abs(v[:-1]) - 1) != np.sign(np.abs(v[1:]) - 1))[0]:
        x = brentq(lambda x: abs(value(x)) - 1.0, w[i], w[i + 1], xtol=1e-14, rtol=1e-15)
        gain.append((((180.0 + math.degrees(np.angle(value(x)))) + 180.0) % 360.0 - 180.0, x))
    up = min((p for p in phase if p[0] > 1.0), default=(math.inf, math.nan))
    low = max((p for p in phase if p[0] < 1.0), default=(0.0, math.nan))
    pm = min(gain, key=lambda p: abs(p[0]))
    return {"gain_margin": up[0], "phase_crossover": up[1], "gain_margin_low": low[0],
            "phase_crossover_low": low[1], "phase_margin": pm[0], "crossover": pm[1]}


def series(*factors):
    """A loop as a chain of first-order sections (a well-conditioned realization)."""
    sys = factors[0]
    for f in factors[1:]:
        sys = ct.series(sys, f)
    return ct.ss(sys)


def first_order(num, den, Ts):
    return ct.ss(ct.tf(num, den, Ts))


def positive_first(Ts=0.05, k=10.0):
    """k (1-a)/Ts (z-1)/(z-a) ((1-a)/(z-a))^3, a = e^-Ts (about k s/(s+1)^4): its Nyquist plot
    crosses the positive real axis (near 0.41 rad/s) before the negative one (near 2.2 rad/s)."""
    a = math.exp(-Ts)
    L = series(first_order([k * (1 - a) / Ts, -k * (1 - a) / Ts], [1.0, -a], Ts),
               *[first_order([1 - a], [1.0, -a], Ts) for _ in range(3)])

    def value(w):
        z = np.exp(1j * np.asarray(w, dtype=float) * Ts)
        return k * (1 - a) / Ts * (z - 1) / (z - a) * ((1 - a) / (z - a)) ** 3
    return L, value


def conditional(Ts=0.005, k=40.0):
    """k ((z-a)/(z-1))^2 Ts/(z-1) (1-c)/(z-c), a = e^-Ts, c = e^-(50 Ts) (about
    k (s+1)^2/(s^3 (s/50+1))): conditionally stable, a gain margin below 1 and one above."""
    a, c = math.exp(-Ts), math.exp(-50.0 * Ts)
    L = series(first_order([k, -k * a], [1.0, -1.0], Ts), first_order([1.0, -a], [1.0, -1.0], Ts),
               first_order([Ts], [1.0, -1.0], Ts), first_order([1 - c], [1.0, -c], Ts))

    def value(w):
        z = np.exp(1j * np.asarray(w, dtype=float) * Ts)
        return k * ((z - a) / (z - 1)) ** 2 * Ts / (z - 1) * (1 - c) / (z - c)
    return L, value


@pytest.mark.parametrize("make", [positive_first, conditional], ids=["positive-first", "conditional"])
def test_margins_are_the_crossings_of_the_closed_form_to_rounding(make):
    L, value = make()
    w = linear.frequency_grid(L.dt, 50)
    assert linear.response(L, w) == pytest.approx(value(w), rel=1e-9)      # the same loop
    ours, theirs = linear.margins(L), closed_form_margins(value, L.dt)
    for name in ("gain_margin", "phase_crossover", "crossover"):
        assert ours[name] == pytest.approx(theirs[name], rel=1e-9), name
    assert ours["phase_margin"] == pytest.approx(theirs["phase_margin"], abs=1e-7)
    assert ours["gain_margin_low"] == pytest.approx(theirs["gain_margin_low"], rel=1e-9)
    if make is conditional:
        assert 0.0 < ours["gain_margin_low"] < 1.0 < ours["gain_margin"] < math.inf
        assert ours["phase_crossover_low"] == pytest.approx(theirs["phase_crossover_low"], rel=1e-9)
    else:
        assert math.isfinite(ours["gain_margin"]) and math.isnan(ours["phase_crossover_low"])
        # the positive real axis is crossed first: below the phase crossover
        v = value(linear.frequency_grid(L.dt, 20000))
        first = np.nonzero(np.sign(v.imag[:-1]) != np.sign(v.imag[1:]))[0][0]
        assert v.real[first] > 0 and linear.frequency_grid(L.dt, 20000)[first] < ours["phase_crossover"]


# ---- analyze: each figure from its definition ----------------------------------------------------
def figures(law, gains, nominal, Ts, armature=None):
    """Analysis's documented figures from python-control: L = -K_y P on the grid of
    frequency_grid, S = 1/(1+L), T = L/(1+L), u/n = K_y/(1+L) (u = K_y (P u + n)), the
    closed loop's poles as those of feedback(L, 1)."""
    P = linear.plant(nominal, Ts, armature)[0, 0]
    K = linear.controller(law, gains, nominal, Ts)[0, 0]
    L = -K * P
    w = linear.frequency_grid(Ts)
    Lw, Kw = freq(L, w), freq(K, w)
    S, T = np.abs(1.0 / (1.0 + Lw)), np.abs(Lw / (1.0 + Lw))
    radius = float(np.max(np.abs(ct.poles(ct.feedback(L, 1)))))
    below = np.nonzero(T < 1.0 / math.sqrt(2.0))[0]
    return {"radius": radius, "S": float(np.max(S)), "S_at": float(w[np.argmax(S)]),
            "bandwidth": float(w[below[0]]) if T[0] >= 1 / math.sqrt(2) and len(below) else math.nan,
            "noise_peak": float(np.max(np.abs(Kw / (1.0 + Lw)))), "L": L}


@pytest.mark.parametrize("law,gains,nominal,armature", [
    ("OFCESO", Gains(), PAPER, None), ("PID", Gains(Tf=1e-3), PAPER, None),
    ("OFCESO", Gains(alpha=300.0, w0=1000.0), EXAMPLE, CIRCUIT)], ids=["ofceso", "pid", "ofceso-circuit"])
def test_analyze_gives_each_figure_of_its_definition(law, gains, nominal, armature):
    a = linear.analyze(law, gains, nominal, TS, armature)
    ref = figures(law, gains, nominal, TS, armature)
    assert a.law == law and a.Ts == TS
    assert a.spectral_radius == pytest.approx(ref["radius"], rel=1e-9) and a.stable is (ref["radius"] < 1.0)
    assert a.stable
    assert a.peak_sensitivity == pytest.approx(ref["S"], rel=1e-9) and a.peak_sensitivity_freq == ref["S_at"]
    assert a.bandwidth == ref["bandwidth"] and math.isfinite(a.bandwidth)
    assert a.noise_to_u_peak == pytest.approx(ref["noise_peak"], rel=1e-9)
    m = linear.margins(ref["L"])
    for name in ("gain_margin", "phase_crossover", "gain_margin_low", "phase_crossover_low", "phase_margin",
                 "crossover"):
        assert getattr(a, name) == pytest.approx(m[name], rel=1e-9, nan_ok=True), name
    assert a.gain_margin_db == pytest.approx(20.0 * math.log10(m["gain_margin"]), rel=1e-12)
    u, du = linear.noise_gains(law, gains, nominal, TS, armature)
    assert (a.noise_to_u_rms, a.noise_to_du_rms) == pytest.approx((u, du), rel=1e-12)
    assert set(a.as_dict()) == set(linear.UNITS) | {"law", "stable"}


def test_analyze_of_loops_that_are_not_stable():
    # a loop without gain: the plant's integrator stays at z = 1 exactly, not inside the circle
    zero = linear.analyze("PID", Gains(kp=0.0, ki=0.0, kd=0.0), PAPER, TS)
    assert zero.spectral_radius == 1.0 and zero.stable is False
    assert math.isnan(zero.noise_to_u_peak) and math.isnan(zero.noise_to_u_rms) and math.isnan(zero.noise_to_du_rms)
    assert zero.gain_margin == math.inf and zero.gain_margin_db == math.inf and math.isnan(zero.bandwidth)
    # an observer past its Euler limit (w0 Ts = 1.2): a radius between 1 and 2
    fast = linear.analyze("OFCESO", Gains(w0=6000.0), PAPER, TS)
    assert 1.0 < fast.spectral_radius < 2.0 and fast.stable is False and math.isnan(fast.noise_to_u_peak)
    # a derivative alone: |T| starts below 1/sqrt(2) (L(0) = kd kf / B = 0.05), no bandwidth
    ref = figures("PID", Gains(kp=0.0, ki=0.0, kd=0.1), PAPER, TS)
    d = linear.analyze("PID", Gains(kp=0.0, ki=0.0, kd=0.1), PAPER, TS)
    assert math.isnan(ref["bandwidth"]) and math.isnan(d.bandwidth)
    assert d.peak_sensitivity == pytest.approx(ref["S"], rel=1e-9) and d.peak_sensitivity_freq == ref["S_at"]


# ---- the armature circuit through every path; the batched paths' own arguments -------------------
def test_the_circuit_plants_load_path_is_the_motors_transfer_function():
    """theta/f = -(L s + R) / (s ((L s + R)(m s + B_mech) + kt^2)) (the load opposes positive
    motion), B_mech = B - kt^2/R, discretized by python-control itself; and the rigid plant's
    theta/f = -1/(s (m s + B))."""
    L, R, kt = CIRCUIT.L, CIRCUIT.R, CIRCUIT.kt
    m, B = EXAMPLE.m, EXAMPLE.B - kt * kt / R
    w = linear.frequency_grid(TS, 200)
    circuit = ct.c2d(ct.ss(ct.tf([-L, -R], [L * m, L * B + R * m, R * B + kt * kt, 0.0])), TS, method="zoh")
    ours = linear.plant(EXAMPLE, TS, CIRCUIT)[0, 1]
    assert linear.response(ours, w) == pytest.approx(freq(circuit, w), rel=1e-8)
    rigid = ct.c2d(ct.ss(ct.tf([-1.0], [EXAMPLE.m, EXAMPLE.B, 0.0])), TS, method="zoh")
    assert linear.response(linear.plant(EXAMPLE, TS)[0, 1], w) == pytest.approx(freq(rigid, w), rel=1e-8)
    # an armature without inductance is the rigid plant
    assert linear.plant(EXAMPLE, TS, Armature(0.0, R, kt)).nstates == 2


def test_the_loop_with_the_circuit_is_the_controller_times_that_plant():
    w = linear.frequency_grid(TS, 200)
    L = linear.loop("OFCESO", Gains(alpha=300.0, w0=1000.0), EXAMPLE, TS, CIRCUIT)
    K = linear.controller("OFCESO", Gains(alpha=300.0, w0=1000.0), EXAMPLE, TS)[0, 0]
    P = linear.plant(EXAMPLE, TS, CIRCUIT)[0, 0]
    assert linear.response(L, w) == pytest.approx(-freq(K, w) * freq(P, w), rel=1e-9)
    assert L.nstates == 3 + 5


GAIN_SETS = [Gains(alpha=300.0, w0=1000.0), Gains(alpha=100.0, w0=2000.0), Gains(alpha=1000.0, w0=3000.0)]


def forced(law, gains, nominal, Ts, r, load, armature=None):
    """python-control's own simulation of the closed loop (theta, u, z1)."""
    n = r.shape[1]
    inputs = np.vstack([r, np.full((1, n), load), np.zeros((1, n))])
    return np.asarray(ct.forced_response(linear.closed_loop(law, gains, nominal, Ts, armature),
                                         np.arange(n) * Ts, inputs).outputs)


def sine(t):
    return (0.01 * math.sin(20.0 * t), 0.2 * math.cos(20.0 * t), -4.0 * math.sin(20.0 * t))


def test_every_simulation_path_with_the_circuit_is_python_controls_forced_response():
    law, stop, load = "OFCESO", 0.2, 1e-4
    r = linear.reference_samples(sine, TS, stop)
    theirs = [forced(law, g, EXAMPLE, TS, r, load, CIRCUIT) for g in GAIN_SETS]
    rigid = forced(law, GAIN_SETS[0], EXAMPLE, TS, r, load)

    def close(a, b):
        return np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b)) + 1e-13
    assert not close(theirs[0][2], rigid[2])             # the circuit changes the error
    t, y = linear.simulate_many(law, GAIN_SETS, EXAMPLE, TS, sine, stop, load, armature=CIRCUIT)
    assert t == pytest.approx(np.arange(r.shape[1]) * TS, rel=1e-15)
    t1, theta, u, z1 = linear.simulate(law, GAIN_SETS[0], EXAMPLE, TS, sine, stop, load, armature=CIRCUIT)
    assert all(close(a, b) for a, b in zip((theta, u, z1), theirs[0]))
    # the fast path: two batches (2 + 1 gain sets), outputs chosen and reordered
    t2, yb = linear.simulate_batch(law, GAIN_SETS, EXAMPLE, TS, sine, stop, load, outputs=(2, 0), batch=2,
                                   block=7, armature=CIRCUIT)
    assert yb.shape == (3, 2, r.shape[1]) and t2 == pytest.approx(t, rel=1e-15)
    for i, ref in enumerate(theirs):
        assert all(close(a, b) for a, b in zip(y[i], ref))
        assert close(yb[i, 0], ref[2]) and close(yb[i, 1], ref[0])
    # the defaults: every output, a reference given as samples, no load (the unloaded loop)
    _, yd = linear.simulate_batch(law, GAIN_SETS[:1], EXAMPLE, TS, r, stop, armature=CIRCUIT)
    unloaded = forced(law, GAIN_SETS[0], EXAMPLE, TS, r, 0.0, CIRCUIT)
    assert all(close(a, b) for a, b in zip(yd[0], unloaded))
    _, _, _, z1_free = linear.simulate(law, GAIN_SETS[0], EXAMPLE, TS, sine, stop, armature=CIRCUIT)
    assert close(z1_free, unloaded[2])
    _, ym = linear.simulate_many(law, GAIN_SETS[:1], EXAMPLE, TS, r, stop, armature=CIRCUIT)
    assert all(close(a, b) for a, b in zip(ym[0], unloaded))


def test_the_batched_loop_and_its_noise_with_the_circuit():
    A, B, C, D = linear.closed_loop_batch("OFCESO", GAIN_SETS, EXAMPLE, TS, CIRCUIT)
    for i, g in enumerate(GAIN_SETS):
        cl = linear.closed_loop("OFCESO", g, EXAMPLE, TS, CIRCUIT)
        for ours, theirs in zip((A[i], B[i], C[i], D[i]), (cl.A, cl.B, cl.C, cl.D)):
            assert np.array_equal(ours, np.asarray(theirs))
    u, du = linear.noise_energies(A, B, C, D)
    for i, g in enumerate(GAIN_SETS):
        assert linear.noise_gains("OFCESO", g, EXAMPLE, TS, CIRCUIT) == pytest.approx((u[i], du[i]), rel=1e-9)
    assert linear.noise_gains("OFCESO", GAIN_SETS[0], EXAMPLE, TS)[0] != pytest.approx(u[0], rel=1e-3)
    # no gain sets: empty stacks, no radii
    empty = linear.closed_loop_batch("OFCESO", [], EXAMPLE, TS)
    assert all(m.shape == (0, 0, 0) for m in empty) and linear.spectral_radii(empty[0]).shape == (0,)


def test_the_bandwidth_at_the_grids_first_step_and_a_loop_that_starts_below():
    """bandwidth: the first grid frequency where |T| < 1/sqrt(2), given |T| starts at or above
    it. A proportional gain alone on the paper's plant (kf/(s (m s + B))): |T| = 1/sqrt(2) near
    w = kp kf/B, put between the grid's first two frequencies; a derivative gain alone, L(0) =
    kd kf/B, with |T(0)| = 0.65: between 1/sqrt(3) and 1/sqrt(2), no bandwidth."""
    w = linear.frequency_grid(TS)
    kp = PAPER.B / PAPER.kf * math.sqrt(w[0] * w[1])
    ref = figures("PID", Gains(kp=kp, ki=0.0, kd=0.0), PAPER, TS)
    assert ref["bandwidth"] == w[1]
    assert linear.analyze("PID", Gains(kp=kp, ki=0.0, kd=0.0), PAPER, TS).bandwidth == w[1]
    kd = 0.65 / 0.35 * PAPER.B / PAPER.kf          # T(0) = L0/(1+L0) = 0.65
    ref = figures("PID", Gains(kp=0.0, ki=0.0, kd=kd), PAPER, TS)
    T0 = abs(freq(ref["L"], w[0])[0] / (1.0 + freq(ref["L"], w[0])[0]))
    assert 1.0 / math.sqrt(3.0) < T0 < 1.0 / math.sqrt(2.0) and math.isnan(ref["bandwidth"])
    assert math.isnan(linear.analyze("PID", Gains(kp=0.0, ki=0.0, kd=kd), PAPER, TS).bandwidth)


def test_margins_find_a_light_resonance_that_rises_above_one_for_a_fifth_of_a_rad_per_s():
    """K/((z - p)(z - conj p)), p = r e^(j wn Ts): |L| above 1 only within about 0.1 rad/s of
    wn = 100 rad/s (the grid of margins is dense there: 0.06 rad/s a step); its gain crossings
    are those of the closed form."""
    Ts, wn, half = 1e-3, 100.1, 0.1
    theta = wn * Ts
    delta = half * Ts / math.sqrt(1.2 ** 2 - 1.0)      # 1 - r: a peak of about 1.2
    r = 1.0 - delta
    K = 1.2 * delta * 2.0 * math.sin(theta)
    L = ct.ss(ct.tf([K], [1.0, -2.0 * r * math.cos(theta), r * r], Ts))

    def value(w):
        z = np.exp(1j * np.asarray(w, dtype=float) * Ts)
        p = r * np.exp(1j * theta)
        return K / ((z - p) * (z - np.conj(p)))
    ours, theirs = linear.margins(L), closed_form_margins(value, Ts)
    assert abs(ours["crossover"] - wn) < 2 * half
    for name in ("crossover", "gain_margin", "phase_crossover", "gain_margin_low"):
        assert ours[name] == pytest.approx(theirs[name], rel=1e-9, nan_ok=True), name
    assert ours["phase_margin"] == pytest.approx(theirs["phase_margin"], abs=1e-7)


def one_pole(p, b, c, d):
    """Stacked (A, B, C, D) of one system with one state: noise n (input 4) -> u (output 1) is
    h_0 = d, h_(1+k) = c p^k b."""
    A = np.array([[[p]]])
    B, C, D = np.zeros((1, 1, 5)), np.zeros((1, 3, 1)), np.zeros((1, 3, 5))
    B[0, 0, 4], C[0, 1, 0], D[0, 1, 4] = b, c, d
    return A, B, C, D


def test_noise_energies_of_a_slow_pole_stop_at_the_sample_cap_in_closed_form():
    """h_0 = d, h_(1+k) = c b p^k: the sums over the first max_samples = 400 000 samples of
    h^2 and of its differences (h_(-1) = 0), here with p^400000 = e^-0.8: the state has not
    died out by the cap, and the input is tiny (b = 1e-12: impulse_energy's stop is relative to
    the state's start)."""
    p, b, c, d = 1.0 - 1e-6, 1e-12, 3.0, 2e-12
    N = 400_000
    cb = c * b
    u2 = d * d + cb * cb * (1.0 - p ** (2 * N)) / (1.0 - p * p)
    du2 = d * d + (cb - d) ** 2 + (cb * (p - 1.0)) ** 2 * (1.0 - p ** (2 * (N - 1))) / (1.0 - p * p)
    u, du = linear.noise_energies(*one_pole(p, b, c, d))
    assert u[0] == pytest.approx(math.sqrt(u2), rel=1e-9, abs=0.0)
    assert du[0] == pytest.approx(math.sqrt(du2), rel=1e-9, abs=0.0)
    # a pole that dies out: every sample that matters is in the sum
    fast = 0.99
    u, du = linear.noise_energies(*one_pole(fast, b, c, d))
    assert u[0] == pytest.approx(math.sqrt(d * d + cb * cb / (1.0 - fast * fast)), rel=1e-12, abs=0.0)


def test_noise_energies_of_a_batch_where_one_dies_out_and_one_rings_to_the_cap():
    """Two systems stacked: a lightly damped rotation (r = 1 - 1e-6 a sample, 0.7 rad a
    sample: h_(1+k) = c b r^k cos(0.7 k), still ringing at the 400 000-sample cap) and a pole
    at 0.5 (h_(1+k) = 0.5^k: u and du both sqrt(4/3)). The first's sums written out sample by
    sample (its differences cross every block and chunk boundary); the second's dying out
    must not stop the first."""
    r, theta, b, c, d = 1.0 - 1e-6, 0.7, 1e-12, 3.0, 2e-12
    A = np.zeros((2, 2, 2))
    A[0] = r * np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    A[1, 0, 0] = 0.5
    B, C, D = np.zeros((2, 2, 5)), np.zeros((2, 3, 2)), np.zeros((2, 3, 5))
    B[0, 0, 4], C[0, 1, 0], D[0, 1, 4] = b, c, d
    B[1, 0, 4], C[1, 1, 0] = 1.0, 1.0
    k = np.arange(400_000)
    h = np.concatenate([[d], c * b * r ** k * np.cos(theta * k)])       # u_0 .. u_400000
    u, du = linear.noise_energies(A, B, C, D)
    assert u[0] == pytest.approx(math.sqrt(np.sum(h * h)), rel=1e-9, abs=0.0)
    assert du[0] == pytest.approx(math.sqrt(d * d + np.sum(np.diff(h) ** 2)), rel=1e-9, abs=0.0)
    assert (u[1], du[1]) == pytest.approx((math.sqrt(4 / 3), math.sqrt(4 / 3)), rel=1e-12, abs=0.0)


def test_impulse_energy_in_closed_form_for_a_tiny_input_and_at_the_sample_cap():
    """python-control's path: sqrt(d^2 + sum_k (c b p^k)^2) over the first 400 000 samples
    (its cap), its stop relative to the state's start (b = 1e-12)."""
    b, c, d = 1e-12, 3.0, 2e-12
    fast = ct.ss([[0.5]], [[b]], [[c]], [[d]], TS)
    assert linear.impulse_energy(fast) == pytest.approx(math.sqrt(d * d + (c * b) ** 2 / 0.75), rel=1e-12, abs=0.0)
    p = 1.0 - 1e-6
    slow = ct.ss([[p]], [[b]], [[c]], [[d]], TS)
    N = 400_000
    want = math.sqrt(d * d + (c * b) ** 2 * (1.0 - p ** (2 * N)) / (1.0 - p * p))
    assert linear.impulse_energy(slow) == pytest.approx(want, rel=1e-9, abs=0.0)


def test_margins_of_an_integrator_behind_three_samples_two_phase_crossovers_above_one():
    """L(z) = k/(z^3 (z - 1)): angle -pi/2 - 3.5 w Ts, -180 deg (mod 360) at w Ts = pi/7 and
    5 pi/7, |L| = k/(2 sin(w Ts/2)) there: both crossings give a gain above 1 at k = 0.1; the
    gain margin is the smaller, and there is no margin below 1."""
    Ts, k = 1e-3, 0.1
    L = ct.ss(ct.tf([k], [1.0, -1.0, 0.0, 0.0, 0.0], Ts))
    m = linear.margins(L)
    g1, g2 = (2.0 * math.sin(x / 2.0) / k for x in (math.pi / 7.0, 5.0 * math.pi / 7.0))
    assert 1.0 < g1 < g2
    assert m["gain_margin"] == pytest.approx(g1, rel=1e-9)
    assert m["phase_crossover"] == pytest.approx(math.pi / (7.0 * Ts), rel=1e-9)
    assert m["gain_margin_low"] == 0.0 and math.isnan(m["phase_crossover_low"])
