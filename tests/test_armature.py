"""The DCMotor's optional armature circuit (issue 24, item 1): L*di/dt = u - R*i - kt*omega,
torque kt*i (plant_fmu/motor.py, the specification; plant_fmu/c/dcmotor.c, its port).

Against independent expectations: the blocked rotor's current i(t) = u/R*(1 - exp(-R*t/L)),
the no-load steady speed kt*u/(R*B + kt^2), the limit L -> 0 (the paper's model with
kf = kt/R, B' = B + kt^2/R, error shrinking like L/R); the derivative function against the RK4
stages (a hand-written RK4 step from it equals advance() bit for bit; Euler consistency); C =
Python bit for bit (physics and FMUs, Python build = native build in a closed loop with L > 0);
L = 0 identical to the code before the circuit (values pinned from commit c1196ab); the RK4
stability check on the electrical pole, one line alike in both builds."""
import ctypes
import math
import random
from pathlib import Path

import numpy as np
import pytest

from esoservo.build.native import compile_physics_probe
from esoservo.controller_fmu.laws import DEFAULT_LAW, Gains, Reference, SampledController
from esoservo.plant_fmu import interface
from esoservo.plant_fmu.motor import RK4_REAL_BOUND, Armature, DCMotor, Disturbance, Sensor
from esoservo.servo.model import MotorParameters
from esoservo.trajectory_fmu import trajectory

D = ctypes.c_double
ARRAY = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
NO_FRICTION = dict(l1=0.0, l3=0.0)


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    lib = ctypes.CDLL(str(compile_physics_probe(tmp_path_factory.mktemp("armature"),
                                                Path(__file__).parent / "c" / "armature_probe.c")))
    lib.probe_arm_size.restype = ctypes.c_size_t
    lib.probe_arm_init.argtypes = [ctypes.c_void_p, ARRAY, ARRAY, ARRAY, D, D, D, D, D]
    lib.probe_arm_advance.argtypes = [ctypes.c_void_p, D, D, D, D, ARRAY]
    lib.probe_arm_derivatives.argtypes = [ctypes.c_void_p, D, ARRAY, D, D, ARRAY]
    lib.probe_arm_step_bound.argtypes = [ARRAY]
    lib.probe_arm_step_bound.restype = D
    return lib


def _pair(lib, params=MotorParameters(), dist=Disturbance(), armature=Armature(), i0=0.0,
          theta0=0.0, omega0=0.0, h_internal=20e-6, h_smooth=1e-4):
    py = DCMotor(params, dist, Sensor(), theta0=theta0, omega0=omega0, h_internal=h_internal,
                 h_smooth=h_smooth, armature=armature, i0=i0)
    c = ctypes.create_string_buffer(lib.probe_arm_size())
    p = np.array([params.m, params.kf, params.B, params.l1, params.l2, params.l3, params.l4, params.l5])
    d = np.array([dist.f_const, dist.f_amp, dist.f_omega, dist.f_phase])
    a = np.array([armature.L, armature.R, armature.kt])
    lib.probe_arm_init(c, p, d, a, i0, theta0, omega0, h_internal, h_smooth)
    return py, c


# ---- analytic ---------------------------------------------------------------------------------

def test_blocked_rotor_current_is_the_rl_step_response():
    """m huge: omega stays ~0 and i(t) = u/R*(1 - exp(-R*t/L))."""
    L, R, u = 2e-3, 4.0, 6.0                   # L/R = 0.5 ms
    motor = DCMotor(MotorParameters(m=1e30, B=0.0, **NO_FRICTION), armature=Armature(L, R, 0.05),
                    h_smooth=0.0)
    worst = 0.0
    for k in range(1, 51):                    # 5 ms = 10 L/R, sampled every 0.1 ms
        motor.advance((k - 1) * 1e-4, 1e-4, u)
        expected = u / R * (1.0 - math.exp(-R * k * 1e-4 / L))
        worst = max(worst, abs(motor.i - expected))
    assert abs(motor.omega) < 1e-25            # blocked indeed
    # RK4's global error on y' = -y/tau: t/tau*(h/tau)^4/120*exp(-t/tau), largest at t = tau
    z = motor.h_internal * R / L               # 0.04
    assert worst <= 1.2 * z ** 4 / 120.0 * math.exp(-1.0) * u / R, worst
    assert abs(motor.i - u / R) < 1e-4 * u / R  # and it reached u/R


