"""The scenario tune writes (runnable by `esoservo run` as it is) and the spec metrics of a run.

Instances: reference (our Trajectory), plant (our DCMotor set to the motor file's motor:
its true parameters are the nominal model's, plus the load torque as f_const and the
encoder; with an inductance in the file, its armature circuit L, R, kt too, B then the
mechanical viscous friction alone and the RK4 steps short against L/R), controller (our
ESOController with the tuning, saturated at the voltage limit).
The controller is stepped after the plant (no sampling delay), every Ts.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from esoservo.controller_fmu.interface import UNIT
from esoservo.runs.spec import SATURATION, Spec, Verdict
from esoservo.controller_fmu.laws import GAINS, LAWS, Gains, law_named
from esoservo.plant_fmu.interface import VARIABLES as PLANT_VARIABLES
from esoservo.servo.model import PARAMETERS, MotorParameters
from esoservo.servo.paper import TS

from .laws import tune_law
from .motorfile import MotorFile
from .nominal import armature

MODELS = ("DCMotor", "ESOController", "Trajectory")
GAIN_UNITS = {g.name: UNIT[g.name] for g in GAINS}   # the FMU's table
RECORD = ("reference.x1d", "plant.theta_true", "plant.theta", "controller.u", "controller.z1",
          "controller.beta_hat", "controller.xhat3")


# the plant's RK4 steps with the armature circuit: at most this share of L/R (h*R/L <= 0.5: the
# electrical mode's decay per step exact to 3e-4, where RK4's stability bound is 2.785)
STEPS_PER_TAU = 0.5
PLANT_STEPS = {v.name: v.start for v in PLANT_VARIABLES
               if v.name in ("h_internal", "h_smooth")}   # s, the DCMotor's defaults


def circuit_steps(motor: MotorFile, Ts: float) -> dict:
    """{h_internal, h_smooth: s} for the plant with the armature circuit: the DCMotor's
    default where it is at most STEPS_PER_TAU*L/R, else the longest Ts/n below that; {} without
    a circuit (the defaults)."""
    circuit = armature(motor)
    if circuit is None:
        return {}
    longest = STEPS_PER_TAU * circuit.L / circuit.R
    return {name: h if h <= longest else Ts / math.ceil(Ts / longest - 1e-9)
            for name, h in PLANT_STEPS.items()}


def horizon(motor: MotorFile) -> float:
    """s: the verification run's length, the settling time plus two periods of a sine (one of
    the paper's reference, 2*pi s), at least 1 s, rounded up to 0.1 s and to a whole number
    of sample times: long enough to see the error and chattering settled."""
    after = max(2.0 / motor.frequency, 1.0) if motor.shape == "sine" else 2.0 * math.pi
    stop = math.ceil((motor.settling_time + after) * 10.0 - 1e-9) / 10.0
    Ts = motor.sample_time or TS
    return round(math.ceil(stop / Ts - 1e-9) * Ts, 12)


def _num(x: float) -> str:
    return repr(float(x))


def fmu_path(fmu_dir: Path, model: str, native: bool) -> Path:
    """Where tune's scenario finds one of our FMUs: the Python build fmu_dir/X.fmu, or its
    native build fmu_dir/native/X.fmu (as `esoservo build` writes them)."""
    from esoservo.build.native import native_path
    return native_path(model, 2, Path(fmu_dir) / "native") if native else Path(fmu_dir) / f"{model}.fmu"


def scenario_text(motor: MotorFile, nominal: MotorParameters, law: str, gains: Gains, Ts: float,
                  fmu_dir: Path, out_dir: Path, stop_time: float | None = None,
                  native: bool = False) -> str:
    """The TOML of the scenario; FMU paths relative to out_dir when they can be. native (what
    tune writes unless --python): the scenario names our FMUs' native builds (a run of about
    0.1-0.3 s instead of tens of seconds; ensure_fmus builds them), with a comment naming the
    Python builds of the same models; else the Python builds."""
    def relative(path):
        path = Path(path).resolve()
        try:
            return os.path.relpath(path, Path(out_dir).resolve())
        except ValueError:   # another drive (Windows)
            return str(path)

    def fmu(model):
        line = f"fmu = \"{relative(fmu_path(fmu_dir, model, native))}\""
        if native:
            line += f"   # native build; the Python build: \"{relative(fmu_path(fmu_dir, model, False))}\""
        return line
    stop = horizon(motor) if stop_time is None else stop_time
    ref = (["shape = 0                 # the paper's atan(sin t)*(1 - exp(-0.01 t^3)) rad"]
           if motor.shape == "paper" else
           ["shape = 1                 # amplitude*sin(omega*t)",
            f"amplitude = {_num(motor.amplitude)}   # rad",
            f"omega = {_num(2 * math.pi * motor.frequency)}   # rad/s, = 2*pi*{motor.frequency:g} Hz"])
    circuit = armature(motor)
    true = {p.name: getattr(nominal, p.name) for p in PARAMETERS}
    plant = []
    if circuit is not None:    # the real motor: its circuit, B without the back EMF
        true["B"] = motor.viscous_friction
        plant += [f"L = {_num(circuit.L)}   # H, armature inductance (the armature circuit on)",
                  f"R = {_num(circuit.R)}   # Ohm, armature resistance",
                  f"kt = {_num(circuit.kt)}   # N.m/A, torque constant"]
        plant += [f"{name} = {_num(h)}   # s, RK4 step, <= {STEPS_PER_TAU:g}*L/R"
                  for name, h in circuit_steps(motor, Ts).items()]
    plant[:0] = [f"{p.name} = {_num(true[p.name])}   # {p.unit}, "
                 + ("viscous friction of the mechanics (the back EMF is in the circuit)"
                    if circuit is not None and p.name == "B" else
                    "unused with the circuit (torque kt*i)" if circuit is not None and p.name == "kf"
                    else p.description)
                 for p in PARAMETERS]
    plant.append(f"f_const = {_num(motor.load_torque + motor.disturbance)}   # N.m, load torque "
                 "(positive opposes positive motion)")
    if motor.counts_per_rev:
        plant.append(f"encoder_counts = {motor.counts_per_rev}   # counts per revolution")
    ctrl = [f"law = {LAWS.index(law_named(law))}                   # "
            + ", ".join(f"{k} = {each.name}" for k, each in enumerate(LAWS)),
            f"Ts = {_num(Ts)}   # s, sample time"]
    ctrl += [f"{g} = {_num(getattr(gains, g))}   # {GAIN_UNITS[g]}" for g in tune_law(law).gain_names]
    ctrl += [f"{p.name}_nom = {_num(getattr(nominal, p.name))}   # {p.unit}, nominal {p.description}"
             for p in PARAMETERS]
    ctrl += ["saturate = true",
             f"u_min = {_num(-motor.voltage_limit)}   # V",
             f"u_max = {_num(motor.voltage_limit)}   # V"]
    lines = [
        f"# Written by `esoservo tune {Path(motor.path).name}`: {law} tuned for this motor.",
        "# Units: SI, radians. Paths are relative to this file. Run: esoservo run scenario.toml",
        f"description = \"{law} tuned by esoservo tune for {Path(motor.path).name}\"",
        "",
        "[simulation]",
        "start_time = 0.0",
        f"stop_time = {_num(stop)}   # s, settling time + two periods of the reference",
        f"step_size = {_num(Ts)}   # s, = the controller's Ts",
        "algorithm = \"gauss-seidel\"",
        "order = [\"reference\", \"plant\", \"controller\"]   # plant before controller: no delay",
        f"output_interval = {_num(Ts)}   # s, every sample (the chattering metric needs them all)",
        "record = [" + ", ".join(f'"{r}"' for r in RECORD + (("plant.i",) if circuit else ())) + "]",
        "",
        "[metrics]   # error = x1d - theta_true (the true position, not the encoder's)",
        "error = [\"reference.x1d\", \"plant.theta_true\"]",
        "input = \"controller.u\"",
        f"after = {_num(motor.settling_time)}   # s, the spec's settling time",
        "",
        "# the motor file's spec: `esoservo run` prints whether this run meets it, computed as",
        "# tune's verification (esoservo/runs/spec.py; windows t >= settling_time)",
        *motor_spec(motor).toml_lines(),
        "",
        "[instances.reference]",
        fmu('Trajectory'),
        "[instances.reference.parameters]", *ref,
        "",
        "[instances.plant]",
        fmu('DCMotor'),
        "[instances.plant.parameters]", *plant,
        "",
        "[instances.controller]",
        fmu('ESOController'),
        "[instances.controller.parameters]", *ctrl,
        "",
    ]
    for a, b in (("reference.x1d", "controller.x1d"), ("reference.dx1d", "controller.dx1d"),
                 ("reference.ddx1d", "controller.ddx1d"), ("plant.theta", "controller.theta_meas"),
                 ("controller.u", "plant.u")):
        lines += ["[[connections]]", f"from = \"{a}\"", f"to = \"{b}\""]
    return "\n".join(lines) + "\n"


def motor_spec(motor: MotorFile) -> Spec:
    """The motor file's spec as a run's [spec] (esoservo.runs.spec, the one home of the verdict
    that tune and `esoservo run` share): its bounds after the settling time, and the drive's
    voltage limit as max_voltage (a run whose u touches it is saturated: a miss)."""
    return Spec(settling_time=motor.settling_time, max_error=motor.max_error,
                max_chatter=motor.max_chatter, max_voltage=motor.voltage_limit)


# the spec's bounds a target share applies to (max_voltage is met or not: u never at the limit)
SHARED_BOUNDS = ("max_error", "max_chatter")


@dataclass
class RunMetrics:
    """The spec's figures of one run: the Spec verdict's (esoservo.runs.spec: window t >= the
    settling time) and a few more for the report."""
    max_error: float          # rad, max |x1d - theta_true| for t >= settling time (the verdict's)
    chatter: float            # V, mean |u_k - u_(k-1)| for t >= settling time (the verdict's; 0 if no bound)
    u_peak: float             # V, max |u| over the whole run (the verdict's max_voltage value)
    met: bool                 # the spec's verdict
    share: float              # 1, the largest value / bound of max_error and max_chatter
    rms_error: float          # rad, RMS of x1d - theta_true for t >= settling time
    saturated: float          # 1, fraction of samples (whole run) with |u| at the limit
    peak_error: float         # rad, max |x1d - theta_true| over the whole run
    beta_hat_final: float     # rad/s2
    beta_hat_growth: float    # rad/s2 per s, slope of beta_hat over the last 10 % of the run

    def within(self, share: float) -> bool:
        """The spec met with each shared bound at most `share` of its limit (1: the spec)."""
        return self.met and self.share <= share


def run_metrics(time, x1d, theta_true, u, beta_hat, spec: Spec) -> tuple[RunMetrics, Verdict]:
    """RunMetrics and the Spec verdict of one run's columns (time s, x1d rad, theta_true rad,
    u V, beta_hat rad/s2)."""
    time, x1d, theta_true, u, beta_hat = (np.asarray(a, dtype=float)
                                          for a in (time, x1d, theta_true, u, beta_hat))
    verdict = spec.verdict(time, x1d - theta_true, u)
    bounds = {b.key: b for b in verdict.bounds}
    err = np.abs(x1d - theta_true)
    after = time >= spec.settling_time
    finite = bool(np.all(np.isfinite(err)) and np.all(np.isfinite(u)))
    inf = float("inf")
    shares = [bounds[k].value / bounds[k].limit for k in SHARED_BOUNDS if k in bounds]
    share = max(shares) if finite and not any(math.isnan(x) for x in shares) else inf
    ua = u[after]
    chatter = bounds["max_chatter"].value if "max_chatter" in bounds else (
        float(np.mean(np.abs(np.diff(ua)))) if len(ua) > 1 and finite else inf)
    last = time >= time[0] + 0.9 * (time[-1] - time[0])
    slope = float(np.polyfit(time[last], beta_hat[last], 1)[0]) if last.sum() > 2 and finite else inf
    limit = spec.max_voltage if spec.max_voltage is not None else inf
    return RunMetrics(
        max_error=bounds["max_error"].value, chatter=chatter,
        u_peak=float(np.max(np.abs(u))) if finite else inf, met=verdict.met, share=share,
        rms_error=float(np.sqrt(np.mean(err[after] ** 2))) if finite and after.any() else inf,
        saturated=float(np.mean(np.abs(u) >= limit * (1 - SATURATION))) if finite else 1.0,
        peak_error=float(np.max(err)) if finite else inf,
        beta_hat_final=float(beta_hat[-1]), beta_hat_growth=slope), verdict


def result_metrics(result, motor: MotorFile) -> RunMetrics:
    """RunMetrics of a co-simulation result (esoservo.cosim Result) or a read result.csv."""
    return result_verdict(result, motor)[0]


def result_verdict(result, motor: MotorFile) -> tuple[RunMetrics, Verdict]:
    """(RunMetrics, the Spec verdict) of a co-simulation result or a read result.csv."""
    return run_metrics(result.time, result["reference.x1d"], result["plant.theta_true"],
                       result["controller.u"], result["controller.beta_hat"], motor_spec(motor))


def ensure_fmus(fmu_dir: Path, native: bool = True) -> Path:
    """Our three FMUs in fmu_dir, and with native their native builds in fmu_dir/native, each
    built there when missing or stale (stamp.on_use: the one rule of a run's first use; a file
    without our stamp is the user's own and is left alone); returns the folder."""
    from esoservo.build import stamp
    fmu_dir = Path(fmu_dir)
    for model in MODELS:
        stamp.on_use(fmu_path(fmu_dir, model, False), "python")
        if native:
            stamp.on_use(fmu_path(fmu_dir, model, True), "native")
    return fmu_dir


def run(scenario_path: Path, native: bool = True):
    """One run of a written scenario with our FMUs (their native builds by default, whatever
    the scenario names), in memory."""
    from esoservo.cosim import load_scenario, run_scenario
    scenario = load_scenario(scenario_path)
    if native:
        from esoservo.runs.native_counterparts import use_native
        use_native(scenario)
    return run_scenario(scenario, keep=True)
