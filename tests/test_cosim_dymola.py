"""The cosim master on FMUs we did not write: Dymola's DC motor split into three FMUs.

Found at <repo>/../shared/vendor-fmus or in $ESOSERVO_VENDOR_FMUS (never copied into
the repo). Wiring as in their SystemStructure.ssd:
stimuli.U -> emachine.U, emachine.M -> mass.M_A, mass.wA -> emachine.w,
mass.phiA -> emachine.phi, stimuli.M_load -> mass.M_B.

Steady state by hand (L drops out): U = R*I + k*w and J*w' = k*I + s*M_load - d*w = 0,
so w = (k*U/R + s*M_load) / (d + k^2/R), I = (U - k*w)/R, where s is the sign with
which M_load enters the rotor. In edrive_mass a positive M_B drives the rotor (s = +1:
checked below against the model, which settles at 0.17/0.0011 = 154.5 rad/s rather
than 0.07/0.0011 = 63.6 rad/s), so the SSD wiring makes the "load" push; a
connection factor of -1 makes it a real load. Mechanical time constant with back EMF:
tau = J/(d + k^2/R) = 0.002/0.0011 = 1.82 s; 25 s is about 14 tau.
"""

import math
import os
import pathlib

import numpy as np
import pytest

from esoservo.cosim import System, simulate

REPO = pathlib.Path(__file__).resolve().parent.parent
U, M_LOAD = 12.0, 0.05     # stimuli: 12 V step at t = 0, constant 0.05 N.m (modelDescription)
R, L, K = 1.0, 1e-3, 0.01  # emachine defaults
J, D = 0.002, 0.001        # edrive_mass defaults


def dymola_dir():
    candidates = []
    if os.environ.get("ESOSERVO_VENDOR_FMUS"):
        base = pathlib.Path(os.environ["ESOSERVO_VENDOR_FMUS"])
        candidates += [base / "dymola-dcmotor", base]
    candidates.append(REPO.parent / "shared" / "vendor-fmus" / "dymola-dcmotor")
    for c in candidates:
        if (c / "emachine_model.fmu").is_file():
            return c
    return None


@pytest.fixture(scope="module")
def dymola():
    d = dymola_dir()
    if d is None:
        pytest.skip("Dymola DC motor FMUs not found: set ESOSERVO_VENDOR_FMUS or provide "
                    "<repo>/../shared/vendor-fmus/dymola-dcmotor")
    return d


def motor(d, load_factor=1.0, emachine=None, mass=None):
    s = System()
    s.add("stimuli", d / "stimuli_model.fmu")
    s.add("emachine", d / "emachine_model.fmu", parameters=emachine or {})
    s.add("mass", d / "edrive_mass.fmu", parameters=mass or {})
    s.connect("stimuli.U", "emachine.U")
    s.connect("emachine.M", "mass.M_A")
    s.connect("mass.wA", "emachine.w")
    s.connect("mass.phiA", "emachine.phi")
    s.connect("stimuli.M_load", "mass.M_B", factor=load_factor)
    return s


def steady(r, k, load_sign, u=U, d=D):
    w = (k * u / r + load_sign * M_LOAD) / (d + k * k / r)
    return w, (u - k * w) / r


RECORD = ["mass.wA", "emachine.I", "emachine.M", "stimuli.U", "stimuli.M_load"]


@pytest.mark.parametrize("load_factor, algorithm", [(1.0, "gauss-seidel"), (-1.0, "jacobi")])
def test_dc_motor_settles_at_hand_computed_speed_and_current(dymola, load_factor, algorithm):
    r = simulate(motor(dymola, load_factor), 25.0, 1e-3, record=RECORD,
                 output_interval=0.01, algorithm=algorithm, progress=False)
    assert r.completed and r.time[-1] == 25.0
    assert r["stimuli.U"][-1] == U and r["stimuli.M_load"][-1] == M_LOAD
    w, i = steady(R, K, load_factor)
    assert r["mass.wA"][-1] == pytest.approx(w, rel=1e-4)
    assert r["emachine.I"][-1] == pytest.approx(i, rel=1e-4)
    assert r["emachine.M"][-1] == pytest.approx(K * i, rel=1e-4)
    # first-order rise with tau = J/(d + k^2/R) (the 1 ms electrical lag shifts it slightly)
    tau = J / (D + K * K / R)
    j = int(round(tau / 0.01))
    assert r["mass.wA"][j] / w == pytest.approx(1 - math.exp(-r.time[j] / tau), abs=0.01)
    meta = r.metadata["instances"]["emachine"]
    assert meta["fmi_version"] == "2.0" and meta["guid"].startswith("{")


def test_dc_motor_parameters_reach_the_fmus(dymola):
    r = simulate(motor(dymola, -1.0, emachine={"resistor.R": 2.0, "emf.k": 0.02},
                       mass={"damper.d": 0.002}),
                 15.0, 1e-3, record=RECORD, output_interval=0.1, progress=False)
    w, i = steady(2.0, 0.02, -1.0, d=0.002)
    assert r["mass.wA"][-1] == pytest.approx(w, rel=1e-4)
    assert r["emachine.I"][-1] == pytest.approx(i, rel=1e-4)
    assert r.metadata["instances"]["emachine"]["parameters"] == {"resistor.R": 2.0, "emf.k": 0.02}


def test_dc_motor_long_run_keeps_its_steady_state(dymola):
    """20,000 macro steps of the three Dymola FMUs at 0.2 ms: the grid ends on 4 s and the
    speed rises as the first-order response to the hand-computed steady state, with
    tau = J/(d + k^2/R), all along (speed is measured by benchmarks/, not here)."""
    r = simulate(motor(dymola), 4.0, 2e-4, record=["mass.wA", "emachine.I"],
                 output_interval=1e-3, progress=False)
    assert r.metadata["n_steps"] == 20_000 and r.time[-1] == 4.0
    w, _ = steady(R, K, 1.0)
    tau = J / (D + K * K / R)
    rise = 1.0 - np.exp(-r.time / tau)
    assert np.max(np.abs(r["mass.wA"] / w - rise)) < 0.01
    assert r["mass.wA"][-1] / w > 0.85
