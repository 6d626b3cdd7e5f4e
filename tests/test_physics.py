"""The physics modules on their own, against independent expectations (no FMI)."""
import math

import numpy as np
import pytest

from esoservo.controller_fmu.eso import ExtendedStateObserver, phi
from esoservo.controller_fmu.laws import Gains, Reference, SampledController
from esoservo.plant_fmu.motor import DCMotor, Disturbance, Sensor
from esoservo.servo.model import MotorParameters
from esoservo.trajectory_fmu import trajectory

LINEAR = MotorParameters(l1=0.0, l3=0.0)   # no friction nonlinearity: a first-order system in omega


def test_velocity_step_response_matches_closed_form():
    # m w' = kf u - B w - f  =>  w(t) = (kf u - f)/B * (1 - exp(-B t / m))
    u, f = 1.5, 0.4
    motor = DCMotor(LINEAR, Disturbance(f_const=f))
    p = LINEAR
    for k in range(1, 101):
        motor.advance((k - 1) * 1e-3, 1e-3, u)
    t = 0.1
    w_inf = (p.kf * u - f) / p.B
    tau = p.m / p.B
    assert motor.omega == pytest.approx(w_inf * (1 - math.exp(-t / tau)), abs=1e-10)
    theta = w_inf * (t - tau * (1 - math.exp(-t / tau)))
    assert motor.theta == pytest.approx(theta, abs=1e-11)


def _final_state(h, t_end=0.01, u=0.8):
    # moving away from zero velocity, where the friction is smooth
    motor = DCMotor(MotorParameters(), Disturbance(f_amp=1.0, f_omega=50.0), omega0=0.3,
                    h_internal=h, h_smooth=0.0)
    motor.advance(0.0, t_end, u)
    return np.array([motor.theta, motor.omega])


def test_rk4_converges_with_fourth_order():
    # Richardson: the change from h to h/2 shrinks 16-fold from h/2 to h/4
    coarse, mid, fine = (_final_state(h) for h in (2e-4, 1e-4, 5e-5))
    ratio = np.abs(coarse - mid) / np.abs(mid - fine)
    assert np.all((ratio > 13) & (ratio < 19)), ratio


def test_step_not_a_multiple_of_internal_step_is_integrated_to_its_end():
    p, dt, u = LINEAR, 2.5e-4, 1.0
    one = DCMotor(p, h_internal=2e-5)
    one.advance(0.0, dt, u)                  # 12 sub-steps of 2e-5 and one of 1e-5
    w_inf, tau = p.kf * u / p.B, p.m / p.B
    assert one.time == dt
    assert one.omega == pytest.approx(w_inf * (1 - math.exp(-dt / tau)), rel=1e-9)
    theta = w_inf * (dt - tau * (1 - math.exp(-dt / tau)))
    assert one.theta == pytest.approx(theta, rel=1e-9)
    rounded = DCMotor(p, h_internal=2e-5)
    rounded.advance(0.0, 2.4e-4, u)          # what rounding the step down would give
    assert abs(rounded.theta - theta) > 1e3 * abs(one.theta - theta)


def test_friction_is_odd_and_has_the_coulomb_level():
    p = MotorParameters()
    motor = DCMotor(p)
    for v in (1e-3, 0.05, 2.0):
        motor.omega = v
        up = motor.tau_friction
        motor.omega = -v
        assert motor.tau_friction == pytest.approx(-up)
    motor.omega = 100.0                       # tanh saturated, Stribeck term cancels
    assert motor.tau_friction == pytest.approx(p.l1, rel=1e-9)


def test_sensor_quantizes_to_whole_counts_and_noise_is_seeded():
    sensor = Sensor(counts_per_rev=4096)
    q = 2 * math.pi / 4096
    reading = sensor.read(0.123456)
    assert reading / q == pytest.approx(round(reading / q), abs=1e-9)
    assert abs(reading - 0.123456) <= q / 2
    a = [Sensor(1e-3, 7).read(0.0) for _ in range(2)]
    assert a[0] == a[1] and a[0] != 0.0
    samples = [Sensor(1e-3, 7)]
    values = np.array([samples[0].read(0.0) for _ in range(20000)])
    assert values.std() == pytest.approx(1e-3, rel=0.03)


@pytest.mark.parametrize("shape", trajectory.SHAPES)
def test_reference_derivatives_match_finite_differences(shape):
    settings = trajectory.TrajectorySettings(shape=shape, amplitude=0.7, omega=2.0,
                                             x_start=0.2, x_end=1.4, t_start=1.0, duration=3.0)
    h = 1e-5
    for t in np.linspace(0.3, 9.7, 23):
        x, dx, ddx = settings(t)
        xp, dxp, _ = settings(t + h)
        xm, dxm, _ = settings(t - h)
        assert dx == pytest.approx((xp - xm) / (2 * h), abs=1e-8)
        assert ddx == pytest.approx((dxp - dxm) / (2 * h), abs=1e-7)
        assert ddx == pytest.approx((xp - 2 * x + xm) / h ** 2, abs=1e-4)


def test_paper_trajectory_starts_at_rest_and_tends_to_atan_sin():
    assert trajectory.paper(0.0) == (0.0, 0.0, 0.0)
    x, _, _ = trajectory.paper(40.0)
    assert x == pytest.approx(math.atan(math.sin(40.0)), abs=1e-12)


