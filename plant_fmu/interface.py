"""The DCMotor FMU's variables and how they map onto esoservo.plant_fmu.motor (no FMI here)."""
from __future__ import annotations

import math

from ..fmi_layer.variables import Variable as V
from .motor import RK4_REAL_BOUND, Armature, DCMotor, Disturbance, Sensor
from ..servo.model import PARAMETERS, MotorParameters
from ..servo.paper import PLANT, TS

MODEL_NAME = "DCMotor"
# internal steps a step's count may have as an integer, in both builds (the work cap,
# rules.MAX_INTERNAL_STEPS, refuses far fewer before: this guards the conversion itself)
MOST_STEPS = 2.0 ** 53
DESCRIPTION = ("DC motor with Coulomb and Stribeck friction and a disturbance torque "
               "(Deng et al., CCC 2015, eqs. 1-4), optionally with its armature circuit (L > 0), "
               "RK4 with a fixed internal step")
DEFAULT_STEP = TS   # s, the paper's controller sample time

VARIABLES = (
    V("u", "input", 0.0, "V", "control voltage"),
    V("tau_ext", "input", 0.0, "N.m", "extra load torque, opposing positive motion like f(t)"),
    V("theta", "output", 0.0, "rad", "position as read by the sensor (noise, quantization)"),
    V("omega", "output", 0.0, "rad/s", "true velocity"),
    V("theta_true", "output", 0.0, "rad", "true position"),
    V("tau_friction", "output", 0.0, "N.m", "friction torque Ff(omega)"),
    *(V(p.name, "parameter", PLANT[p.name], p.unit, p.description, minimum=0.0)
      for p in PARAMETERS),
    V("theta0", "parameter", 0.0, "rad", "initial position"),
    V("omega0", "parameter", 0.0, "rad/s", "initial velocity"),
    V("f_const", "parameter", 0.0, "N.m", "disturbance f(t): constant part (case 1: 1)"),
    V("f_amp", "parameter", 0.0, "N.m", "disturbance f(t): amplitude of the sine (case 2: 1)"),
    V("f_omega", "parameter", 0.0, "rad/s", "disturbance f(t): angular frequency of the sine (case 2: 1)"),
    V("f_phase", "parameter", 0.0, "rad", "disturbance f(t): phase of the sine"),
    V("noise_std", "parameter", 0.0, "rad", "sensor noise standard deviation (0 = off)", minimum=0.0),
    V("noise_seed", "parameter", 0, "", "sensor noise generator seed", type="Integer"),
    V("encoder_counts", "parameter", 0, "", "encoder counts per revolution (0 = no quantization)",
      type="Integer", minimum=0),
    V("h_internal", "parameter", 20e-6, "s", "internal RK4 step; a shorter last sub-step ends "
      "a communication step that is not a multiple of it", minimum=0.0),
    V("h_smooth", "parameter", 1e-4, "s", "internal RK4 step over intervals where |l2*omega| > 20 "
      "(Coulomb friction flat); 0 = always h_internal", minimum=0.0),
    # the armature circuit (issue 24): L*di/dt = u - R*i - kt*omega, torque kt*i; L = 0: none
    V("L", "parameter", 0.0, "H", "armature inductance; 0 = no circuit: the paper's model, torque "
      "kf*u (with L > 0 the torque is kt*i and B is the mechanical viscous friction alone)",
      minimum=0.0),
    V("R", "parameter", 1.0, "Ohm", "armature resistance (read when L > 0)", minimum=0.0),
    V("kt", "parameter", 1.0, "N.m/A", "torque constant, also the back-EMF constant in V.s/rad "
      "(read when L > 0)", minimum=0.0),
    V("i0", "parameter", 0.0, "A", "initial armature current (read when L > 0)"),
    V("i", "output", 0.0, "A", "armature current (0 when L = 0)"),
    V("di_dt", "local", 0.0, "A/s", "der(i) = (u - R*i - kt*omega)/L at the end of the last step "
      "with its inputs (0 when L = 0)"),
)


def parameters(v) -> MotorParameters:
    return MotorParameters(*(getattr(v, p.name) for p in PARAMETERS))


