"""The sampled controller every law runs in: the states all laws share (the extended state
observer of eso.py, the filters (11)-(16) of Deng et al. 2015), the sample/hold timing and the
saturation; the law (laws.LAWS) gives the output.

`SampledController.start(y0, ref0)` gives u_0 from the first sample; `sample(y, ref)` first
advances every internal state by Ts from the previous sample (forward Euler, driven by the
previous sample and the held u), then computes the new u from the new sample. All signals SI:
y [rad], u [V].
"""
from __future__ import annotations

from dataclasses import dataclass

from ...servo.model import MotorParameters
from ...servo.paper import GAINS
from ..eso import ExtendedStateObserver
from .law import Gain, Law

# the gains of the shared states, read by the laws that name them in Law.reads
SHARED_GAINS = (
    Gain("alpha", "1", GAINS["alpha"], "filter gain alpha", minimum=0.0),
    Gain("w0", "rad/s", GAINS["w0"], "observer bandwidth w0", minimum=0.0),
)


@dataclass
class Reference:
    x1d: float = 0.0         # rad
    dx1d: float = 0.0        # rad/s
    ddx1d: float = 0.0       # rad/s2


class SampledController:
    def __init__(self, law: Law | str, gains, nominal: MotorParameters, Ts: float,
                 u_limits: tuple[float, float] | None = None):
        if not isinstance(law, Law):
            from . import law_named
            law = law_named(law)
        self.law, self.g, self.nominal, self.Ts = law, gains, nominal, Ts
        self.u_limits = u_limits
        self.eso = ExtendedStateObserver(gains.w0, nominal, Ts)
        # filters (11)-(16)
        self.zf = 0.0            # rad
        self.p = 0.0             # rad
        # adaptation (21)
        self.abs_mu0 = 0.0
        self.int_abs_mu = 0.0    # rad.s
        # the tracking error's integral and filtered derivative, for a law that uses them
        self.integral = 0.0      # rad.s
        self.derivative = 0.0    # rad/s
        # the previous sample, which drives the forward-Euler updates
        self.y = 0.0
        self.z1 = 0.0
        self.mu = 0.0
        self.g_filter = 0.0
        self.beta_hat = gains.beta_hat0
        self.u = 0.0

    # ---- sample instants ------------------------------------------------------------
    def start(self, y: float, ref) -> float:
        a = self.g.alpha
        z1 = ref.x1d - y
        self.p = (a + 1.0) * z1          # so that g(0) = 0
        self.zf = 0.0
        self.abs_mu0 = abs(z1 + self.zf)
        self.int_abs_mu = 0.0
        self.integral = 0.0
        self.derivative = 0.0
        return self._output(y, z1, ref, first=True)

    def sample(self, y: float, ref) -> float:
        Ts, a = self.Ts, self.g.alpha
        # advance the states from the previous sample (forward Euler over Ts)
        if self.law.observe is None:
            self.eso.update(self.y, self.u)
        else:
            self.law.observe(self)
        z1_prev, zf_prev, p_prev = self.z1, self.zf, self.p
        self.zf = zf_prev + Ts * (-zf_prev + self.g_filter)
        self.p = p_prev + Ts * (-(a + 2.0) * p_prev + ((a + 1.0) * (a + 2.0) - a) * z1_prev - zf_prev)
        return self._output(y, ref.x1d - y, ref, first=False)

    def _output(self, y: float, z1: float, ref, first: bool) -> float:
        a = self.g.alpha
        gf = self.p - (a + 1.0) * z1
        mu = z1 + self.zf
        u = self.law.output(self, y, z1, mu, gf, ref, first)
        if self.u_limits is not None:
            u = min(max(u, self.u_limits[0]), self.u_limits[1])
        self.y, self.z1, self.mu, self.g_filter, self.u = y, z1, mu, gf, u
        return u
