"""tune's fast screening path (esoservo/tune/linear.py: closed_loop_batch, simulate_blocks,
noise_energies) against the python-control path it replaced in the screening: the same loop
matrices bit for bit, the same responses and noise gains to rounding, on several gain sets of
every law, and the same predictions on the datasheet motor of issue 25."""
from __future__ import annotations

from pathlib import Path

import control as ct
import numpy as np
import pytest

from esoservo.controller_fmu.laws import Gains
from esoservo.servo.model import MotorParameters
from esoservo.trajectory_fmu.trajectory import TrajectorySettings
from esoservo.tune import linear, rules
from esoservo.tune.laws import tune_law
from esoservo.tune.motorfile import read_motor_file
from esoservo.tune.nominal import nominal_model

DATA = Path(__file__).parent / "data"
TS = 2e-4
PAPER = MotorParameters()
CASES = [
    ("OFCESO", [Gains(alpha=100, w0=1000), Gains(alpha=2000, w0=2000), Gains(alpha=30, w0=300),
                Gains(alpha=500, w0=1000, gamma=0.0)]),
    ("DOFC", [Gains(alpha=100), Gains(alpha=1000)]),
    ("PID", [Gains(), Gains(kp=30.0, ki=900.0, kd=0.3, Tf=0.003)]),
    ("LADRC", [Gains(), Gains(w0=3000.0, wc=300.0, b0=500.0)]),
]


@pytest.mark.parametrize("law,gains_list", CASES, ids=[c[0] for c in CASES])
def test_the_batched_loop_matrices_are_python_controls(law, gains_list):
    A, B, C, D = linear.closed_loop_batch(law, gains_list, PAPER, TS)
    for i, gains in enumerate(gains_list):
        cl = linear.closed_loop(law, gains, PAPER, TS)
        for ours, theirs in zip((A[i], B[i], C[i], D[i]), (cl.A, cl.B, cl.C, cl.D)):
            assert np.array_equal(ours, np.asarray(theirs))
        radius = np.max(np.abs(np.linalg.eigvals(np.asarray(cl.A))))
        assert linear.spectral_radii(A)[i] == pytest.approx(radius, rel=1e-12)


@pytest.mark.parametrize("law,gains_list", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("block", [1, 7, 32])
def test_the_block_recursion_is_python_controls_forced_response(law, gains_list, block):
    """simulate_blocks (the recursion evaluated a block of samples at a time) against
    python-control's forced_response of each loop alone: to 1e-9 of each output's size, for a
    block of one sample, one that does not divide the run, and the screening's."""
    r = linear.reference_samples(TrajectorySettings("paper"), TS, 2.0)
    n = r.shape[1]
    w = np.vstack([r, np.full((1, n), 1.0), np.zeros((1, n))])
    A, B, C, D = linear.closed_loop_batch(law, gains_list, PAPER, TS)
    ours = linear.simulate_blocks(A, B, C, D, w.T, outputs=(0, 1, 2), block=block)
    t = np.arange(n) * TS
    for i, gains in enumerate(gains_list):
        theirs = np.asarray(ct.forced_response(linear.closed_loop(law, gains, PAPER, TS), t, w).outputs)
        for k in range(3):
            assert np.max(np.abs(ours[i, k] - theirs[k])) <= 1e-9 * np.max(np.abs(theirs[k])) + 1e-13
        assert np.max(np.abs(theirs[2])) > 1e-7          # an error worth comparing


@pytest.mark.parametrize("law,gains_list", CASES, ids=[c[0] for c in CASES])
def test_the_block_noise_energies_are_the_stepped_impulse_energies(law, gains_list):
    A, B, C, D = linear.closed_loop_batch(law, gains_list, PAPER, TS)
    stable = linear.spectral_radii(A) < 1.0
    assert stable.any()
    u, du = linear.noise_energies(A[stable], B[stable], C[stable], D[stable])
    for gains, u_rms, du_rms in zip([g for g, s in zip(gains_list, stable) if s], u, du):
        ref_u, ref_du = linear.noise_gains(law, gains, PAPER, TS)      # python-control, stepped
        assert u_rms == pytest.approx(ref_u, rel=1e-9)
        assert du_rms == pytest.approx(ref_du, rel=1e-9)


@pytest.mark.parametrize("Ts,every", [(2e-4, 1), (2.5e-5, 12)], ids=["0.2 ms", "25 us"])
def test_the_screening_predicts_what_the_python_control_path_predicts(Ts, every):
    """The rules' grid for the datasheet motor, both paths: every gain set at 0.2 ms, every
    twelfth at 25 us (160 000 samples a run; the noise sums reach their 400 000-sample cap)."""
    motor = read_motor_file(DATA / "datasheet_motor.toml")
    nominal, _ = nominal_model(motor)
    gain_sets = list(tune_law("OFCESO").gain_sets(motor, nominal, Ts))[::every]
    assert len(gain_sets) > 5
    fast = rules.predict_many("OFCESO", gain_sets, motor, nominal, Ts)
    slow = rules.predict_many("OFCESO", gain_sets, motor, nominal, Ts, fast=False)
    assert [c.stable for c in fast] == [c.stable for c in slow]
    # the errors (rad) are differences of a 1 rad reference and the position, each path's
    # rounding accumulated over up to 160 000 samples: equal to 1e-10 rad, or 1e-8 of themselves
    for a, b in zip(fast, slow):
        if b.stable:
            for name in ("predicted_error", "steady_error"):
                assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-8, abs=1e-10), name
            for name in ("predicted_chatter", "noise_to_du"):
                assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-8), name
    assert [c.gains for c in rules.rank(fast, motor)] == [c.gains for c in rules.rank(slow, motor)]
