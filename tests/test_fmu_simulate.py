"""Our FMUs simulated by fmpy give the right numbers (expectations computed here,
independently of the FMU code)."""
import math

import numpy as np
import pytest
from fmpy import simulate_fmu

from esoservo.trajectory_fmu.trajectory import paper

TS = 2e-4


def test_trajectory_outputs_equal_the_paper_reference(fmus):
    result = simulate_fmu(str(fmus["Trajectory"]), stop_time=0.5, output_interval=TS)
    assert len(result) == round(0.5 / TS) + 1
    for row in result[::50]:
        expected = paper(row["time"])
        assert (row["x1d"], row["dx1d"], row["ddx1d"]) == pytest.approx(expected, rel=1e-12, abs=1e-15)
    # and the formula itself, written out here, at one instant well inside the transient
    t = float(result["time"][-1])
    w = 1.0 - math.exp(-0.01 * t ** 3)
    assert result["x1d"][-1] == pytest.approx(math.atan(math.sin(t)) * w, rel=1e-12)


def test_trajectory_honours_the_start_time(fmus):
    """fmi2SetupExperiment passes the start time; outputs at start belong to it."""
    result = simulate_fmu(str(fmus["Trajectory"]), start_time=2.0, stop_time=2.01, output_interval=TS)
    assert result["time"][0] == 2.0
    assert (result["x1d"][0], result["dx1d"][0], result["ddx1d"][0]) == pytest.approx(paper(2.0), rel=1e-12)
    assert result["x1d"][-1] == pytest.approx(paper(result["time"][-1])[0], rel=1e-12)


