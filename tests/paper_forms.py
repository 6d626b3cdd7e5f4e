"""The sampled laws written straight from control-law.md (the paper's forms), as a second
implementation for the tests: filters (11)-(16) with p' in the paper's form, the ESO (5)-(6),
OFCESO (18)-(21) and DOFC (28), each state advanced by forward Euler over Ts from the
previous sample, as the discretization section prescribes. Shares no code with
controller_fmu: only the numbers of esoservo.servo.paper."""
import math

from esoservo.servo.paper import GAINS, PLANT, TS


def _S(v, p):
    return math.tanh(p["l2"] * v)


def _P(v, p):
    return math.tanh(p["l4"] * v) - math.tanh(p["l5"] * v)


def _phi(v, p):
    return (p["B"] * v + p["l1"] * _S(v, p) + p["l3"] * _P(v, p)) / p["m"]


def _sgn(x):
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


def paper_law(law, samples, beta=GAINS["beta"], Ts=TS, p=PLANT, alpha=GAINS["alpha"],
              gamma=GAINS["gamma"], w0=GAINS["w0"], bh0=GAINS["beta_hat0"]):
    """u_k [V] for the samples (y, x1d, dx1d, ddx1d) at t_0, t_1, ... of "OFCESO" or "DOFC"."""
    out = []
    zf = xh1 = xh2 = xh3 = int_abs_mu = 0.0
    for k, (y, x1d, dx1d, ddx1d) in enumerate(samples):
        z1 = x1d - y
        if k == 0:
            p_f = (alpha + 1.0) * z1          # g(0) = 0
            mu0 = abs(z1)
        else:   # advance every state over Ts from the previous sample
            g_prev = p_f - (alpha + 1.0) * z1_prev
            e = y_prev - xh1
            xh1, xh2, xh3 = (xh1 + Ts * (xh2 + 3 * w0 * e),
                             xh2 + Ts * ((p["kf"] / p["m"]) * u_prev - _phi(xh2, p) + xh3
                                         + 3 * w0 ** 2 * e),
                             xh3 + Ts * w0 ** 3 * e)
            zf, p_f = (zf + Ts * (-zf + g_prev),
                       p_f + Ts * (-(alpha + 1.0) * (g_prev + z1_prev) - g_prev + z1_prev - zf))
        g = p_f - (alpha + 1.0) * z1
        mu = z1 + zf
        if k:
            int_abs_mu += 0.5 * Ts * (abs(mu_prev) + abs(mu))
        common = ddx1d + z1 - zf - (alpha + 3.0) * g
        if law == "OFCESO":
            bh = bh0 + gamma * (abs(mu) - mu0) + gamma * int_abs_mu                 # (21)
            u = ((p["m"] / p["kf"]) * (common - xh3 + bh * _sgn(mu))
                 + (p["B"] * xh2 + p["l1"] * _S(xh2, p) + p["l3"] * _P(xh2, p)) / p["kf"])  # (18)
        elif law == "DOFC":
            u = ((p["m"] / p["kf"]) * (common + beta * _sgn(mu))
                 + (p["B"] * dx1d + p["l1"] * _S(dx1d, p) + p["l3"] * _P(dx1d, p)) / p["kf"])  # (28)
        else:
            raise ValueError(law)
        out.append(u)
        y_prev, z1_prev, mu_prev, u_prev = y, z1, mu, u
    return out


def synthetic_samples(n, Ts=TS):
    """A measured position that wanders around the paper's reference: (y, x1d, dx1d, ddx1d)."""
    from esoservo.trajectory_fmu.trajectory import paper
    rows = []
    for k in range(n):
        t = k * Ts
        x1d, dx1d, ddx1d = paper(t + 1.0)
        rows.append((x1d - 2e-3 * math.sin(40.0 * t + 0.3), x1d, dx1d, ddx1d))
    return rows
