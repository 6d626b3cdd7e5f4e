"""tune's per-law objects (esoservo/tune/laws: ofceso.py, ladrc.py, dofc.py and the base in
__init__.py) pinned where mutation testing (benchmarks/mutation.py) found them loose: each law's
linear model against the controller's own code (controller_fmu/laws, stepped sample by sample),
the grids at their Euler limits from both sides, and the rules the modules document (gamma's
chatter bound, the floor's beta_hat0, DOFC's robust gain). Fast: no simulation."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from esoservo.controller_fmu.laws import LAWS, Gains, Reference, SampledController
from esoservo.servo.model import MotorParameters
from esoservo.servo.paper import GAINS
from esoservo.tune.laws import (ALPHAS, ALPHATS_MAX, W0S, W0TS_MAX, Infeasible, TuneLaw, tune_law)
from esoservo.tune.laws import dofc, ladrc, ofceso
from esoservo.tune.motorfile import read_motor_file
from esoservo.tune.nominal import nominal_model, reference_peaks
from esoservo.tune.scenario import horizon

EXAMPLE = read_motor_file(Path(__file__).parent / "data" / "motor_example.toml")
# a nominal model with friction terms off (the linear model leaves them out) and every other
# value distinct, so that a coefficient read from the wrong one shows
NOMINAL = MotorParameters(m=1.3e-5, kf=0.0124, B=3.1e-4, l1=0.0, l2=0.0, l3=0.0, l4=0.0, l5=0.0)


def motor(**changes):
    return dataclasses.replace(EXAMPLE, **changes)


def down(x):
    return math.nextafter(x, -math.inf)


def up(x):
    return math.nextafter(x, math.inf)


# ---- the linear model is the controller's code ----------------------------------------------------
def states(law, c):
    """The controller's internal states in the order of the law's linear model (its docstring)."""
    eso = (c.eso.xh1, c.eso.xh2, c.eso.xh3)
    return np.array({"OFCESO": eso + (c.zf, c.p), "DOFC": (c.zf, c.p), "LADRC": eso}[law])


# linear conditions: no switching term (gamma = beta_hat0 = beta = 0), no Coulomb or Stribeck
# friction, no saturation: there the controller is exactly linear
LINEAR_GAINS = {"OFCESO": Gains(alpha=300.0, w0=1500.0, gamma=0.0, beta_hat0=0.0),
                "DOFC": Gains(alpha=700.0, beta=0.0),
                "LADRC": Gains(w0=1500.0, b0=900.0, wc=250.0)}


@pytest.mark.parametrize("law", sorted(LINEAR_GAINS))
def test_the_linear_model_steps_as_the_controllers_own_code(law):
    """u_k = Cc c_k + Dc w_k, c_(k+1) = Ac c_k + Bw w_k + Bu u_k (TuneLaw.controller's
    docstring), w = (y, x1d, dx1d, ddx1d), against SampledController driven by random samples:
    the same u and the same internal states at every sample."""
    Ts, gains = 1e-4, LINEAR_GAINS[law]
    Ac, Bw, Bu, Cc, Dc = tune_law(law).controller(gains, NOMINAL, Ts)
    ctrl = SampledController(law, gains, NOMINAL, Ts)
    rng = np.random.default_rng(27)
    scale = np.array([1e-2, 1e-2, 1.0, 100.0])         # rad, rad, rad/s, rad/s2
    c = w_prev = u_prev = None
    for k in range(40):
        w = rng.normal(size=4) * scale
        ref = Reference(*map(float, w[1:]))          # the controller's inputs are Python floats
        if k == 0:
            u = ctrl.start(float(w[0]), ref)
            c = states(law, ctrl)          # the start's states (p = (alpha+1)*z1: g(0) = 0)
        else:
            u = ctrl.sample(float(w[0]), ref)
            c = Ac @ c + Bw @ w_prev + Bu[:, 0] * u_prev
            got = states(law, ctrl)
            assert c == pytest.approx(got, rel=1e-9, abs=1e-9 * np.max(np.abs(got))), k
        ours = float((Cc @ c + Dc @ w)[0])
        assert ours == pytest.approx(u, rel=1e-9, abs=1e-12), k
        w_prev, u_prev = w, u
    assert np.all(np.abs(c) > 0.0)         # every state moved: every column of the model read
    assert Ac.shape == (len(c), len(c)) and Bw.shape == (len(c), 4) and Bu.shape == (len(c), 1)
    assert Cc.shape == (1, len(c)) and Dc.shape == (1, 4)


# ---- OFCESO --------------------------------------------------------------------------------------
def test_ofceso_gain_sets_are_the_grids_within_both_euler_limits_inclusive():
    m = motor(counts_per_rev=4096, max_chatter=1e-3)     # gamma below the paper's (the chatter bound)
    nominal = nominal_model(m)[0]
    Ts = W0TS_MAX / 10000.0             # w0 = alpha = 10000 exactly at both limits
    assert 10000.0 * Ts == W0TS_MAX == ALPHATS_MAX
    sets = list(ofceso.TUNE.gain_sets(m, nominal, Ts))
    want = [(a, w0) for a in ALPHAS for w0 in W0S if a <= 10000.0 and w0 <= 10000.0]
    assert [(g.alpha, g.w0) for g in sets] == want
    gamma = ofceso.gamma_for(m, nominal)
    assert gamma < GAINS["gamma"] and all(g.gamma == gamma and g.beta_hat0 == 0.0 for g in sets)
    # just past the limits the 10000s drop out, alpha's and w0's each
    above = [(g.alpha, g.w0) for g in ofceso.TUNE.gain_sets(m, nominal, up(Ts))]
    assert above == [(a, w0) for a, w0 in want if a < 10000.0 and w0 < 10000.0]


def test_gamma_keeps_the_switching_step_under_a_tenth_of_max_chatter():
    """rules.py: beta_hat grows by gamma*|mu| per second, |mu| about q/4 under quantization, and
    the switching step 2*(m/kf)*beta_hat after the run must stay below max_chatter/10."""
    paper = GAINS["gamma"]
    m = motor(counts_per_rev=4096, max_chatter=1e-3)
    nominal = nominal_model(m)[0]
    gamma = ofceso.gamma_for(m, nominal)
    step = 2.0 * (nominal.m / nominal.kf) * gamma * (m.quantum / 4.0) * horizon(m)
    assert gamma < paper and step == pytest.approx(0.1 * m.max_chatter, rel=1e-12)
    assert ofceso.gamma_for(motor(counts_per_rev=4096, max_chatter=0.1), nominal) == paper   # bound above it
    assert ofceso.gamma_for(motor(counts_per_rev=0, max_chatter=1e-3), nominal) == paper     # no counts
    assert ofceso.gamma_for(motor(counts_per_rev=4096, max_chatter=None), nominal) == paper  # no bound


def candidate(alpha, steady):
    return SimpleNamespace(gains=Gains(alpha=alpha, w0=1000.0), steady_error=steady)


def test_the_floors_beta_hat0_is_three_times_alpha_times_the_steady_error_to_two_digits():
    assert ofceso.BETA_HAT0_FLOOR == 3.0
    assert ofceso.floor_beta_hat0(candidate(300.0, 1.234e-5)) == 0.011        # 0.011106
    assert ofceso.floor_beta_hat0(candidate(1000.0, 2.5e-4)) == 0.75
    assert ofceso.TUNE.floor_beta_hat0(candidate(100.0, 1.0)) == 300.0
    for steady in (math.inf, math.nan, 0.0):
        assert ofceso.floor_beta_hat0(candidate(300.0, steady)) == 0.0


def test_ofceso_variants_are_the_floor_then_the_larger_shares():
    """beta_hat0 (rad/s2): the floor's, then 1 %, 5 %, 12 % of |f|/m + max|x1d''|, to three
    decimals, only those above the floor, each with the candidate's other gains."""
    m = motor(load_torque=-0.004, disturbance=0.001, amplitude=0.5, frequency=2.0)
    nominal = dataclasses.replace(nominal_model(m)[0], l1=0.0007)     # with Coulomb friction
    scale = abs(-0.004 + 0.001 + 0.0007) / nominal.m + 0.5 * (2.0 * math.pi * 2.0) ** 2
    gains = Gains(alpha=300.0, w0=1000.0, gamma=17.0)
    c = SimpleNamespace(gains=gains, steady_error=2e-5)            # floor 3*300*2e-5 = 0.018
    got = ofceso.TUNE.variants(m, nominal, c)
    shares = [round(s * scale, 3) for s in (0.01, 0.05, 0.12)]
    assert [g.beta_hat0 for g in got] == [0.018] + shares
    assert all(dataclasses.replace(g, beta_hat0=0.0) == dataclasses.replace(gains, beta_hat0=0.0) for g in got)
    # a floor above the first two shares keeps only the third
    high = SimpleNamespace(gains=gains, steady_error=shares[1] / 900.0 * 1.01)
    floor = ofceso.floor_beta_hat0(high)
    assert shares[1] < floor < shares[2]
    assert [g.beta_hat0 for g in ofceso.TUNE.variants(m, nominal, high)] == [floor, shares[2]]
    # a share equal to the floor is not tried twice: max|x1d''| = 100 rad/s2, no load, floor 1
    even = motor(load_torque=0.0, disturbance=0.0, amplitude=100.0 / (2.0 * math.pi) ** 2, frequency=1.0)
    equal = SimpleNamespace(gains=gains, steady_error=1.0 / 900.0)
    assert ofceso.floor_beta_hat0(equal) == 1.0
    assert [g.beta_hat0 for g in ofceso.TUNE.variants(even, nominal_model(even)[0], equal)] == [1.0, 5.0, 12.0]
    # the paper's reference: its peak acceleration over the verification run's horizon
    paper = motor(shape="paper", load_torque=0.0, disturbance=0.0)
    acc = reference_peaks(paper, horizon(paper))[1]
    assert acc > 0.0
    got = ofceso.TUNE.variants(paper, nominal_model(paper)[0], SimpleNamespace(gains=gains, steady_error=0.0))
    assert [g.beta_hat0 for g in got] == [0.0] + [round(s * acc, 3) for s in (0.01, 0.05, 0.12)]