def check(v) -> list[str]:
    """What the table does not say (its declared bounds and finite Reals are checked by the
    C layer first, for every build): strict signs."""
    problems = parameters(v).check()
    if not (v.h_internal > 0.0 and math.isfinite(v.h_internal)):
        problems.append(f"h_internal = {v.h_internal} s must be a finite step > 0 s")
    if v.L > 0.0:
        for name, unit in (("R", "Ohm"), ("kt", "N.m/A")):
            if not getattr(v, name) > 0.0:
                problems.append(f"{name} = {getattr(v, name)!r} {unit} must be > 0 when L > 0 "
                                "(the armature circuit)")
        if v.R > 0.0:
            # RK4 diverges on the electrical pole -R/L beyond this step
            bound = armature(v).step_bound()
            for name in ("h_internal", "h_smooth"):
                if getattr(v, name) > bound:
                    problems.append(
                        f"{name} = {getattr(v, name)!r} s is beyond RK4's stability bound "
                        f"{RK4_REAL_BOUND!r}*L/R = {bound!r} s of the armature circuit's pole -R/L "
                        f"(L = {v.L!r} H, R = {v.R!r} Ohm); accepted: {name} <= {bound!r} s")
    return problems


def armature(v) -> Armature:
    return Armature(v.L, v.R, v.kt)


def create(v) -> DCMotor:
    return DCMotor(
        parameters(v),
        Disturbance(v.f_const, v.f_amp, v.f_omega, v.f_phase),
        Sensor(v.noise_std, v.noise_seed, v.encoder_counts),
        theta0=v.theta0, omega0=v.omega0, h_internal=v.h_internal,
        h_smooth=v.h_smooth, armature=armature(v), i0=v.i0, u=v.u, tau_ext=v.tau_ext)


def internal_steps(v, dt: float) -> tuple[float, str]:
    """RK4 steps a communication step of dt [s] may take at most, and the parameter that
    bounds them: h_internal, plus one pass of h_smooth steps when those are in use."""
    count = dt / v.h_internal
    if v.h_smooth > v.h_internal:
        count += dt / v.h_smooth
    return count, "h_internal"


def advance(motor: DCMotor, v, t: float, dt: float) -> str | None:
    # dt is finite and > 0: the layer's step rule (rules.step_problem) refuses any other first
    if not dt / motor.h_internal <= MOST_STEPS:   # the step count must be an integer (nan is not)
        return (f"communication step {dt!r} s is more than 2**53 internal steps of h_internal = "
                f"{motor.h_internal!r} s")
    motor.advance(t, dt, v.u, v.tau_ext)
    return None


def outputs(motor: DCMotor) -> dict:
    return {"theta": motor.theta_meas, "omega": motor.omega, "theta_true": motor.theta,
            "tau_friction": motor.tau_friction, "i": motor.i, "di_dt": motor.di_dt}


# the motor's fields in a saved FMU state (fmi_layer/saved_state.py), in order; the rest
# of the motor is made again from the restored parameters by create()
# (the inputs held over the last step, for di_dt, are not: the outputs are made again only at
# the next step, which sets them)
SAVED = (("time", "f64"), ("theta", "f64"), ("omega", "f64"), ("i", "f64"), ("theta_meas", "f64"),
         ("noise", "mt19937"))


def save(motor: DCMotor) -> list:
    _, internal, gauss = motor.sensor.rng.getstate()
    return [motor.time, motor.theta, motor.omega, motor.i, motor.theta_meas,
            (internal[:-1], internal[-1], gauss)]


def load(motor: DCMotor, fields) -> None:
    motor.time, motor.theta, motor.omega, motor.i, motor.theta_meas, (words, index, gauss) = fields
    motor.sensor.rng.setstate((3, tuple(words) + (index,), gauss))