def test_trajectory_sine_shape_integer_parameter(fmus):
    result = simulate_fmu(str(fmus["Trajectory"]), stop_time=0.1, output_interval=TS,
                          start_values={"shape": 1, "amplitude": 2.0, "omega": 3.0})
    t = result["time"]
    np.testing.assert_allclose(result["x1d"], 2.0 * np.sin(3.0 * t), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(result["dx1d"], 6.0 * np.cos(3.0 * t), rtol=1e-12, atol=1e-15)


# h_smooth = 0: every RK4 step is h_internal = 20 us (the design's converged step);
# default h_smooth = 100 us away from zero velocity (esoservo.plant_fmu.motor) is less exact in omega
@pytest.mark.parametrize("h_smooth, tol_theta, tol_omega", [(0.0, 1e-12, 1e-9), (None, 1e-10, 1e-8)],
                         ids=["h_internal-only", "default-h_smooth"])
def test_motor_without_friction_matches_the_closed_form(fmus, h_smooth, tol_theta, tol_omega):
    """m w' = kf u - B w, w(0) = 0, u = 1 V: w(t) = kf/B (1 - exp(-B/m t))."""
    m, kf, B = 0.02, 5.0, 10.0
    u = np.array([(0.0, 1.0, 0.0), (1.0, 1.0, 0.0)],
                 dtype=[("time", np.float64), ("u", np.float64), ("tau_ext", np.float64)])
    start = {"l1": 0.0, "l3": 0.0}
    if h_smooth is not None:
        start["h_smooth"] = h_smooth
    result = simulate_fmu(str(fmus["DCMotor"]), stop_time=0.05, output_interval=TS, input=u,
                          start_values=start)
    t = result["time"]
    omega = kf / B * (1.0 - np.exp(-B / m * t))
    theta = kf / B * (t - m / B * (1.0 - np.exp(-B / m * t)))
    assert np.max(np.abs(result["omega"] - omega)) < tol_omega
    assert np.max(np.abs(result["theta_true"] - theta)) < tol_theta
    np.testing.assert_array_equal(result["theta"], result["theta_true"])   # no noise, no encoder
    assert result["omega"][-1] == pytest.approx(0.5, rel=1e-9)             # settled: kf/B
    assert np.all(result["tau_friction"] == 0.0)


def test_motor_with_friction_is_not_the_closed_form(fmus):
    """The friction parameters are really used (guards the test above against a no-op)."""
    u = np.array([(0.0, 1.0), (1.0, 1.0)], dtype=[("time", np.float64), ("u", np.float64)])
    result = simulate_fmu(str(fmus["DCMotor"]), stop_time=0.05, output_interval=TS, input=u)
    # steady state: kf u = B w + l1 tanh(l2 w) + l3 (tanh(l4 w) - tanh(l5 w)), well below 0.5
    assert result["omega"][-1] < 0.5 - 0.005
    assert result["tau_friction"][-1] > 0.09


def test_pid_with_constant_inputs_by_hand(fmus):
    """e = z1 = x1d - theta_meas = 0.2 rad held: the derivative stays 0 and the integral
    is Ts * sum of e over the samples so far (k + 1 of them at t = k Ts), so
    u_k = kp e + ki (k + 1) Ts e = 20 + 0.02 (k + 1) V with kp = 100, ki = 500."""
    result = simulate_fmu(str(fmus["ESOController"]), stop_time=0.01, output_interval=TS,
                          start_values={"law": 0, "theta_meas": 0.1, "x1d": 0.3})
    k = np.rint(result["time"] / TS)
    np.testing.assert_allclose(result["u"], 20.0 + 0.02 * (k + 1), rtol=1e-12)
    np.testing.assert_allclose(result["z1"], 0.2, rtol=1e-12)
    assert np.all(result["beta_hat"] == 0.0)


def test_pid_derivative_and_saturation_by_hand(fmus, fmu_factory):
    c = fmu_factory(fmus["ESOController"])
    c.initialize(law=0, theta_meas=0.1, x1d=0.3)
    assert c.get("u") == pytest.approx(100 * 0.2 + 500 * TS * 0.2, rel=1e-12)
    c.set(theta_meas=0.05)                                  # e: 0.2 -> 0.25 rad
    assert c.step(TS) == 0
    expected = 100 * 0.25 + 500 * TS * (0.2 + 0.25) + 0.1 * (0.25 - 0.2) / TS
    assert c.get("u") == pytest.approx(expected, rel=1e-12)    # 25 + 0.045 + 25 V

    s = fmu_factory(fmus["ESOController"])
    s.initialize(law=0, theta_meas=0.1, x1d=0.3, saturate=True, u_min=-5.0, u_max=5.0)
    assert s.get("saturate") is True or s.get("saturate") == 1   # Boolean parameter was taken
    assert s.get("u") == 5.0


def test_ofceso_first_output_by_hand(fmus):
    """At the first sample g = 0, zf = 0, beta_hat = beta_hat0 = 0 and the ESO is at 0:
    u = (m/kf) (ddx1d + z1) = 0.004 * (1 + 0.2) V."""
    result = simulate_fmu(str(fmus["ESOController"]), stop_time=TS, output_interval=TS,
                          start_values={"law": 2, "theta_meas": 0.1, "x1d": 0.3, "ddx1d": 1.0})
    assert result["u"][0] == pytest.approx(0.02 / 5.0 * 1.2, rel=1e-12)
    assert result["mu"][0] == pytest.approx(0.2, rel=1e-12)


def test_outputs_during_initialization_follow_the_inputs_set_then(fmus, fmu_factory):
    c = fmu_factory(fmus["ESOController"])
    c.fmu.setupExperiment(startTime=0.0)
    c.set(law=0)
    c.fmu.enterInitializationMode()
    c.set(theta_meas=0.1, x1d=0.3)
    assert c.get("u") == pytest.approx(100 * 0.2 + 500 * TS * 0.2, rel=1e-12)
    c.set(x1d=0.5)
    assert c.get("u") == pytest.approx(100 * 0.4 + 500 * TS * 0.4, rel=1e-12)
    c.fmu.exitInitializationMode()
    assert c.get("u") == pytest.approx(100 * 0.4 + 500 * TS * 0.4, rel=1e-12)

    p = fmu_factory(fmus["DCMotor"])
    p.fmu.setupExperiment(startTime=0.0)
    p.fmu.enterInitializationMode()
    p.set(theta0=0.7, omega0=0.1)
    assert p.get("theta", "omega") == pytest.approx([0.7, 0.1])
    p.fmu.exitInitializationMode()
    assert p.get("theta_true") == 0.7


@pytest.mark.parametrize("law", [1, 2])
def test_dofc_and_ofceso_fmu_follow_the_papers_forms(fmus, fmu_factory, law):
    """2000 samples (ESO, filters and beta_hat well away from zero) against the laws written
    from control-law.md in tests/paper_forms.py."""
    from paper_forms import paper_law, synthetic_samples
    samples = synthetic_samples(2000)
    expected = paper_law({1: "DOFC", 2: "OFCESO"}[law], samples)
    c = fmu_factory(fmus["ESOController"])
    names = ("theta_meas", "x1d", "dx1d", "ddx1d")
    c.initialize(law=law, **dict(zip(names, samples[0])))
    got = [c.get("u")]
    for row in samples[1:]:
        c.set(**dict(zip(names, row)))
        assert c.step(TS) == 0
        got.append(c.get("u"))
    assert np.max(np.abs(np.array(got) - expected)) <= 1e-9 * np.max(np.abs(expected))
    if law == 2:
        assert abs(c.get("beta_hat")) > 1e-3 and abs(c.get("xhat3")) > 1.0   # all in play