def test_ofceso_at_its_euler_limit_from_either_gain():
    t = ofceso.TUNE
    edge = 0.99 * W0TS_MAX               # Ts = 1 s: w0*Ts and alpha*Ts are the gains themselves
    assert t.at_euler_limit(Gains(alpha=1e-3, w0=edge), 1.0)
    assert t.at_euler_limit(Gains(alpha=edge, w0=1e-3), 1.0)
    assert not t.at_euler_limit(Gains(alpha=down(edge), w0=down(edge)), 1.0)
    assert t.at_euler_limit(Gains(alpha=1.0, w0=2000.0), W0TS_MAX / 2000.0)
    assert not t.at_euler_limit(Gains(alpha=1000.0, w0=1000.0), 1e-4)      # products 0.1: well inside
    assert t.euler_gains(Gains(alpha=300.0, w0=2500.0)) == "alpha 300, w0 2500 rad/s, w0*Ts <= 0.5"
    assert t.gain_names == ("alpha", "gamma", "w0", "beta_hat0") and t.name == "OFCESO"


# ---- LADRC --------------------------------------------------------------------------------------
def test_ladrc_gain_sets_at_the_settling_and_euler_limits_inclusive():
    """b0 = kf/m; wc from WCS with wc >= 9.2/settling_time and wc*Ts <= 0.1; w0 = 3, 5, 10
    times wc with w0*Ts <= W0TS_MAX."""
    nominal = nominal_model(EXAMPLE)[0]
    Ts = 1e-4                          # wc*Ts = 0.1 at 1000; 5*1000*Ts = 10*500*Ts = 0.5
    m = motor(settling_time=ladrc.WC_SETTLING / 50.0)      # the slowest wc is exactly 50 rad/s
    assert ladrc.WC_SETTLING / m.settling_time == 50.0
    sets = list(ladrc.TUNE.gain_sets(m, nominal, Ts))
    want = [(3 * wc, wc) for wc in (50.0, 100.0, 150.0, 200.0, 300.0, 500.0, 1000.0)] + \
        [(5 * wc, wc) for wc in (50.0, 100.0, 150.0, 200.0, 300.0, 500.0, 1000.0)] + \
        [(10 * wc, wc) for wc in (50.0, 100.0, 150.0, 200.0, 300.0, 500.0)]
    assert sorted((g.w0, g.wc) for g in sets) == sorted(want)
    assert [g.wc for g in sets] == sorted(g.wc for g in sets)          # by wc, then the ratio
    assert all(g.b0 == nominal.kf / nominal.m for g in sets)
    # a settling time a hair shorter drops wc = 50; a Ts a hair longer the wc = 1000 and w0 = 10 wc = 5000
    shorter = list(ladrc.TUNE.gain_sets(motor(settling_time=down(m.settling_time)), nominal, Ts))
    assert min(g.wc for g in shorter) == 100.0
    longer = list(ladrc.TUNE.gain_sets(m, nominal, up(Ts)))
    assert max(g.wc for g in longer) == 500.0 and (5000.0, 500.0) not in [(g.w0, g.wc) for g in longer]
    assert ladrc.WC_SETTLING == pytest.approx(9.2) and (1 + 9.2) * math.exp(-9.2) == pytest.approx(1e-3, rel=0.05)


