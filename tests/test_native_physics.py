"""The C physics (each model's c/ folder) equal the Python physics modules, which are the
specification, step by step and to the last bit: the motor (RK4 with its shorter last
sub-step, the h_smooth rule, friction, disturbance, sensor noise from CPython's own
generator, encoder quantization), the ESO and every law with saturation, the
trajectories, and the repr() of floats that the error messages use."""
import ctypes
from pathlib import Path
import dataclasses
import math
import random

import numpy as np
import pytest

from esoservo.controller_fmu.laws import NAMES, Gains, Reference, SampledController
from esoservo.build.native import compile_physics_probe
from esoservo.plant_fmu.motor import DCMotor, Disturbance, Sensor
from esoservo.servo.model import MotorParameters
from esoservo.trajectory_fmu.trajectory import TrajectorySettings

D = ctypes.c_double
ARRAY = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    lib = ctypes.CDLL(str(compile_physics_probe(tmp_path_factory.mktemp("probe"),
                                            Path(__file__).parent / "c" / "physics_probe.c")))
    for name in ("probe_motor_size", "probe_controller_size"):
        getattr(lib, name).restype = ctypes.c_size_t
    lib.probe_motor_init.argtypes = [ctypes.c_void_p, ARRAY, ARRAY, D, ctypes.c_int, ctypes.c_int,
                                     D, D, D, D]
    lib.probe_motor_advance.argtypes = [ctypes.c_void_p, D, D, D, D, ARRAY]
    lib.probe_motor_read.argtypes = [ctypes.c_void_p, ARRAY]
    lib.probe_memo_tanh.argtypes = [ARRAY, ctypes.c_int, ARRAY]
    lib.probe_controller_init.argtypes = [ctypes.c_void_p, ctypes.c_int, ARRAY, ARRAY, D,
                                          ctypes.c_int, D, D]
    lib.probe_controller_start.argtypes = [ctypes.c_void_p, D, ARRAY, ARRAY]
    lib.probe_controller_sample.argtypes = [ctypes.c_void_p, D, ARRAY, ARRAY]
    lib.probe_trajectory.argtypes = [ctypes.c_int, ARRAY, D, ARRAY]
    lib.probe_gauss.argtypes = [ctypes.c_int, ctypes.c_int, ARRAY]
    lib.probe_repr.argtypes = [D, ctypes.c_char_p, ctypes.c_size_t]
    lib.probe_motor_check.argtypes = [ARRAY, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_size_t]
    return lib


def _motor_pair(lib, params=MotorParameters(), dist=Disturbance(), sensor=(0.0, 0, 0),
                theta0=0.0, omega0=0.0, h_internal=20e-6, h_smooth=1e-4):
    py = DCMotor(params, dist, Sensor(*sensor), theta0=theta0, omega0=omega0,
                 h_internal=h_internal, h_smooth=h_smooth)
    c = ctypes.create_string_buffer(lib.probe_motor_size())
    p = np.array([params.m, params.kf, params.B, params.l1, params.l2, params.l3, params.l4, params.l5])
    d = np.array([dist.f_const, dist.f_amp, dist.f_omega, dist.f_phase])
    lib.probe_motor_init(c, p, d, sensor[0], sensor[1], sensor[2], theta0, omega0, h_internal, h_smooth)
    return py, c


def _py_motor_out(m):
    return [m.theta_meas, m.omega, m.theta, m.tau_friction]


MOTOR_CASES = {
    "paper case 1": dict(dist=Disturbance(f_const=1.0)),
    "paper case 2, sine disturbance": dict(dist=Disturbance(f_amp=1.0, f_omega=1.0, f_phase=0.3)),
    "noise and encoder": dict(sensor=(1e-4, 7, 4096)),
    "negative seed": dict(sensor=(2e-3, -123456, 0)),
    "no h_smooth, off-grid h": dict(h_internal=3e-5, h_smooth=0.0),
    "other plant, start moving": dict(params=MotorParameters(m=0.03, B=8.0, l2=300.0), omega0=2.0,
                                      theta0=0.1),
}