def test_no_load_steady_speed():
    """B and no friction: omega -> kt*u/(R*B + kt^2), i -> u/R - kt*omega/R."""
    L, R, kt, B, u = 1e-3, 2.0, 0.02, 1e-4, 3.0
    motor = DCMotor(MotorParameters(m=1e-5, B=B, **NO_FRICTION), armature=Armature(L, R, kt))
    for k in range(1000):                      # 1 s = 30 mechanical time constants m/B'
        motor.advance(k * 1e-3, 1e-3, u)
    omega = kt * u / (R * B + kt * kt)
    assert motor.omega == pytest.approx(omega, rel=1e-10)
    assert motor.i == pytest.approx((u - kt * omega) / R, rel=1e-10)
    assert motor.di_dt == pytest.approx(0.0, abs=1e-6)


def _sine_run(motor, horizon=0.2, dt=2e-4):
    out = []
    for k in range(int(round(horizon / dt))):
        motor.advance(k * dt, dt, 0.4 * math.sin(40.0 * k * dt) + 0.1)
        out.append((motor.theta, motor.omega))
    return np.array(out)


def test_small_inductance_tends_to_the_papers_model():
    """L -> 0: the paper's model with kf = kt/R and B' = B + kt^2/R, the difference ~ L/R."""
    R, kt, B = 0.4, 2.0, 0.0                  # kf = 5 N.m/V, B' = 10 N.m.s/rad: the paper's plant
    paper = _sine_run(DCMotor(MotorParameters(), h_internal=1e-6, h_smooth=0.0))
    errors = []
    for L in (4e-5, 4e-6, 4e-7):              # L/R = 100, 10, 1 us
        circuit = DCMotor(MotorParameters(B=B), armature=Armature(L, R, kt), h_internal=1e-6,
                          h_smooth=0.0)
        errors.append(float(np.max(np.abs(_sine_run(circuit)[:, 1] - paper[:, 1]))))
    scale = float(np.max(np.abs(paper[:, 1])))
    assert scale > 1e-3
    for big, small in zip(errors, errors[1:]):
        assert 5.0 < big / small < 20.0, errors   # first order in L/R
    assert errors[-1] < 1e-4 * scale, errors


# ---- the derivative function ---------------------------------------------------------------------

CIRCUITS = {"L = 0": Armature(), "L > 0": Armature(1e-4, 0.4, 2.0)}