def test_ladrc_at_its_euler_limit():
    t = ladrc.TUNE
    edge = 0.99 * W0TS_MAX
    assert t.at_euler_limit(Gains(w0=edge, wc=1.0), 1.0)
    assert not t.at_euler_limit(Gains(w0=down(edge), wc=1.0), 1.0)
    assert not t.at_euler_limit(Gains(w0=1000.0, wc=100.0), 1e-4)
    assert t.euler_gains(Gains(w0=1500.0, wc=300.0)) == "w0 1500 rad/s, wc 300 rad/s, w0*Ts <= 0.5"
    assert t.gain_names == ("w0", "b0", "wc") and t.name == "LADRC"
    assert t.predicted_load(motor(load_torque=0.003, disturbance=0.002)) == pytest.approx(0.005)


# ---- DOFC --------------------------------------------------------------------------------------
def test_dofc_robust_gain_exceeds_the_load_and_coulomb_acceleration():
    """d = (|f| + l1)/m rad/s2, at least 1; refine's betas 1.1, 1.5, 2 times d to three digits;
    the screening's beta 1.1 d."""
    m = motor(load_torque=-0.004, disturbance=0.001)
    nominal = dataclasses.replace(nominal_model(m)[0], l1=0.0007)
    d = (0.003 + 0.0007) / nominal.m
    assert dofc.dofc_disturbance(m, nominal) == pytest.approx(d, rel=1e-12)
    assert dofc.dofc_betas(m, nominal) == [float(f"{s * d:.3g}") for s in (1.1, 1.5, 2.0)]
    small = dataclasses.replace(nominal, m=1.0, l1=0.0)
    assert dofc.dofc_disturbance(motor(load_torque=0.5, disturbance=0.0), small) == 1.0    # at least 1
    assert dofc.dofc_disturbance(motor(load_torque=2.0, disturbance=0.0), small) == 2.0
    assert dofc.dofc_betas(motor(load_torque=0.0, disturbance=0.0), small) == [1.1, 1.5, 2.0]
    Ts = ALPHATS_MAX / 1000.0
    sets = list(dofc.TUNE.gain_sets(m, nominal, Ts))
    assert [g.alpha for g in sets] == [a for a in ALPHAS if a <= 1000.0]
    assert all(g.beta == pytest.approx(1.1 * d, rel=1e-12) for g in sets)
    assert [g.alpha for g in dofc.TUNE.gain_sets(m, nominal, up(Ts))] == [a for a in ALPHAS if a < 1000.0]
    c = SimpleNamespace(gains=Gains(alpha=300.0, beta=9.0, w0=1234.0))
    got = dofc.TUNE.variants(m, nominal, c)
    assert [g.beta for g in got] == dofc.dofc_betas(m, nominal)
    assert all(dataclasses.replace(g, beta=9.0) == c.gains for g in got)
    assert dofc.TUNE.predicted_load(m) == 0.0


