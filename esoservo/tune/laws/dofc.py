"""tune's DOFC (no observer): the same filters and error dynamics as OFCESO (alpha from the
grid, Euler alpha*Ts <= ALPHATS_MAX); the load and the Coulomb friction, d = (|f| + l1)/m
rad/s2, are held only by the switching term beta*sgn(mu), so beta > d (the paper: 55 rad/s2 for
d = 50); the linear prediction leaves the load out (the switching term holds it) and refine
tries beta = DOFC_BETA_SHARES * d, smallest first (each flip of sgn(mu) moves u by
2*(m/kf)*beta)."""
from __future__ import annotations

import numpy as np

from esoservo.controller_fmu.laws import Gains
from esoservo.controller_fmu.laws.dofc import LAW

from . import ALPHAS, ALPHATS_MAX, Infeasible, TuneLaw

DOFC_BETA_SHARES = (1.1, 1.5, 2.0)   # 1, of d = (|f| + l1)/m: beta tried by refine


def dofc_disturbance(motor, nominal) -> float:
    """rad/s2: what beta must exceed, (|f| + l1)/m (at least 1 rad/s2)."""
    return max(1.0, (abs(motor.load_torque + motor.disturbance) + nominal.l1) / nominal.m)


def dofc_betas(motor, nominal) -> list[float]:
    """rad/s2: the betas refine tries, smallest first, three significant digits."""
    d = dofc_disturbance(motor, nominal)
    return [float(f"{share * d:.3g}") for share in DOFC_BETA_SHARES]


class DofcTune(TuneLaw):
    law = LAW

    def gain_sets(self, motor, nominal, Ts):
        beta = DOFC_BETA_SHARES[0] * dofc_disturbance(motor, nominal)
        for a in ALPHAS:
            if a * Ts <= ALPHATS_MAX:
                yield Gains(alpha=a, beta=beta)

    def controller(self, gains, nominal, Ts):
        m, kf, B = nominal.m, nominal.kf, nominal.B
        a = gains.alpha
        k = m / kf
        # c = (zf, p); u = (m/kf)*(ddx1d + z1 - zf - (a+3)*g) + (B/kf)*dx1d
        Cc = np.array([[-k, -k * (a + 3.0)]])
        z1_gain = k * (1.0 + (a + 3.0) * (a + 1.0))
        Dc = np.array([[-z1_gain, z1_gain, B / kf, k]])
        Ac = np.eye(2) + Ts * np.array([[-1.0, 1.0], [-1.0, -(a + 2.0)]])
        z1_row = np.array([-1.0, 1.0, 0.0, 0.0])
        Bw = Ts * np.vstack([-(a + 1.0) * z1_row, ((a + 1.0) * (a + 2.0) - a) * z1_row])
        Bu = np.zeros((2, 1))
        return Ac, Bw, Bu, Cc, Dc

    def predicted_load(self, motor) -> float:
        return 0.0     # beta*sgn(mu) holds it, which the linear loop cannot see

    def variants(self, motor, nominal, candidate) -> list:
        from dataclasses import replace
        return [replace(candidate.gains, beta=b) for b in dofc_betas(motor, nominal)]

    def at_euler_limit(self, gains, Ts: float) -> bool:
        return gains.alpha * Ts >= ALPHATS_MAX * 0.99

    def euler_gains(self, gains) -> str:
        return f"alpha {gains.alpha:g}, alpha*Ts <= {ALPHATS_MAX:g}"

    def infeasible_after_runs(self, motor, nominal, trials):
        if not trials:
            return None
        d = dofc_disturbance(motor, nominal)
        beta = min(t.gains.beta for t in trials)
        return Infeasible("robust gain", f"DOFC has no observer: the load and the Coulomb friction "
                          f"(|f| + l1)/m = {d:.4g} rad/s2 are held only by beta*sgn(mu) with beta > "
                          f"that, and each flip of sgn(mu) moves u by 2*(m/kf)*beta = "
                          f"{2.0 * nominal.m / nominal.kf * beta:.3g} V at beta = {beta:.4g} rad/s2, "
                          "while z1 on the sliding surface decays only as the filter's e^-t; use "
                          "--law ofceso or --law ladrc (their observers estimate the load), a "
                          "smaller load, or relax max_error / max_chatter")


TUNE = DofcTune()