@pytest.mark.parametrize("case", MOTOR_CASES)
def test_motor_equals_python_bit_for_bit(lib, case):
    py, c = _motor_pair(lib, **MOTOR_CASES[case])
    out = np.zeros(4)
    lib.probe_motor_read(c, out)
    assert list(out) == _py_motor_out(py)
    rng = random.Random(1)
    t, moved = 0.0, 0.0
    for k in range(3000):
        # steps on and off the internal grid, voltages that cross zero velocity and saturate it
        dt = 2e-4 if k % 7 else rng.choice([1e-5, 7.3e-5, 2e-4, 1.1e-3])
        u = 3.0 * math.sin(0.01 * k) + rng.uniform(-0.5, 0.5)
        tau = 0.0 if k % 3 else rng.uniform(-0.1, 0.1)
        py.advance(t, dt, u, tau)
        lib.probe_motor_advance(c, t, dt, u, tau, out)
        assert list(out) == _py_motor_out(py), (case, k)
        moved = max(moved, abs(py.omega))
        t += dt
    assert moved > 0.1     # the comparison is not between zeros


def test_gauss_sequence_equals_random_gauss(lib):
    for seed in (0, 1, 42, -5, 2**31 - 1, -2**31):
        r = random.Random(seed)
        expected = [r.gauss(0.0, 1.0) for _ in range(1500)]   # past one MT19937 refill
        out = np.zeros(1500)
        lib.probe_gauss(seed, 1500, out)
        assert list(out) == expected, seed


LAW_CASES = [("OFCESO", False, {}), ("DOFC", False, {}), ("PID", False, {}), ("OFCESO", True, {}),
             ("PID", True, {}), ("OFCESO", False, dict(beta_leakage=40.0)),
             ("OFCESO", True, dict(beta_leakage=3.0, beta_dead_zone=2e-5)),
             ("OFCESO", False, dict(beta_dead_zone=1e-4)),
             # no adaptation (gamma = 0, its declared minimum) with leakage: no sigma/gamma division
             ("OFCESO", False, dict(gamma=0.0, beta_leakage=40.0)),
             # started off the reference (mu(0) != 0): |mu(0)| in (21), the integral from the second sample
             ("OFCESO", False, dict(theta0=0.02)), ("PID", True, dict(theta0=-0.01)),
             ("LADRC", False, {}), ("LADRC", True, {}),
             ("LADRC", False, dict(w0=2500.0, wc=400.0, b0=180.0))]


def _controller_pair(lib, law, gains, limits, nominal=MotorParameters(m=0.021, B=9.5), Ts=2e-4):
    """The Python controller and the C one (a probe buffer), made alike."""
    py = SampledController(law, gains, nominal, Ts, limits)
    c = ctypes.create_string_buffer(lib.probe_controller_size())
    g = np.array([getattr(gains, f.name) for f in dataclasses.fields(Gains)])   # the C struct's order
    n = np.array([nominal.m, nominal.kf, nominal.B, nominal.l1, nominal.l2, nominal.l3,
                  nominal.l4, nominal.l5])
    lib.probe_controller_init(c, NAMES.index(law), g, n, Ts, limits is not None, *(limits or (0.0, 0.0)))
    return py, c


def _controller_state(py):
    """What the probe writes after start and each sample, in its order."""
    return [py.u, py.eso.xh1, py.eso.xh2, py.eso.xh3, py.beta_hat, py.z1, py.mu]


@pytest.mark.parametrize("law,saturate,robust", LAW_CASES)
def test_controller_equals_python_bit_for_bit(lib, law, saturate, robust):
    robust = dict(robust)
    theta0 = robust.pop("theta0", 0.0)   # rad, the motor's start: the error at the first sample
    gains = Gains(Tf=1e-3 if law == "PID" and saturate else 0.0, beta_hat0=0.5, **robust)
    limits = (-0.02, 0.22) if saturate else None
    py, c = _controller_pair(lib, law, gains, limits)
    out = np.zeros(7)
    traj = TrajectorySettings()
    motor = DCMotor(MotorParameters(), Disturbance(f_const=1.0), theta0=theta0)
    state = lambda: _controller_state(py)

    ref = np.array(traj(0.0))
    reference = lambda r: Reference(*map(float, r))
    py.start(motor.theta_meas, reference(ref))
    lib.probe_controller_start(c, motor.theta_meas, ref, out)
    assert list(out) == state()
    assert (py.mu != 0.0) == (theta0 != 0.0 and law != "LADRC")
    clipped = 0
    for k in range(1, 5000):
        motor.advance((k - 1) * 2e-4, 2e-4, py.u)
        ref = np.array(traj(k * 2e-4))
        py.sample(motor.theta_meas, reference(ref))
        lib.probe_controller_sample(c, motor.theta_meas, ref, out)
        assert list(out) == state(), (law, k)
        clipped += saturate and py.u in limits
    assert max(abs(py.eso.xh3), abs(py.z1)) > 1e-6
    assert clipped > 0 or not saturate