def test_dofc_at_its_euler_limit_and_its_verdict_after_the_runs():
    t = dofc.TUNE
    edge = 0.99 * ALPHATS_MAX
    assert t.at_euler_limit(Gains(alpha=edge), 1.0) and not t.at_euler_limit(Gains(alpha=down(edge)), 1.0)
    assert not t.at_euler_limit(Gains(alpha=1000.0), 1e-4)
    assert t.euler_gains(Gains(alpha=700.0)) == "alpha 700, alpha*Ts <= 0.5"
    m = motor(load_torque=0.003, disturbance=0.0)
    nominal = nominal_model(m)[0]
    assert t.infeasible_after_runs(m, nominal, []) is None
    trials = [SimpleNamespace(gains=Gains(beta=b)) for b in (400.0, 275.0, 330.0)]
    e = t.infeasible_after_runs(m, nominal, trials)
    d = dofc.dofc_disturbance(m, nominal)
    step = 2.0 * nominal.m / nominal.kf * 275.0              # V per flip at the smallest beta tried
    assert isinstance(e, Infeasible) and e.limit == "robust gain" and e.candidate is None
    assert e.message == (f"DOFC has no observer: the load and the Coulomb friction (|f| + l1)/m = {d:.4g} "
                         f"rad/s2 are held only by beta*sgn(mu) with beta > that, and each flip of sgn(mu) "
                         f"moves u by 2*(m/kf)*beta = {step:.3g} V at beta = 275 rad/s2, while z1 on the "
                         "sliding surface decays only as the filter's e^-t; use --law ofceso or --law ladrc "
                         "(their observers estimate the load), a smaller load, or relax max_error / max_chatter")