@pytest.mark.parametrize("name", CIRCUITS)
def test_one_rk4_step_from_derivatives_equals_advance_bit_for_bit(name):
    """derivatives() is each RK4 stage's right-hand side: classic RK4 written from it over one
    step of h_internal gives advance()'s state to the last bit."""
    dist = Disturbance(f_const=0.3, f_amp=0.2, f_omega=7.0, f_phase=0.1)
    rng = random.Random(5)
    for trial in range(200):
        x0 = (rng.uniform(-1, 1), rng.uniform(-2, 2), rng.uniform(-3, 3))
        motor = DCMotor(MotorParameters(), dist, armature=CIRCUITS[name], theta0=x0[0],
                        omega0=x0[1], i0=x0[2], h_smooth=0.0)
        t, h, u, tau = rng.uniform(0, 5), motor.h_internal, rng.uniform(-5, 5), rng.uniform(-0.2, 0.2)
        half = 0.5 * h
        x = (motor.theta, motor.omega, motor.i)
        k1 = motor.derivatives(t, *x, u, tau)
        k2 = motor.derivatives(t + half, *(a + half * b for a, b in zip(x, k1)), u, tau)
        k3 = motor.derivatives(t + half, *(a + half * b for a, b in zip(x, k2)), u, tau)
        k4 = motor.derivatives(t + h, *(a + h * b for a, b in zip(x, k3)), u, tau)
        expected = [a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                    for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
        motor.advance(t, h, u, tau)
        assert [motor.theta, motor.omega, motor.i] == expected, (name, trial)


@pytest.mark.parametrize("name", CIRCUITS)
def test_rk4_is_euler_consistent_with_derivatives(name):
    """x(h) - x(0) - h*f(x(0)) = O(h^2): the error falls 100-fold per 10-fold shorter step."""
    def defect(h):
        motor = DCMotor(MotorParameters(), Disturbance(f_const=0.5), armature=CIRCUITS[name],
                        omega0=0.7, i0=0.3, h_internal=h, h_smooth=0.0)
        f = motor.derivatives(0.0, motor.theta, motor.omega, motor.i, 1.5, 0.0)
        x = (motor.theta, motor.omega, motor.i)
        motor.advance(0.0, h, 1.5)
        return max(abs(e - a - h * b) for e, a, b in zip((motor.theta, motor.omega, motor.i), x, f))
    d1, d2 = defect(1e-6), defect(1e-7)
    assert d1 > 0.0 and 50.0 < d1 / d2 < 200.0, (d1, d2)


def test_without_a_circuit_the_current_is_frozen():
    motor = DCMotor(armature=Armature(0.0, 3.0, 7.0), i0=2.0)
    assert motor.i == 0.0
    assert motor.derivatives(0.1, 0.0, 1.0, 5.0, 3.0, 0.0)[2] == 0.0
    motor.advance(0.0, 1e-3, 4.0)
    assert motor.i == 0.0 and motor.di_dt == 0.0


# ---- C = Python ----------------------------------------------------------------------------------

@pytest.mark.parametrize("name", CIRCUITS)
def test_c_derivatives_equal_python_on_random_states(lib, name):
    dist = Disturbance(f_const=0.2, f_amp=1.0, f_omega=3.0, f_phase=0.4)
    py, c = _pair(lib, MotorParameters(m=0.03, l2=300.0), dist, CIRCUITS[name])
    rng = random.Random(2)
    dx = np.zeros(3)
    for _ in range(20000):
        t = rng.uniform(-10, 100)
        x = np.array([rng.uniform(-10, 10), rng.choice([rng.uniform(-1e-2, 1e-2), rng.uniform(-50, 50)]),
                      rng.uniform(-20, 20)])
        u, tau = rng.uniform(-12, 12), rng.uniform(-1, 1)
        lib.probe_arm_derivatives(c, t, x, u, tau, dx)
        assert list(dx) == list(py.derivatives(t, *map(float, x), u, tau))


ADVANCE_CASES = {
    "paper plant, constant load": dict(dist=Disturbance(f_const=1.0),
                                       armature=Armature(4e-5, 0.4, 2.0)),
    "sine disturbance, start moving": dict(dist=Disturbance(f_amp=1.0, f_omega=1.0, f_phase=0.3),
                                           armature=Armature(1e-4, 0.4, 2.0), omega0=3.0, i0=-1.0),
    "datasheet motor, off-grid h": dict(params=MotorParameters(m=4.01e-6, kf=0.0136 / 2.32, B=0.0,
                                                               l1=0.0, l3=0.0),
                                        armature=Armature(0.24e-3, 2.32, 0.0136), h_internal=3e-5,
                                        h_smooth=0.0),
}


@pytest.mark.parametrize("case", ADVANCE_CASES)
def test_c_motor_with_circuit_equals_python_bit_for_bit(lib, case):
    py, c = _pair(lib, **ADVANCE_CASES[case])
    out = np.zeros(4)
    rng = random.Random(3)
    t, moved = 0.0, 0.0
    for k in range(3000):
        dt = 2e-4 if k % 7 else rng.choice([1e-5, 7.3e-5, 2e-4, 1.1e-3])
        u = 3.0 * math.sin(0.01 * k) + rng.uniform(-0.5, 0.5)
        tau = 0.0 if k % 3 else rng.uniform(-0.1, 0.1)
        py.advance(t, dt, u, tau)
        lib.probe_arm_advance(c, t, dt, u, tau, out)
        assert list(out) == [py.theta, py.omega, py.i, py.theta_meas], (case, k)
        moved = max(moved, abs(py.i))
        t += dt
    assert moved > 1e-3     # the current moved: not a comparison of zeros


def test_c_step_bound_equals_python(lib):
    for L, R in ((0.24e-3, 2.32), (1e-9, 3e3), (0.0, 1.0)):
        a = Armature(L, R, 0.01)
        assert lib.probe_arm_step_bound(np.array([L, R, 0.01])) == a.step_bound()
    assert Armature(1e-3, 2.0).step_bound() == RK4_REAL_BOUND * 1e-3 / 2.0


# ---- L = 0 is today's code -----------------------------------------------------------------------

# theta, omega, theta_meas [rad, rad/s, rad] and u [V] after 1 s (5000 samples) of the paper's
# case-1 loop with a sine on top, noise and an encoder, computed with plant_fmu/motor.py of
# commit c1196ab (before the circuit): float.hex(), the last bit
BEFORE_THE_CIRCUIT = ('0x1.a120c636afc9ep-8', '0x1.47e3c057f6fd3p-5', '0x1.921fb54442d18p-8',
                      '0x1.4efb9ed4912d2p-2')


@pytest.mark.parametrize("armature", [None, Armature(0.0, 7.0, 3.0)])
def test_without_a_circuit_the_loop_gives_the_numbers_of_before_bit_for_bit(armature):
    motor = DCMotor(MotorParameters(), Disturbance(f_const=1.0, f_amp=0.5, f_omega=3.0),
                    Sensor(1e-4, 3, 4096), armature=armature, i0=5.0)
    law = SampledController(DEFAULT_LAW, Gains(), MotorParameters(), 2e-4)
    u = law.start(motor.theta_meas, Reference(*trajectory.paper(0.0)))
    for k in range(1, 5001):
        motor.advance((k - 1) * 2e-4, 2e-4, u, 0.01 * math.sin(k))
        u = law.sample(motor.theta_meas, Reference(*trajectory.paper(k * 2e-4)))
    assert (motor.theta.hex(), motor.omega.hex(), motor.theta_meas.hex(), u.hex()) == BEFORE_THE_CIRCUIT


# ---- the interface: the check, both builds --------------------------------------------------------

def _values(**changes):
    from types import SimpleNamespace
    values = {v.name: v.start for v in interface.VARIABLES}
    values.update(changes)
    return SimpleNamespace(**values)


def test_check_refuses_steps_beyond_the_electrical_pole():
    assert interface.check(_values()) == []
    assert interface.check(_values(L=0.24e-3, R=2.32, kt=0.0136)) == []   # bound 0.288 ms
    bound = RK4_REAL_BOUND * 1e-5 / 1.0
    problems = interface.check(_values(L=1e-5, R=1.0))
    assert problems == [f"h_smooth = 0.0001 s is beyond RK4's stability bound 2.785*L/R = {bound!r} s "
                        "of the armature circuit's pole -R/L (L = 1e-05 H, R = 1.0 Ohm); accepted: "
                        f"h_smooth <= {bound!r} s"]
    problems = interface.check(_values(L=1e-6, R=1.0, h_smooth=0.0))
    assert len(problems) == 1 and problems[0].startswith("h_internal = 2e-05 s is beyond")
    assert interface.check(_values(L=1e-3, R=0.0, kt=-0.0)) == [
        "R = 0.0 Ohm must be > 0 when L > 0 (the armature circuit)",
        "kt = -0.0 N.m/A must be > 0 when L > 0 (the armature circuit)"]
    assert interface.check(_values(L=0.0, R=0.0, kt=0.0, h_smooth=1.0)) == []   # not read at L = 0
    # the bound itself: accepted; the next double above it: refused
    for name, other in (("h_internal", "h_smooth"), ("h_smooth", "h_internal")):
        at = {name: bound, other: 1e-6}
        assert interface.check(_values(L=1e-5, R=1.0, **at)) == []
        above = {name: math.nextafter(bound, 1.0), other: 1e-6}
        assert [p.split(" =")[0] for p in interface.check(_values(L=1e-5, R=1.0, **above))] == [name]


REFUSALS = r'''
import json, math, sys
sys.path.insert(0, sys.argv[2])
from conftest import Instance
from fmpy.fmi1 import FMICallException
inst = Instance(sys.argv[1], name="p")
lines = []
bound = 2.785 * 1e-5 / 1.0
for values in (dict(L=1e-5, R=1.0), dict(L=1e-6, R=1.0, h_smooth=0.0), dict(L=1e-3, R=0.0),
               dict(L=1e-5, R=1.0, h_internal=bound, h_smooth=0.0),
               dict(L=1e-5, R=1.0, h_internal=math.nextafter(bound, 1.0), h_smooth=0.0)):
    try:
        inst.initialize(**values)
        status = 0
    except FMICallException as e:
        status = e.status
    lines.append([status, [m[2] for m in inst.messages]])
    inst.messages.clear()
    inst.fmu.reset()
print(json.dumps(lines))
'''


def test_both_builds_refuse_alike(fmus, tmp_path):
    """The Python build (pythonfmu behind the C layer) and the native build: the same lines."""
    import json
    import subprocess
    import sys
    from conftest import native_fmu
    answers = []
    for fmu in (fmus["DCMotor"], native_fmu("DCMotor", 2, tmp_path)):
        r = subprocess.run([sys.executable, "-c", REFUSALS, str(fmu), str(Path(__file__).parent)],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        answers.append(json.loads(r.stdout.strip().splitlines()[-1]))
    assert answers[0] == answers[1]
    text = json.dumps(answers[0])
    assert "beyond RK4's stability bound 2.785*L/R" in text and "R = 0.0 Ohm must be > 0" in text
    assert [status != 0 for status, _ in answers[0]] == [True, True, True, False, True]


# ---- the FMUs: Python build = native build with the circuit ---------------------------------------

CIRCUIT_OVERRIDES = {"plant.L": "4e-5", "plant.R": "0.4", "plant.kt": "2.0", "plant.B": "0.0",
                     "simulation.stop_time": "0.5"}
# case 1 recording the current too
WITH_CURRENT = """extends = "{base}.toml"
description = "case 1, the current recorded"
[simulation]
record = ["plant.theta", "plant.theta_true", "plant.omega", "plant.i", "controller.u", "controller.z1"]
"""


# FMI 3.0 in the slow set: 11 s per variant, and the two versions share every line of the physics
@pytest.mark.parametrize("base", ["case1_ofceso", pytest.param("case1_ofceso_fmi3", marks=pytest.mark.slow)])
def test_python_build_equals_native_build_with_the_circuit(scenario_dir, tmp_path, base):
    from conftest import all_native_fmus
    from esoservo.cosim import load_scenario, run_scenario
    from esoservo.runs.native_counterparts import use_native
    native_dir = tmp_path / "native"
    all_native_fmus(native_dir, (3,) if base.endswith("_fmi3") else (2,))   # once per session (conftest)
    path = scenario_dir / f"armature_{base}.toml"
    path.write_text(WITH_CURRENT.format(base=base))
    runs = []
    for native in (False, True):
        scenario = load_scenario(path, CIRCUIT_OVERRIDES)
        if native:
            use_native(scenario, native_dir)
            assert Path(scenario.system.instances["plant"].fmu_path).parent == native_dir
        runs.append(run_scenario(scenario, progress=False))
    py, nat = runs
    assert "plant.i" in py.names
    for name in py.names:
        assert np.array_equal(np.asarray(py[name]), np.asarray(nat[name])), name
    assert np.max(np.abs(np.asarray(py["plant.i"]))) > 0.1            # the circuit carried current
    # and the loop with the circuit tracks about as the paper's plant does (kf = kt/R, B' = B + kt^2/R)
    paper = run_scenario(load_scenario(path, {"simulation.stop_time": "0.5"}), progress=False)
    assert np.all(np.asarray(paper["plant.i"]) == 0.0)
    assert np.max(np.abs(np.asarray(py["plant.theta_true"]) - np.asarray(paper["plant.theta_true"]))) < 1e-3


# ---- the saved state carries the current ---------------------------------------------------------

STATES = r'''
import json, sys
sys.path.insert(0, sys.argv[2])
from state_probe import bits, open_instance, restore, serialize
CIRCUIT = dict(L=4e-5, R=0.4, kt=2.0, B=0.0, i0=0.5, noise_std=1e-4, noise_seed=3)
inst = open_instance(sys.argv[1])
inst.initialize(**CIRCUIT)
def run(steps):
    out = []
    for k in range(steps):
        inst.set(u=2.0 - 0.1 * k)
        inst.step(2e-4)
        out += inst.get("theta", "omega", "i", "di_dt")
    return bits(out)
if sys.argv[3] == "save":
    run(10)
    state = serialize(inst)
    open(sys.argv[4], "wb").write(state)
    print(json.dumps({"state": state.hex(), "after": run(10)}))
else:
    restore(inst, open(sys.argv[4], "rb").read())
    inst.time = sum([2e-4] * 10)         # where the saved run's tenth step ended, as it summed
    print(json.dumps({"state": serialize(inst).hex(), "after": run(10)}))
'''


def test_a_saved_state_with_the_circuit_moves_between_builds_bit_for_bit(fmus, tmp_path):
    import json
    import subprocess
    import sys
    from conftest import native_fmu

    def probe(fmu, action, file):
        r = subprocess.run([sys.executable, "-c", STATES, str(fmu), str(Path(__file__).parent), action,
                            str(file)], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        return json.loads(r.stdout.strip().splitlines()[-1])
    builds = {"python": fmus["DCMotor"], "native": native_fmu("DCMotor", 2, tmp_path)}
    saved = {name: probe(fmu, "save", tmp_path / f"{name}.bin") for name, fmu in builds.items()}
    assert saved["python"] == saved["native"]              # the same bytes, the same run after
    assert bytes.fromhex(saved["python"]["after"][2]) != bytes(8)   # the current i is not zero
    for source, target in (("python", "native"), ("native", "python")):
        loaded = probe(builds[target], "load", tmp_path / f"{source}.bin")
        assert loaded == saved[source], (source, target)   # restored, continued bit for bit
