"""The linear analysis of esoservo.tune.linear against independent computations:
the closed-loop poles and the loop transfer taken from the controller's own code
(esoservo.controller_fmu.laws, probed state by state) with the plant's exact ZOH from
scipy's expm, margins found by root-finding on that; the linear response against the
plain Python loop and against a run of our FMUs."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import brentq

from esoservo.controller_fmu.laws import Gains, Reference, SampledController
from esoservo.servo.model import MotorParameters
from esoservo.tune import linear

TS = 2e-4
PAPER = MotorParameters(l1=0.0, l3=0.0)                       # the paper's plant without friction
EXAMPLE = MotorParameters(m=1.2e-5, kf=0.0235 / 1.9, B=2e-6 + 0.0235 ** 2 / 1.9, l1=0.0, l2=0.0,
                          l3=0.0, l4=0.0, l5=0.0)
CASES = [("OFCESO", Gains(gamma=0.0), PAPER), ("OFCESO", Gains(alpha=300, w0=1000, gamma=0.0), EXAMPLE),
         ("DOFC", Gains(beta=0.0), PAPER), ("PID", Gains(), PAPER), ("PID", Gains(Tf=1e-3), PAPER),
         ("LADRC", Gains(), PAPER), ("LADRC", Gains(w0=3000.0, wc=300.0, b0=EXAMPLE.kf / EXAMPLE.m), EXAMPLE)]
# the SampledController's variables each law's output depends on (the ESO runs under every law
# but only OFCESO reads it; the filters only OFCESO and DOFC)
STATES = {"OFCESO": ("xh1", "xh2", "xh3", "zf", "p", "y", "u", "z1", "g_filter"),
          "DOFC": ("zf", "p", "y", "u", "z1", "g_filter"),
          "PID": ("y", "u", "z1", "derivative", "integral"),
          "LADRC": ("xh1", "xh2", "xh3", "y", "u")}     # its own observer in the ESO's states


def zoh(nominal, Ts):
    """The plant's exact sampled matrices (states theta, omega; input u) by expm."""
    m, kf, B = nominal.m, nominal.kf, nominal.B
    M = np.zeros((3, 3))
    M[0, 1], M[1, 1], M[1, 2] = 1.0, -B / m, kf / m
    E = expm(M * Ts)
    return E[:2, :2], E[:2, 2:]


def _get(c, name):
    if name.startswith("xh"):
        return getattr(c.eso, name)
    return getattr(c, name)


def _set(c, name, value):
    if name.startswith("xh"):
        setattr(c.eso, name, value)
    else:
        setattr(c, name, value)


def probed_controller(law, gains, nominal, Ts):
    """(A, B, C, D) of laws.SampledController from y to u over its own state variables,
    found by probing one sample() with each unit state and a unit input (reference 0)."""
    STATE = STATES[law]
    n = len(STATE)
    A, B, C, D = np.zeros((n, n)), np.zeros((n, 1)), np.zeros((1, n)), np.zeros((1, 1))

    def step(state, y):
        c = SampledController(law, gains, nominal, Ts)
        c.start(0.0, Reference())
        for name, value in zip(STATE, state):
            _set(c, name, float(value))
        u = c.sample(y, Reference())
        return np.array([_get(c, s) for s in STATE]), u

    for i in range(n):
        e = np.zeros(n)
        e[i] = 1.0
        A[:, i], C[0, i] = step(e, 0.0)
    B[:, 0], D[0, 0] = step(np.zeros(n), 1.0)
    return A, B, C, D


def independent_closed_loop_poles(law, gains, nominal, Ts):
    Ap, Bp = zoh(nominal, Ts)
    Ak, Bk, Ck, Dk = probed_controller(law, gains, nominal, Ts)
    Cp = np.array([[1.0, 0.0]])
    # x_(k+1) = Ap x + Bp u_k, u_k = Ck s_k + Dk y_k, y_(k+1) = Cp x_(k+1), s_(k+1) = Ak s + Bk y_(k+1)
    # state (x_k, s_k) with u_k from the stored s_k: x_(k+1) = Ap x + Bp (s_k's u)
    n = Ak.shape[0]
    iu = STATES[law].index("u")
    top = np.hstack([Ap, Bp @ np.eye(n)[iu:iu + 1]])
    # s_(k+1) = Ak s_k + Bk Cp x_(k+1)
    bottom = np.hstack([Bk @ Cp @ Ap, Ak + Bk @ Cp @ Bp @ np.eye(n)[iu:iu + 1]])
    poles = np.linalg.eigvals(np.vstack([top, bottom]))
    return poles[np.abs(poles) > 1e-9]


@pytest.mark.parametrize("law,gains,nominal", CASES)
def test_closed_loop_poles_match_the_controllers_own_code(law, gains, nominal):
    ours = np.linalg.eigvals(np.asarray(linear.closed_loop(law, gains, nominal, TS).A))
    ours = ours[np.abs(ours) > 1e-9]
    theirs = independent_closed_loop_poles(law, gains, nominal, TS)
    assert len(ours) == len(theirs)
    for p in ours:
        assert np.min(np.abs(theirs - p)) < 1e-6 * max(1.0, abs(p)), (p, theirs)


def independent_loop(law, gains, nominal, Ts):
    Ap, Bp = zoh(nominal, Ts)
    Ak, Bk, Ck, Dk = probed_controller(law, gains, nominal, Ts)

    def L(w):
        z = np.exp(1j * w * Ts)
        P = (np.array([[1.0, 0.0]]) @ np.linalg.solve(z * np.eye(2) - Ap, Bp))[0, 0]
        K = (Ck @ np.linalg.solve(z * np.eye(len(Ak)) - Ak, Bk))[0, 0] + Dk[0, 0]
        return -K * P
    return L