TRAJECTORIES = [("paper", 0, {}), ("sine", 1, dict(amplitude=0.7, omega=2.3)),
                ("point_to_point", 2, dict(x_start=-0.2, x_end=1.3, t_start=0.5, duration=2.0))]


@pytest.mark.parametrize("shape,index,settings", TRAJECTORIES)
def test_trajectory_equals_python_bit_for_bit(lib, shape, index, settings):
    s = TrajectorySettings(shape, **settings)
    params = np.array([s.amplitude, s.omega, s.x_start, s.x_end, s.t_start, s.duration])
    out = np.zeros(3)
    for t in np.concatenate([np.linspace(0.0, 100.0, 20001), [0.5, 2.5, -1.0, 1e-9]]):
        lib.probe_trajectory(index, params, float(t), out)
        assert tuple(out) == s(float(t)), (shape, t)


REPRS = [0.0, -0.0, 1.0, -1.5, 0.1, 2e-4, 1e-5, 0.0001, 123456789.0, 1e15, 1e16, 1.2345e16,
         1e22, 5e-324, 1.7976931348623157e308, math.inf, -math.inf, math.nan, 0.30000000000000004,
         700.0, 1 / 3, -2.5e-7, 9999999999999998.0, 1e-4]


def test_memo_tanh_is_tanh_bit_for_bit_whatever_came_before(lib):
    """The friction's memo (esoservo/servo/c/servo_model.c) answers an argument met again from
    its last call: by bits, so -0.0 after +0.0, a NaN after itself, a subnormal, a value met
    again after another all come back as math.tanh gives them."""
    rng = random.Random(5)
    specials = [0.0, -0.0, -0.0, 0.0, math.nan, math.nan, math.inf, -math.inf, 5e-324, -5e-324,
                2.2250738585072014e-308, 1e-300, 19.0, 21.9, 22.0, 22.1, -700.0, 1.0, 1.0]
    x = specials + [rng.choice(specials + [rng.uniform(-30, 30)]) for _ in range(2000)]
    out = np.empty(len(x))
    lib.probe_memo_tanh(np.array(x), len(x), out)
    bits = lambda v: np.array(v, dtype=np.float64).view(np.uint64)
    assert np.array_equal(bits(out), bits([math.tanh(v) for v in x]))


def test_repr_is_pythons(lib):
    buf = ctypes.create_string_buffer(64)
    rng = random.Random(3)
    values = REPRS + [rng.uniform(-1, 1) * 10 ** rng.randint(-30, 30) for _ in range(3000)]
    for x in values:
        lib.probe_repr(x, buf, 64)
        assert buf.value.decode() == repr(x)


@pytest.mark.parametrize("bad", [dict(m=0.0), dict(kf=-1.0), dict(B=-0.5), dict(l2=math.nan),
                                 dict(l5=math.inf, m=-2e-4), dict(l3=-1e-20)])
@pytest.mark.parametrize("suffix", ["", "_nom"])
def test_parameter_check_messages_are_pythons(lib, bad, suffix):
    p = MotorParameters(**bad)
    values = np.array([p.m, p.kf, p.B, p.l1, p.l2, p.l3, p.l4, p.l5])
    buf = ctypes.create_string_buffer(2048)
    n = lib.probe_motor_check(values, suffix.encode(), buf, 2048)
    assert buf.value.decode().split("\n") == p.check(suffix) and n == len(p.check(suffix)) > 0


@pytest.mark.parametrize("law", ["OFCESO", "PID"])
def test_a_restarted_controller_equals_python_bit_for_bit(lib, law):
    """start() after samples restarts the controller (the adaptation integral, the PID's integral
    and derivative from zero, |mu(0)| anew), as the Python controller's start() does."""
    py, c = _controller_pair(lib, law, Gains(beta_hat0=0.5), None)
    out = np.zeros(7)
    ref = np.array([0.3, 0.2, -0.1])
    state = lambda: _controller_state(py)

    for y in (0.0, 0.05):   # the first start, then a restart from another position
        py.start(y, Reference(*map(float, ref)))
        lib.probe_controller_start(c, y, ref, out)
        assert list(out) == state(), (law, y)
        for _ in range(50):
            py.sample(y, Reference(*map(float, ref)))
            lib.probe_controller_sample(c, y, ref, out)
            assert list(out) == state(), (law, y)
    assert py.int_abs_mu != 0.0 or law != "OFCESO"