# ---- the base: what a law that overrides nothing answers ---------------------------------------
def test_the_base_tune_law_and_the_lookup():
    class Bare(TuneLaw):
        law = LAWS[0]
    bare = Bare()
    assert bare.name == LAWS[0].name and bare.gain_names == LAWS[0].gain_names
    with pytest.raises(NotImplementedError):
        list(bare.gain_sets(EXAMPLE, None, 1e-4))
    with pytest.raises(NotImplementedError):
        bare.controller(Gains(), None, 1e-4)
    assert bare.predicted_load(motor(load_torque=-0.002, disturbance=0.0005)) == pytest.approx(-0.0015)
    c = SimpleNamespace(gains=Gains(alpha=7.0))
    assert bare.variants(EXAMPLE, None, c) == [c.gains]
    assert bare.at_euler_limit(Gains(), 1e9) is False and bare.euler_gains(Gains()) == ""
    assert bare.infeasible_after_runs(EXAMPLE, None, [object()]) is None and bare.warnings(EXAMPLE, Gains()) == []
    for law in LAWS:
        assert tune_law(law) is tune_law(law.name.lower()) is tune_law(law.name.upper())
        assert tune_law(law).law is law
    with pytest.raises(ValueError):
        tune_law("nope")
    e = Infeasible("voltage", "raise it", candidate="c")
    assert (e.limit, e.message, e.candidate, str(e)) == ("voltage", "raise it", "c", "voltage: raise it")
    assert Infeasible("x", "y").candidate is None