def independent_margins(L, Ts):
    w = np.logspace(-2, math.log10(0.999 * math.pi / Ts), 6000)
    values = np.array([L(x) for x in w])
    mag = np.abs(values) - 1.0
    out = {}
    i = np.nonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0]
    wc = [brentq(lambda x: abs(L(x)) - 1.0, w[k], w[k + 1], xtol=1e-12) for k in i]
    pms = [((180.0 + math.degrees(np.angle(L(x)))) + 180.0) % 360.0 - 180.0 for x in wc]
    j = int(np.argmin(np.abs(pms)))
    out["phase_margin"], out["crossover"] = pms[j], wc[j]
    im = values.imag
    i = [k for k in np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0] if values.real[k] < 0]
    wp = [brentq(lambda x: L(x).imag, w[k], w[k + 1], xtol=1e-12) for k in i]
    gms = [-1.0 / L(x).real for x in wp if L(x).real < 0]
    up = [g for g in gms if g > 1.0]
    out["gain_margin"] = min(up) if up else math.inf
    return out


@pytest.mark.parametrize("law,gains,nominal", CASES[:4] + CASES[5:])
def test_margins_agree_with_root_finding_on_the_probed_loop_to_1_percent(law, gains, nominal):
    a = linear.analyze(law, gains, nominal, TS)
    ref = independent_margins(independent_loop(law, gains, nominal, TS), TS)
    assert a.phase_margin == pytest.approx(ref["phase_margin"], rel=0.01)
    assert a.crossover == pytest.approx(ref["crossover"], rel=0.01)
    assert a.gain_margin == pytest.approx(ref["gain_margin"], rel=0.01)


def test_the_papers_ofceso_loop_figures():
    """The paper's OFCESO on its frictionless plant: the numbers docs/your_motor.md quotes."""
    a = linear.analyze("OFCESO", Gains(), PAPER, TS)
    assert a.stable
    assert a.phase_margin == pytest.approx(42.24, abs=0.05)
    assert a.crossover == pytest.approx(68.1, rel=1e-3)
    assert a.gain_margin == pytest.approx(2.222, rel=1e-3)


def test_noise_gain_is_the_rms_of_u_under_white_noise():
    """noise_to_u_rms predicts the RMS of u for white sensor noise: checked by a simulation of
    the loop driven by 200 000 samples of noise."""
    law, gains, nominal = "OFCESO", Gains(alpha=300, w0=1000), EXAMPLE
    u_rms, du_rms = linear.noise_gains(law, gains, nominal, TS)
    import control as ct
    cl = linear.closed_loop(law, gains, nominal, TS)
    n = 200_000
    noise = np.random.default_rng(1).standard_normal(n)
    t = np.arange(n) * TS
    inputs = np.vstack([np.zeros((4, n)), noise])
    u = np.asarray(ct.forced_response(cl, t, inputs).outputs)[1][20000:]
    assert np.sqrt(np.mean(u ** 2)) == pytest.approx(u_rms, rel=0.02)
    assert np.sqrt(np.mean(np.diff(u) ** 2)) == pytest.approx(du_rms, rel=0.02)


def test_linear_response_matches_the_plain_python_loop():
    """Without friction, with gamma = beta_hat0 = 0, the loop is linear: the linear model's
    response to a sine and a load is the plain Python loop's (RK4 plant, laws.py) to 1e-8 rad."""
    from esoservo.verify.plain_loop import run_plain_loop
    from esoservo.plant_fmu.motor import Disturbance
    from esoservo.trajectory_fmu.trajectory import TrajectorySettings
    traj = TrajectorySettings("sine", 1.0, 2 * math.pi)
    gains = Gains(alpha=300, w0=1000, gamma=0.0)
    t, theta, u, z1 = linear.simulate("OFCESO", gains, EXAMPLE, TS, traj, 0.5, load=0.005)
    out = run_plain_loop("OFCESO", 0.5, gains=gains, plant=EXAMPLE, nominal=EXAMPLE,
                         trajectory=traj, disturbance=Disturbance(0.005))
    assert np.max(np.abs(out["theta_true"] - theta)) < 1e-8
    assert np.max(np.abs(out["u"] - u)) < 1e-6
    assert np.max(np.abs(z1)) > 1e-3      # a response worth comparing


def test_linear_response_matches_a_run_of_our_fmus(fmus, tmp_path):
    """The small-signal response of our FMUs (native builds) to a 1 mrad sine and a small
    load, written as tune writes scenarios, against the linear model."""
    import dataclasses
    from esoservo.tune.motorfile import read_motor_file
    from esoservo.tune.nominal import nominal_model
    from esoservo.tune import scenario as sc
    motor = read_motor_file(Path(__file__).parent / "data" / "motor_example.toml")
    motor = dataclasses.replace(motor, amplitude=1e-3, load_torque=1e-5, counts_per_rev=0)
    nominal, _ = nominal_model(motor)
    gains = Gains(alpha=300, w0=1000, gamma=0.0, beta_hat0=0.0)
    path = tmp_path / "small.toml"
    path.write_text(sc.scenario_text(motor, nominal, "OFCESO", gains, TS, fmus["DCMotor"].parent,
                                     tmp_path, stop_time=0.5))
    result = sc.run(path, native=True)
    from esoservo.tune.nominal import trajectory
    t, theta, u, z1 = linear.simulate("OFCESO", gains, nominal, TS, trajectory(motor), 0.5, 1e-5)
    assert len(result.time) == len(t)
    scale = np.max(np.abs(result["plant.theta_true"]))
    assert np.max(np.abs(result["plant.theta_true"] - theta)) < 1e-6 * scale
    assert np.max(np.abs(result["controller.u"] - u)) < 1e-6 * np.max(np.abs(u))
