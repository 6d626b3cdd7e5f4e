"""Small probe FMUs that are not ours (pythonfmu scripts built per test session).

Each script has its own module name: pythonfmu FMUs whose scripts share a module name
run the first one's code in one process.

* signal_probe: inputs u_c (Real, continuous) and u_d (Real, discrete); outputs
  y_c = u_c, y_d = u_d (direct feedthrough), x = integral of u_c (explicit Euler over
  each communication step: x += u_c*h, so x(t_k) = h * sum of u_c over the steps before).
* pi: a discrete PI controller, u = kp*e + ki*integral(e), e = r - y (integral by
  explicit Euler over each step), with outputs u and e (pythonfmu 0.7 declares no units).
* integrator: x' = k*u by explicit Euler; with u = x fed back it grows by (1 + k*h)
  per step (a loop that diverges for k > 0); a non-finite u makes doStep Discard.
"""
from __future__ import annotations

import pathlib

SIGNAL_PROBE = '''
from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real


class ProbeSignalSink(Fmi2Slave):
    """y_c = u_c, y_d = u_d; x += u_c*h."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u_c = 0.0
        self.u_d = 0.0
        self.x = 0.0
        self.register_variable(Real("u_c", causality=Fmi2Causality.input))
        self.register_variable(Real("u_d", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.discrete))
        self.register_variable(Real("y_c", causality=Fmi2Causality.output,
                                    getter=lambda: self.u_c))
        self.register_variable(Real("y_d", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.discrete,
                                    getter=lambda: self.u_d))
        self.register_variable(Real("x", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.x += self.u_c * step_size
        return True
'''

PI = '''
from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real


class ProbePIController(Fmi2Slave):
    """u = kp*e + ki*xi, e = r - y, xi += e*h each step; u [V], e in the unit of r."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.kp = 1.0
        self.ki = 0.0
        self.r = 0.0
        self.y = 0.0
        self.xi = 0.0
        self.register_variable(Real("kp", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("ki", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("r", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.input))
        self.register_variable(Real("e", causality=Fmi2Causality.output,
                                    getter=lambda: self.r - self.y))
        self.register_variable(Real("u", causality=Fmi2Causality.output,
                                    getter=lambda: self.kp * (self.r - self.y) + self.ki * self.xi))

    def do_step(self, current_time, step_size):
        self.xi += (self.r - self.y) * step_size
        return True
'''

INTEGRATOR = '''
import math

from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status


class ProbeGainIntegrator(Fmi2Slave):
    """x' = k*u by explicit Euler over each communication step; x starts at x0."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.x0 = 1.0
        self.u = 0.0
        self.x = 1.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        if not math.isfinite(self.u):
            self.log(f"u = {self.u} is not finite", status=Fmi2Status.error)
            return False            # Discard
        self.x += self.k * self.u * step_size
        return True
'''

SCRIPTS = {"signal_probe": ("probe_signal_sink", SIGNAL_PROBE),
           "pi": ("probe_pi_controller", PI),
           "integrator": ("probe_gain_integrator", INTEGRATOR)}


def build_probes(folder) -> dict[str, str]:
    """Build every probe FMU into `folder`; {key: path of the .fmu}."""
    from pythonfmu.builder import FmuBuilder
    folder = pathlib.Path(folder)
    out = {}
    for key, (module, text) in SCRIPTS.items():
        script = folder / f"{module}.py"
        script.write_text(text)
        out[key] = str(FmuBuilder.build_FMU(script, dest=folder))
    return out


def build_table_probe(script, **kwargs):
    """Build a pythonfmu probe whose script imports our TableSlave as `fmi_layer.slave`: the
    FMU carries esoservo/fmi_layer as its own top-level package (its modules import each
    other relatively), so it runs in native hosts that cannot import esoservo. The builder
    imports the script, so esoservo's folder is on sys.path while it does."""
    import sys

    from pythonfmu.builder import FmuBuilder

    from esoservo.base import paths
    sys.path.insert(0, str(paths.PACKAGE))
    try:
        return pathlib.Path(FmuBuilder.build_FMU(
            script, project_files=[paths.PACKAGE / "fmi_layer"], **kwargs))
    finally:
        sys.path.remove(str(paths.PACKAGE))
