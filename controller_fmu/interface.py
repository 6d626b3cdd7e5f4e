"""The ESOController FMU's variables and how they map onto controller_fmu.laws (no FMI here).

Timing. The controller is sampled with period Ts. After initialization u is
u_0, computed from the initial inputs. A call doStep(t, h) needs h = N*Ts
(N >= 1 whole); it takes the samples at t+Ts, ..., t+h, each from the input
values set before the call, and leaves u at t+h on the output, to be held
until the next sample. So the inputs are sampled at the moment doStep is
called: under Gauss-Seidel with the plant stepped before the controller they
are the plant's values at t+h (no delay, the classic sampled loop); under
Jacobi they are the values at t (one sample of delay).
"""
from __future__ import annotations

import math

from fmu_support.variables import Variable as V
from controller_fmu.laws import LAWS, Gains, Reference, SampledController
from plant_fmu.motor import MotorParameters

MODEL_NAME = "ESOController"
DESCRIPTION = ("Sampled servo controller from position only: extended state observer with "
               "OFCESO (Deng et al., CCC 2015), DOFC or PID")
DEFAULT_STEP = 2e-4   # s

VARIABLES = (
    V("theta_meas", "input", 0.0, "rad", "measured position"),
    V("x1d", "input", 0.0, "rad", "reference position"),
    V("dx1d", "input", 0.0, "rad/s", "reference velocity"),
    V("ddx1d", "input", 0.0, "rad/s2", "reference acceleration"),
    V("u", "output", 0.0, "V", "control voltage, held between samples", variability="discrete"),
    V("xhat1", "output", 0.0, "rad", "ESO estimate of the position", variability="discrete"),
    V("xhat2", "output", 0.0, "rad/s", "ESO estimate of the velocity", variability="discrete"),
    V("xhat3", "output", 0.0, "rad/s2", "ESO estimate of the lumped disturbance",
      variability="discrete"),
    V("beta_hat", "output", 0.0, "rad/s2", "robust gain in use: adaptive (OFCESO), beta (DOFC), 0 (PID)",
      variability="discrete"),
    V("z1", "output", 0.0, "rad", "tracking error x1d - theta_meas", variability="discrete"),
    V("mu", "output", 0.0, "rad", "filtered error z1 + zf", variability="discrete"),
    V("law", "parameter", 2, "", "control law: 0 = PID, 1 = DOFC, 2 = OFCESO", type="Integer",
      minimum=0, maximum=2),
    V("Ts", "parameter", 2e-4, "s", "sample time; a communication step must be a whole number of samples",
      minimum=0.0),
    V("alpha", "parameter", 100.0, "1", "filter gain alpha (OFCESO, DOFC)", minimum=0.0),
    V("gamma", "parameter", 200.0, "1/s", "adaptation gain gamma of beta_hat (OFCESO)", minimum=0.0),
    V("w0", "parameter", 1000.0, "rad/s", "observer bandwidth w0", minimum=0.0),
    V("beta_hat0", "parameter", 0.0, "rad/s2", "initial beta_hat (OFCESO)"),
    V("beta", "parameter", 55.0, "rad/s2", "fixed robust gain (DOFC; paper: 55 case 1, 105 case 2)"),
    V("kp", "parameter", 100.0, "V/rad", "PID proportional gain"),
    V("ki", "parameter", 500.0, "V/(rad.s)", "PID integral gain"),
    V("kd", "parameter", 0.1, "V.s/rad", "PID derivative gain"),
    V("Tf", "parameter", 0.0, "s", "PID derivative filter time constant (0 = plain difference)",
      minimum=0.0),
    V("m_nom", "parameter", 0.02, "kg.m2", "nominal load inertia used by the law", minimum=0.0),
    V("kf_nom", "parameter", 5.0, "N.m/V", "nominal torque constant used by the law", minimum=0.0),
    V("B_nom", "parameter", 10.0, "N.m.s/rad", "nominal viscous friction used by the law", minimum=0.0),
    V("l1_nom", "parameter", 0.1, "N.m", "nominal Coulomb level used by the law", minimum=0.0),
    V("l2_nom", "parameter", 700.0, "s/rad", "nominal Coulomb shape used by the law", minimum=0.0),
    V("l3_nom", "parameter", 0.06, "N.m", "nominal Stribeck level used by the law", minimum=0.0),
    V("l4_nom", "parameter", 15.0, "s/rad", "nominal Stribeck shape (fast) used by the law", minimum=0.0),
    V("l5_nom", "parameter", 1.5, "s/rad", "nominal Stribeck shape (slow) used by the law", minimum=0.0),
    V("saturate", "parameter", False, "", "limit u to [u_min, u_max]", type="Boolean"),
    V("u_min", "parameter", -12.0, "V", "lower voltage limit (when saturate)"),
    V("u_max", "parameter", 12.0, "V", "upper voltage limit (when saturate)"),
)


def nominal(v) -> MotorParameters:
    return MotorParameters(v.m_nom, v.kf_nom, v.B_nom, v.l1_nom, v.l2_nom, v.l3_nom, v.l4_nom, v.l5_nom)


def reference(v) -> Reference:
    return Reference(v.x1d, v.dx1d, v.ddx1d)


def check(v) -> list[str]:
    problems = [p.replace(" ", "_nom ", 1) for p in nominal(v).check()]
    if not 0 <= v.law < len(LAWS):
        problems.append(f"law = {v.law} must be 0 (PID), 1 (DOFC) or 2 (OFCESO)")
    if not (v.Ts > 0.0 and math.isfinite(v.Ts)):
        problems.append(f"Ts = {v.Ts} must be a finite sample time > 0 s")
    for name in ("alpha", "gamma", "w0", "Tf"):
        if getattr(v, name) < 0.0:
            problems.append(f"{name} = {getattr(v, name)} must be >= 0")
    if v.saturate and not v.u_min < v.u_max:
        problems.append(f"u_min = {v.u_min} V must be below u_max = {v.u_max} V")
    return problems


def create(v) -> SampledController:
    gains = Gains(v.alpha, v.gamma, v.w0, v.beta_hat0, v.beta, v.kp, v.ki, v.kd, v.Tf)
    controller = SampledController(LAWS[v.law], gains, nominal(v), v.Ts,
                                   (v.u_min, v.u_max) if v.saturate else None)
    controller.start(v.theta_meas, reference(v))
    return controller


def samples_in(dt: float, Ts: float) -> int | None:
    """How many samples a communication step holds, or None if it is not a whole number."""
    n = round(dt / Ts)
    return n if n >= 1 and abs(n * Ts - dt) <= 1e-9 * dt else None


def internal_steps(v, dt: float) -> tuple[float, str]:
    """Samples a communication step of dt [s] takes, and the parameter that spaces them."""
    return dt / v.Ts, "Ts"


def advance(controller: SampledController, v, t: float, dt: float) -> str | None:
    n = samples_in(dt, controller.Ts)
    if n is None:
        return (f"communication step {dt!r} s is not a whole number of samples of Ts = "
                f"{controller.Ts!r} s; use a step of N*Ts with N = 1, 2, ...")
    ref = reference(v)
    for _ in range(n):
        controller.sample(v.theta_meas, ref)
    return None


def outputs(c: SampledController) -> dict:
    return {"u": c.u, "xhat1": c.eso.xh1, "xhat2": c.eso.xh2, "xhat3": c.eso.xh3,
            "beta_hat": c.beta_hat, "z1": c.z1, "mu": c.mu}