def test_eso_with_large_bandwidth_tracks_position_velocity_and_disturbance():
    # y = sin t with u = 0: the lumped disturbance is x3 = y'' + phi(y')
    n = MotorParameters()
    Ts, w0 = 1e-5, 3000.0     # w0*Ts small: the Euler observer is close to the continuous one
    eso = ExtendedStateObserver(w0, n, Ts)
    errors = []
    for k in range(int(3.0 / Ts)):
        t = k * Ts
        eso.update(math.sin(t), 0.0)
        t1 = t + Ts
        if t1 > 1.0:
            errors.append((eso.xh1 - math.sin(t1), eso.xh2 - math.cos(t1),
                           eso.xh3 - (-math.sin(t1) + phi(math.cos(t1), n))))
    worst = np.abs(np.array(errors)).max(axis=0)
    # x3 itself swings by about 500 rad/s2 here; the estimate is within about 1 %
    assert worst[0] < 2e-7 and worst[1] < 2e-3 and worst[2] < 8.0, worst


def test_filters_follow_the_papers_form_of_p_dot():
    # zf' = -zf + g, p' = -(alpha+1)(g + z1) - g + z1 - zf, g = p - (alpha+1) z1 (eqs. 11-16),
    # integrated here by forward Euler straight from that form
    a, Ts = 100.0, 2e-4
    c = SampledController("OFCESO", Gains(alpha=a), MotorParameters(), Ts)
    z1 = lambda k: 1e-3 * math.sin(0.01 * k)
    c.start(-z1(0), Reference())
    zf, p = 0.0, (a + 1) * z1(0)
    for k in range(1, 500):
        g = p - (a + 1) * z1(k - 1)
        zf, p = zf + Ts * (-zf + g), p + Ts * (-(a + 1) * (g + z1(k - 1)) - g + z1(k - 1) - zf)
        c.sample(-z1(k), Reference())
        assert c.zf == pytest.approx(zf, abs=1e-15)
        assert c.g_filter == pytest.approx(p - (a + 1) * z1(k), abs=1e-13)
        assert c.mu == pytest.approx(z1(k) + zf, abs=1e-15)


def test_beta_hat_by_parts_equals_integrating_gamma_eta_sgn_mu():
    # (21) is (19), beta_hat' = gamma*eta*sgn(mu) with eta = mu' + mu, integrated by parts
    gamma, Ts = 200.0, 2e-4
    c = SampledController("OFCESO", Gains(gamma=gamma, beta_hat0=0.3), MotorParameters(), Ts)
    mus = []
    for k in range(3000):
        y = -2e-3 * math.sin(3e-3 * k + 0.4)   # a smooth error whose sign changes
        (c.start if k == 0 else c.sample)(y, Reference())
        mus.append(c.mu)
    mu = np.array(mus)
    eta = np.gradient(mu, Ts) + mu
    integrand = gamma * eta * np.sign(mu)
    direct = 0.3 + np.concatenate([[0.0], np.cumsum(0.5 * Ts * (integrand[1:] + integrand[:-1]))])
    assert c.beta_hat == pytest.approx(direct[-1], rel=2e-3)


def test_pid_first_samples_by_hand():
    g = Gains(kp=100.0, ki=500.0, kd=0.1)
    Ts = 2e-4
    c = SampledController("PID", g, MotorParameters(), Ts)
    u0 = c.start(-0.01, Reference())            # e = 0.01
    assert u0 == pytest.approx(100 * 0.01 + 500 * Ts * 0.01)
    u1 = c.sample(-0.02, Reference())           # e = 0.02
    assert u1 == pytest.approx(100 * 0.02 + 500 * Ts * 0.03 + 0.1 * 0.01 / Ts)


def test_saturation_limits_u():
    c = SampledController("PID", Gains(), MotorParameters(), 2e-4, u_limits=(-1.0, 1.0))
    assert c.start(-1.0, Reference()) == 1.0
    assert c.sample(1.0, Reference()) == -1.0


@pytest.mark.parametrize("law", ["PID", "OFCESO"])
def test_plant_integration_is_converged_in_the_closed_loop(law):
    # the default (20 us near zero velocity, 100 us elsewhere) against a 10 us RK4 throughout
    from esoservo.verify.plain_loop import run_plain_loop
    kwargs = dict(disturbance=Disturbance(f_const=1.0), record_every=5)
    default = run_plain_loop(law, 8.0, **kwargs)
    fine = run_plain_loop(law, 8.0, h_internal=10e-6, h_smooth=0.0, **kwargs)
    assert np.max(np.abs(default["theta_true"] - fine["theta_true"])) < 1e-9
    assert np.max(np.abs(fine["z1"])) > 1e-4


@pytest.mark.parametrize("law,beta", [("DOFC", 55.0), ("DOFC", 105.0), ("OFCESO", 0.0)])
def test_laws_equal_the_papers_own_forms(law, beta):
    """Against tests/paper_forms.py, written from control-law.md: filters with p' in the
    paper's form, the ESO (5)-(6), OFCESO (18)-(21), DOFC (28)."""
    from paper_forms import paper_law, synthetic_samples
    samples = synthetic_samples(3000)
    expected = paper_law(law, samples, beta=beta or 55.0)
    c = SampledController(law, Gains(beta=beta or 55.0), MotorParameters(), 2e-4)
    got = []
    for k, (y, *ref) in enumerate(samples):
        got.append((c.start if k == 0 else c.sample)(y, Reference(*ref)))
    got, expected = np.array(got), np.array(expected)
    assert np.max(np.abs(got - expected)) <= 1e-9 * np.max(np.abs(expected))
    assert np.ptp(expected) > 0.5                   # u really moves (V)
    if law == "DOFC":   # beta*sgn(mu) switched: u jumps by 2*(m/kf)*beta somewhere
        assert np.max(np.abs(np.diff(got))) > 1.5 * (0.02 / 5.0) * (beta or 55.0)
