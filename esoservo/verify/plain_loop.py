"""The paper's closed loop as a plain Python loop over the physics modules, no FMI.

It is the second implementation the co-simulation is checked against, and the
baseline of the speed benchmark. `delayed=True` feeds the controller the
previous sample, which is what a Jacobi co-simulation does.
"""
from __future__ import annotations

import numpy as np

from esoservo.controller_fmu.laws import Gains, Reference, SampledController
from esoservo.plant_fmu.motor import DCMotor, Disturbance
from esoservo.servo.model import MotorParameters
from esoservo.servo.paper import DISTURBANCE, BETA_BY_CASE, TS
from esoservo.trajectory_fmu.trajectory import TrajectorySettings

COLUMNS = ("time", "x1d", "theta_true", "theta", "u", "z1", "beta_hat")


def run_plain_loop(law: str, stop_time: float, Ts: float = TS, *, gains: Gains | None = None,
                   plant: MotorParameters | None = None, nominal: MotorParameters | None = None,
                   disturbance: Disturbance | None = None,
                   trajectory: TrajectorySettings | None = None, delayed: bool = False,
                   h_internal: float = 20e-6, h_smooth: float = 1e-4,
                   record_every: int = 1) -> np.ndarray:
    """Simulate to stop_time [s]; returns a structured array with COLUMNS (SI units)."""
    trajectory = trajectory or TrajectorySettings()
    motor = DCMotor(plant or MotorParameters(), disturbance or Disturbance(), h_internal=h_internal,
                    h_smooth=h_smooth)
    controller = SampledController(law, gains or Gains(), nominal or MotorParameters(), Ts)
    n_steps = int(round(stop_time / Ts))
    out = np.zeros(n_steps // record_every + 1, dtype=[(c, float) for c in COLUMNS])

    ref = Reference(*trajectory(0.0))
    y = motor.theta_meas
    u = controller.start(y, ref)
    out[0] = (0.0, ref.x1d, motor.theta, y, u, controller.z1, controller.beta_hat)
    for k in range(1, n_steps + 1):
        t_prev, t = (k - 1) * Ts, k * Ts
        motor.advance(t_prev, Ts, u)
        ref_now = Reference(*trajectory(t))
        if delayed:   # the controller sees what was there at the start of the step
            u = controller.sample(y, ref)
        else:
            u = controller.sample(motor.theta_meas, ref_now)
        y, ref = motor.theta_meas, ref_now
        if k % record_every == 0:
            out[k // record_every] = (t, ref.x1d, motor.theta, y, u, controller.z1,
                                      controller.beta_hat)
    return out


def paper_case(case: int) -> dict:
    """run_plain_loop's gains and disturbance for the paper's case 1 or 2."""
    return {"gains": Gains(beta=BETA_BY_CASE[case]), "disturbance": Disturbance(**DISTURBANCE[case])}
