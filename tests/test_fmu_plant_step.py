"""A plant communication step that is not a multiple of the internal RK4 step is
integrated exactly to its end: the FMU equals one DCMotor.advance call over the same
interval and agrees with a much finer integration."""
import numpy as np
import pytest
from fmpy import simulate_fmu

from conftest import FMI2_OK
from esoservo.plant_fmu.motor import DCMotor
from esoservo.servo.model import MotorParameters

H_COMM = 0.00025      # s: 12.5 internal steps of 20 us
H_INT = 20e-6
N = 40


def fine_reference(params, u, n, h_comm=H_COMM, h_fine=1e-7):
    motor = DCMotor(params, h_internal=h_fine, h_smooth=0.0)
    out = []
    for k in range(n):
        motor.advance(k * h_comm, h_comm, u)
        out.append((motor.theta, motor.omega))
    return np.array(out)


# h_smooth = 0: 12 steps of 20 us + 10 us; default 100 us where |l2 w| > 20: 2 x 100 + 50 us
@pytest.mark.parametrize("h_smooth", [0.0, 1e-4], ids=["h_internal-only", "h_smooth-100us"])
@pytest.mark.parametrize("friction", [True, False], ids=["friction", "frictionless"])
def test_step_not_a_multiple_of_the_internal_step(fmus, fmu_factory, friction, h_smooth):
    params = MotorParameters() if friction else MotorParameters(l1=0.0, l3=0.0)
    start = {} if friction else {"l1": 0.0, "l3": 0.0}
    plant = fmu_factory(fmus["DCMotor"]).initialize(h_internal=H_INT, h_smooth=h_smooth, **start)
    same = DCMotor(params, h_internal=H_INT, h_smooth=h_smooth)
    coarse = DCMotor(params, h_internal=H_INT, h_smooth=0.0)   # dropping the last 10 us
    got = []
    for k in range(N):
        t = k * H_COMM
        plant.set(u=1.0)
        assert plant.step(H_COMM, t) == FMI2_OK
        same.advance(t, H_COMM, 1.0)
        theta, omega = plant.get("theta_true", "omega")
        assert (theta, omega) == (same.theta, same.omega), k     # bit for bit: one advance call
        got.append((theta, omega))
        coarse.advance(t, 12 * H_INT, 1.0)          # the whole internal steps only
    got = np.array(got)

    fine = fine_reference(params, 1.0, N)
    # RK4 at 20 us is converged to ~1e-9 rad in position; with friction the tanh(700 w)
    # corner near w = 0 leaves ~7e-7 rad/s in velocity (1e-5 s of missing integration
    # would be ~1e-6 rad and ~1e-3 rad/s)
    # (measured: friction 1.6e-9 rad, 6.9e-7 rad/s; frictionless 3e-14 rad, 1.5e-11 rad/s
    # with 20 us only, 1.4e-11 rad, 7.2e-9 rad/s with the 100 us steps)
    if friction:
        tol_theta, tol_omega = 5e-9, 2e-6
    else:
        tol_theta, tol_omega = (1e-12, 1e-10) if h_smooth == 0.0 else (1e-10, 1e-8)
    assert np.max(np.abs(got[:, 0] - fine[:, 0])) < tol_theta
    assert np.max(np.abs(got[:, 1] - fine[:, 1])) < tol_omega
    assert abs(coarse.theta - got[-1, 0]) > 1e-6   # the short last sub-step matters

    if not friction:  # and the closed form, m w' = kf u - B w
        t = H_COMM * np.arange(1, N + 1)
        omega = 5.0 / 10.0 * (1.0 - np.exp(-500.0 * t))
        assert np.max(np.abs(got[:, 1] - omega)) < tol_omega


def test_fmpy_simulation_with_an_odd_communication_step(fmus):
    u = np.array([(0.0, 1.0, 0.0), (1.0, 1.0, 0.0)],
                 dtype=[("time", np.float64), ("u", np.float64), ("tau_ext", np.float64)])
    result = simulate_fmu(str(fmus["DCMotor"]), stop_time=N * H_COMM, output_interval=H_COMM,
                          input=u, start_values={"h_internal": H_INT, "h_smooth": 0.0,
                                                 "l1": 0.0, "l3": 0.0})
    assert len(result) == N + 1
    fine = fine_reference(MotorParameters(l1=0.0, l3=0.0), 1.0, N)
    np.testing.assert_allclose(result["theta_true"][1:], fine[:, 0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(result["omega"][1:], fine[:, 1], rtol=0, atol=1e-9)


def test_communication_step_shorter_than_the_internal_step(fmus, fmu_factory):
    plant = fmu_factory(fmus["DCMotor"]).initialize(h_internal=H_INT)
    same = DCMotor(MotorParameters(), h_internal=H_INT)   # both with the default h_smooth
    for k in range(20):
        plant.set(u=1.0)
        assert plant.step(7e-6, k * 7e-6) == FMI2_OK
        same.advance(k * 7e-6, 7e-6, 1.0)
    assert plant.get("theta_true", "omega") == [same.theta, same.omega]
    assert same.omega > 0.0
