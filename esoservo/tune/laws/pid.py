"""tune's PID: pole placement of the loop with viscous friction,
m s^3 + (B + kf kd) s^2 + kf kp s + kf ki = m (s + wc)^3, wc from PID_BANDWIDTHS with
wc*Ts <= PID_WCTS_MAX, each with the derivative a plain difference (Tf = 0) and filtered at
PID_FILTERS * wc (Tf = 1/(that)): the filter is what keeps an encoder's counts (differenced
every Ts) out of u; the integral holds the load."""
from __future__ import annotations

import numpy as np

from esoservo.controller_fmu.laws import Gains
from esoservo.controller_fmu.laws.pid import LAW

from . import TuneLaw

PID_FILTERS = (None, 10.0, 3.0)   # 1, the derivative filter's pole over wc (None: no filter)
PID_WCTS_MAX = 0.2      # 1, largest wc*Ts of the pole placement
PID_BANDWIDTHS = (10.0, 30.0, 100.0, 200.0, 300.0, 500.0, 1000.0, 2000.0, 3000.0)   # rad/s


class PidTune(TuneLaw):
    law = LAW

    def gain_sets(self, motor, nominal, Ts):
        m, kf, B = nominal.m, nominal.kf, nominal.B
        for wc in PID_BANDWIDTHS:
            if wc * Ts <= PID_WCTS_MAX:
                kd = max(0.0, (3.0 * m * wc - B) / kf)
                for n in PID_FILTERS:
                    yield Gains(kp=3.0 * m * wc * wc / kf, ki=m * wc ** 3 / kf, kd=kd,
                                Tf=0.0 if n is None else float(f"{1.0 / (n * wc):.3g}"))

    def controller(self, gains, nominal, Ts):
        kp, ki, kd, Tf = gains.kp, gains.ki, gains.kd, gains.Tf
        # c = (integral before this sample rad.s, derivative rad/s, previous z1 rad)
        # integral_k = integral + Ts*z1; derivative_k = (Tf*derivative + z1 - z1_prev)/(Tf + Ts)
        h = 1.0 / (Tf + Ts)
        z1_gain = kp + ki * Ts + kd * h
        Cc = np.array([[ki, kd * Tf * h, -kd * h]])
        Dc = np.array([[-z1_gain, z1_gain, 0.0, 0.0]])
        Ac = np.array([[1.0, 0.0, 0.0], [0.0, Tf * h, -h], [0.0, 0.0, 0.0]])
        z1_row = np.array([-1.0, 1.0, 0.0, 0.0])
        Bw = np.vstack([Ts * z1_row, h * z1_row, z1_row])
        Bu = np.zeros((3, 1))
        return Ac, Bw, Bu, Cc, Dc


TUNE = PidTune()