# ---- ModelStructure (esoservo/build/structure.py): what each output depends on ---------------
# Step Mode: the outputs are those of the motor's state at the communication point, which u and
# tau_ext only change through the next doStep (no direct feedthrough). Initialization: the
# outputs come from the parameters, not from the inputs: theta0 through the sensor (noise,
# encoder), omega0, and Ff(omega0) with the friction parameters. (With Model Exchange's STATES
# the outputs depend on the states.) The current starts at i0 with the circuit (L > 0), else 0.
_FRICTION = ("l1", "l2", "l3", "l4", "l5")   # Ff(v), esoservo/servo/model.py
DEPENDENCIES = {"theta": (), "omega": (), "theta_true": (), "tau_friction": (), "i": ()}
INITIAL_DEPENDENCIES = {"theta": ("theta0", "noise_std", "noise_seed", "encoder_counts"),
                        "omega": ("omega0",), "theta_true": ("theta0",),
                        "tau_friction": ("omega0", *_FRICTION),
                        "i": ("L", "i0")}   # i0 when L > 0, else 0


# ---- Model Exchange (docs: me-design; the C twins are c/dcmotor_model.c's model_me_*) ----------
DESCRIPTION += ("; Model Exchange: states theta_true, omega, i, no event indicators "
                "(the tanh friction law is smooth), theta quantized without noise")
# der(omega): the derivative variable of the state omega; computed in Model Exchange only (a
# Co-Simulation step has no use for it: 0 there)
VARIABLES += (V("alpha", "local", 0.0, "rad/s2",
                "angular acceleration der(omega) (Model Exchange; 0 in Co-Simulation)"),)
# the continuous states in order, each (state variable, its derivative variable); with L = 0 the
# current is frozen (i = 0, di_dt = 0): FMI fixes the number of states in the modelDescription
STATES = (("theta_true", "omega"), ("omega", "alpha"), ("i", "di_dt"))
# ModelStructure in Model Exchange (build/structure.py leaves states and time out of a
# Co-Simulation description): in Continuous-Time Mode the outputs are functions of the states;
# der(omega) of the inputs (u without the circuit, kt*i with it), omega, i and f(t); der(i) of
# u, omega, i. At initialization the derivatives follow from the inputs, the start time and the
# parameters of the states' starts and of the right-hand side.
_DISTURBANCE = ("f_const", "f_amp", "f_omega", "f_phase")
DEPENDENCIES = {**DEPENDENCIES, "theta": ("theta_true",), "omega": ("omega",), "theta_true": ("theta_true",),
                "tau_friction": ("omega",), "i": ("i",),
                "alpha": ("u", "tau_ext", "omega", "i", "time"), "di_dt": ("u", "omega", "i")}
INITIAL_DEPENDENCIES = {**INITIAL_DEPENDENCIES,
                        "alpha": ("u", "tau_ext", "time", "omega0", "i0", "m", "kf", "B", *_FRICTION, "L", "kt",
                                  *_DISTURBANCE),
                        "di_dt": ("u", "omega0", "i0", "L", "R", "kt")}


def me_check(v) -> list[str]:
    """What Model Exchange cannot provide with these values (exitInitializationMode): the noise,
    drawn once per communication step in Co-Simulation, has no equivalent there."""
    if v.noise_std > 0.0:
        return [f"noise_std = {v.noise_std!r} rad must be 0 in Model Exchange: the sensor noise is drawn "
                "once per communication step, which Model Exchange has no equivalent of (theta is the "
                "quantized theta_true there)"]
    return []


def me_states(motor: DCMotor) -> list[float]:
    return [motor.theta, motor.omega, motor.i]


def me_set_states(motor: DCMotor, x) -> None:
    motor.theta, motor.omega, motor.i = x


def me_evaluate(motor: DCMotor, v, t: float) -> tuple[dict, list]:
    """The outputs and derivative variables at t [s] with the inputs in v and the states as set:
    DCMotor.derivatives, the RK4 stages' right-hand side; theta is quantized, without noise."""
    dx = list(motor.derivatives(t, motor.theta, motor.omega, motor.i, v.u, v.tau_ext))
    motor.time = t
    motor.theta_meas = motor.sensor.read(motor.theta)    # noise_std is 0 (me_check): no draw
    return {**outputs(motor), "alpha": dx[1], "di_dt": dx[2]}, dx


def me_event(motor: DCMotor, v, t: float) -> tuple[float, str | None]:
    return math.inf, None    # no time events; the friction law is smooth: no state events
