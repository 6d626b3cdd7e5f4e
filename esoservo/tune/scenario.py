"""The scenario tune writes (runnable by `esoservo run` as it is) and the spec metrics of a run.

Instances: reference (our Trajectory), plant (our DCMotor set to the motor file's motor:
its true parameters are the nominal model's, plus the load torque as f_const and the
encoder), controller (our ESOController with the tuning, saturated at the voltage limit).
The controller is stepped after the plant (no sampling delay), every Ts.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from esoservo.controller_fmu.interface import UNIT
from esoservo.controller_fmu.laws import GAINS, LAWS, Gains, law_named
from esoservo.servo.model import PARAMETERS, MotorParameters
from esoservo.servo.paper import TS

from .laws import tune_law
from .motorfile import MotorFile

MODELS = ("DCMotor", "ESOController", "Trajectory")
GAIN_UNITS = {g.name: UNIT[g.name] for g in GAINS}   # the FMU's table
RECORD = ("reference.x1d", "plant.theta_true", "plant.theta", "controller.u", "controller.z1",
          "controller.beta_hat", "controller.xhat3")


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


def scenario_text(motor: MotorFile, nominal: MotorParameters, law: str, gains: Gains, Ts: float,
                  fmu_dir: Path, out_dir: Path, stop_time: float | None = None) -> str:
    """The TOML of the scenario; FMU paths relative to out_dir when they can be."""
    def fmu(model):
        path = Path(fmu_dir).resolve() / f"{model}.fmu"
        try:
            return os.path.relpath(path, Path(out_dir).resolve())
        except ValueError:   # another drive (Windows)
            return str(path)
    stop = horizon(motor) if stop_time is None else stop_time
    ref = (["shape = 0                 # the paper's atan(sin t)*(1 - exp(-0.01 t^3)) rad"]
           if motor.shape == "paper" else
           ["shape = 1                 # amplitude*sin(omega*t)",
            f"amplitude = {_num(motor.amplitude)}   # rad",
            f"omega = {_num(2 * math.pi * motor.frequency)}   # rad/s, = 2*pi*{motor.frequency:g} Hz"])
    plant = [f"{p.name} = {_num(getattr(nominal, p.name))}   # {p.unit}, {p.description}"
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
        "record = [" + ", ".join(f'"{r}"' for r in RECORD) + "]",
        "",
        "[metrics]   # error = x1d - theta_true (the true position, not the encoder's)",
        "error = [\"reference.x1d\", \"plant.theta_true\"]",
        "input = \"controller.u\"",
        f"after = {_num(motor.settling_time)}   # s, the spec's settling time",
        "",
        "[instances.reference]",
        f"fmu = \"{fmu('Trajectory')}\"",
        "[instances.reference.parameters]", *ref,
        "",
        "[instances.plant]",
        f"fmu = \"{fmu('DCMotor')}\"",
        "[instances.plant.parameters]", *plant,
        "",
        "[instances.controller]",
        f"fmu = \"{fmu('ESOController')}\"",
        "[instances.controller.parameters]", *ctrl,
        "",
    ]
    for a, b in (("reference.x1d", "controller.x1d"), ("reference.dx1d", "controller.dx1d"),
                 ("reference.ddx1d", "controller.ddx1d"), ("plant.theta", "controller.theta_meas"),
                 ("controller.u", "plant.u")):
        lines += ["[[connections]]", f"from = \"{a}\"", f"to = \"{b}\""]
    return "\n".join(lines) + "\n"


@dataclass
class RunMetrics:
    """The spec's figures of one run (after the settling time unless said)."""
    max_error: float          # rad, max |x1d - theta_true|
    rms_error: float          # rad
    chatter: float            # V, mean |u_k - u_(k-1)|
    saturated: float          # 1, fraction of samples (whole run) with |u| at the limit
    peak_error: float         # rad, max |x1d - theta_true| over the whole run
    u_peak: float             # V, max |u| over the whole run
    beta_hat_final: float     # rad/s2
    beta_hat_growth: float    # rad/s2 per s, slope of beta_hat over the last 10 % of the run

    def meets(self, motor: MotorFile, margin: float = 1.0) -> bool:
        ok = self.max_error <= margin * motor.max_error
        if motor.max_chatter is not None:
            ok = ok and self.chatter <= margin * motor.max_chatter
        return bool(ok and self.saturated == 0.0)


def run_metrics(time, x1d, theta_true, u, beta_hat, settling_time: float,
                voltage_limit: float) -> RunMetrics:
    time, x1d, theta_true, u, beta_hat = (np.asarray(a, dtype=float)
                                          for a in (time, x1d, theta_true, u, beta_hat))
    err = np.abs(x1d - theta_true)
    after = time >= settling_time
    if not np.all(np.isfinite(err)) or not np.all(np.isfinite(u)):
        inf = float("inf")
        return RunMetrics(inf, inf, inf, 1.0, inf, inf, inf, inf)
    ua = u[after]
    last = time >= time[0] + 0.9 * (time[-1] - time[0])
    slope = float(np.polyfit(time[last], beta_hat[last], 1)[0]) if last.sum() > 2 else 0.0
    return RunMetrics(
        max_error=float(np.max(err[after])), rms_error=float(np.sqrt(np.mean(err[after] ** 2))),
        chatter=float(np.mean(np.abs(np.diff(ua)))) if len(ua) > 1 else 0.0,
        saturated=float(np.mean(np.abs(u) >= voltage_limit * (1 - 1e-12))),
        peak_error=float(np.max(err)), u_peak=float(np.max(np.abs(u))),
        beta_hat_final=float(beta_hat[-1]), beta_hat_growth=slope)


def result_metrics(result, motor: MotorFile) -> RunMetrics:
    """RunMetrics of a co-simulation result (esoservo.cosim Result) or a read result.csv."""
    return run_metrics(result.time, result["reference.x1d"], result["plant.theta_true"],
                       result["controller.u"], result["controller.beta_hat"],
                       motor.settling_time, motor.voltage_limit)


def ensure_fmus(fmu_dir: Path) -> Path:
    """Our three FMUs in fmu_dir (built there if missing); returns the folder."""
    from esoservo.build.python_fmi2 import build_fmu
    fmu_dir = Path(fmu_dir)
    for model in MODELS:
        if not (fmu_dir / f"{model}.fmu").is_file():
            build_fmu(model, fmu_dir)
    return fmu_dir


def run(scenario_path: Path, native: bool = True):
    """One run of a written scenario with our FMUs (their native builds by default), in memory."""
    from esoservo.cosim import load_scenario, run_scenario
    scenario = load_scenario(scenario_path)
    if native:
        from esoservo.runs.native_counterparts import use_native
        use_native(scenario)
    return run_scenario(scenario, keep=True)
