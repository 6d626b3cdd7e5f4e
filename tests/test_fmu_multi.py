"""Several pythonfmu FMUs, and several builds of one, in one process: each instance
runs its own model with its own values."""
import numpy as np
import pytest

from esoservo.trajectory_fmu.trajectory import paper
from fmpy import simulate_fmu

from conftest import FMI2_OK
from esoservo.build.python_fmi2 import build_fmu
from esoservo.verify.plain_loop import run_plain_loop
from esoservo.trajectory_fmu.trajectory import TrajectorySettings

TS = 2e-4
M, KF, B = 0.02, 5.0, 10.0


def omega_closed_form(t, kf=KF, u=1.0):
    return kf * u / B * (1.0 - np.exp(-B / M * t))


def test_two_fmus_interleaved(fmus, fmu_factory):
    plant = fmu_factory(fmus["DCMotor"]).initialize(l1=0.0, l3=0.0, h_smooth=0.0)
    traj = fmu_factory(fmus["Trajectory"]).initialize(shape=1, amplitude=2.0, omega=3.0)
    for k in range(1, 101):
        plant.set(u=1.0)
        assert plant.step(TS, (k - 1) * TS) == FMI2_OK
        assert traj.step(TS, (k - 1) * TS) == FMI2_OK
        t = (k - 1) * TS + TS
        assert plant.get("omega") == pytest.approx(omega_closed_form(t), abs=1e-9)
        assert traj.get("x1d") == pytest.approx(2.0 * np.sin(3.0 * t), rel=1e-12, abs=1e-15)


def test_three_fmus_closed_loop_equals_the_plain_loop(fmus, fmu_factory):
    """Trajectory -> ESOController (PID) -> DCMotor, Gauss-Seidel, against
    esoservo.verify.plain_loop (physics modules only, no FMI), with a fourth instance, a
    second frictionless DCMotor, stepped in between with its own right answer."""
    n = 500
    ref = run_plain_loop("PID", n * TS, TS, trajectory=TrajectorySettings("sine", 0.5, 10.0))
    traj = fmu_factory(fmus["Trajectory"]).initialize(shape=1, amplitude=0.5, omega=10.0)
    plant = fmu_factory(fmus["DCMotor"]).initialize()
    other = fmu_factory(fmus["DCMotor"]).initialize(l1=0.0, l3=0.0, kf=2.0, h_smooth=0.0)
    ctrl = fmu_factory(fmus["ESOController"])
    x1d, dx1d, ddx1d = traj.get("x1d", "dx1d", "ddx1d")
    ctrl.initialize(law=0, theta_meas=plant.get("theta"), x1d=x1d, dx1d=dx1d, ddx1d=ddx1d)
    u = ctrl.get("u")
    assert u == ref["u"][0]
    for k in range(1, n + 1):
        t0 = (k - 1) * TS
        plant.set(u=u)
        assert plant.step(TS, t0) == FMI2_OK
        other.set(u=1.0)
        assert other.step(TS, t0) == FMI2_OK
        assert traj.step(TS, t0) == FMI2_OK
        x1d, dx1d, ddx1d = traj.get("x1d", "dx1d", "ddx1d")
        ctrl.set(theta_meas=plant.get("theta"), x1d=x1d, dx1d=dx1d, ddx1d=ddx1d)
        assert ctrl.step(TS, t0) == FMI2_OK
        u = ctrl.get("u")
        assert u == pytest.approx(ref["u"][k], rel=1e-9, abs=1e-12), k
        assert plant.get("theta_true") == pytest.approx(ref["theta_true"][k], rel=1e-9, abs=1e-15), k
        assert other.get("omega") == pytest.approx(omega_closed_form(t0 + TS, kf=2.0), abs=1e-9)
    assert abs(ref["z1"]).max() > 1e-3 and abs(ref["u"]).max() > 1.0    # the loop did something


def test_simulate_three_fmus_one_after_another_twice(fmus):
    for _ in range(2):
        traj = simulate_fmu(str(fmus["Trajectory"]), stop_time=0.5, output_interval=TS)
        expected = np.array([paper(t) for t in traj["time"]])
        assert np.max(np.abs(traj["x1d"] - expected[:, 0])) < 1e-15
        assert np.max(np.abs(traj["ddx1d"] - expected[:, 2])) < 1e-12
        assert traj["x1d"][-1] > 1e-4                  # the comparison is not between zeros
        ctrl = simulate_fmu(str(fmus["ESOController"]), stop_time=0.01, output_interval=TS,
                            start_values={"law": 0, "x1d": 0.1})
        # PID on a constant error e = 0.1 rad: u_k = kp*e + ki*Ts*(k+1)*e, no derivative
        k = np.arange(len(ctrl["u"]))
        assert len(k) == 51
        assert np.max(np.abs(ctrl["u"] - (100 * 0.1 + 500 * TS * (k + 1) * 0.1))) < 1e-12
        plant = simulate_fmu(str(fmus["DCMotor"]), stop_time=0.01, output_interval=TS,
                             start_values={"l1": 0.0, "l3": 0.0, "theta0": 0.25})
        assert np.all(plant["theta"] == 0.25)


def _final_omega(path):
    u = np.array([(0.0, 1.0), (1.0, 1.0)], dtype=[("time", np.float64), ("u", np.float64)])
    result = simulate_fmu(str(path), stop_time=0.05, output_interval=TS, input=u,
                          start_values={"l1": 0.0, "l3": 0.0, "h_smooth": 0.0})
    return result["omega"][-1]


def test_rebuild_with_a_changed_default_in_the_same_process(fmus, tmp_path):
    """kf's default changed at build time is what the rebuilt FMU runs with, in the same
    process that already ran the first build: to another folder and onto the same path."""
    assert _final_omega(fmus["DCMotor"]) == pytest.approx(0.5, rel=1e-9)        # kf/B = 5/10

    other = build_fmu("DCMotor", tmp_path / "dir2", defaults={"kf": 2.5}, native=False)
    assert _final_omega(other) == pytest.approx(0.25, rel=1e-9)                 # 2.5/10
    assert _final_omega(fmus["DCMotor"]) == pytest.approx(0.5, rel=1e-9)        # first one unchanged

    same = tmp_path / "dir3"
    first = build_fmu("DCMotor", same, native=False)
    assert _final_omega(first) == pytest.approx(0.5, rel=1e-9)
    again = build_fmu("DCMotor", same, defaults={"kf": 2.5}, native=False)
    assert again == first
    assert _final_omega(again) == pytest.approx(0.25, rel=1e-9)
    again = build_fmu("DCMotor", same, defaults={"kf": 1.0}, native=False)
    assert _final_omega(again) == pytest.approx(0.1, rel=1e-9)


def test_rebuilt_default_is_the_start_value_in_the_model_description(tmp_path):
    from fmpy import read_model_description
    path = build_fmu("DCMotor", tmp_path, defaults={"kf": 2.5}, native=False)
    kf = next(v for v in read_model_description(str(path)).modelVariables if v.name == "kf")
    assert float(kf.start) == 2.5


def test_many_instances_of_one_fmu(fmus, fmu_factory):
    """Instantiation more than once per process (pythonfmu 0.7.0 lost a reference to the
    script's globals on each one; see esoservo/build/python_fmi2.py)."""
    import gc
    for i in range(8):
        inst = fmu_factory(fmus["Trajectory"]).initialize(shape=1, amplitude=float(i))
        assert inst.step(TS) == FMI2_OK
        assert inst.get("x1d") == pytest.approx(i * np.sin(TS), rel=1e-12, abs=1e-300)
        inst.free()
        gc.collect()
