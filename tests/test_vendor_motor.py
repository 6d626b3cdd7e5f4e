"""Our Trajectory + ESOController on Dymola's DC motor (emachine_model + edrive_mass):
scenarios/vendor_motor_{ofceso,pid}.toml, report docs/vendor_motor.md.

The vendor FMUs come from <repo>/../shared/vendor-fmus/dymola-dcmotor or
$ESOSERVO_VENDOR_FMUS (the folder itself or its parent); the test skips without them.
The scenarios are run on a 10 s horizon (about 6 s wall each) with our FMUs built from
the current sources. Bounds: the measured values (docs/vendor_motor.md) with a margin.
"""
import re
import tomllib

import numpy as np
import pytest

from esoservo.cosim import load_scenario, run_scenario
from esoservo.base import paths

SCENARIOS = paths.SCENARIOS
HORIZON = 10.0   # s

# measured on the 10 s horizon (docs/vendor_motor.md): OFCESO max|z1| 15.2 mrad (load step
# at t = 0), max|z1| over 5-10 s 0.163 mrad, RMS after 5 s 3.65e-5 rad; PID RMS 1.14e-4 rad
MAX_Z1 = 1.5 * 15.2e-3
MAX_Z1_AFTER_5S = 2.0 * 0.163e-3
RMS_AFTER_5S = 1.5 * 3.65e-5


def dymola_dir(vendor_fmus):
    for d in (vendor_fmus / "dymola-dcmotor", vendor_fmus):
        if (d / "emachine_model.fmu").is_file() and (d / "edrive_mass.fmu").is_file():
            return d
    pytest.skip(f"no emachine_model.fmu / edrive_mass.fmu in {vendor_fmus} or its dymola-dcmotor/")


def localized(law, fmus, dymola, tmp_path):
    """The scenario with its FMU paths pointed at the session-built FMUs and the vendor folder."""
    text = (SCENARIOS / f"vendor_motor_{law}.toml").read_text()

    def fmu_path(match):
        name = match.group(2).rsplit("/", 1)[-1]
        path = fmus[name[:-4]] if name[:-4] in fmus else dymola / name
        assert path.is_file(), path
        return f'{match.group(1)}"{path.as_posix()}"'

    text, n = re.subn(r'^(fmu\s*=\s*)"([^"]+)"', fmu_path, text, flags=re.MULTILINE)
    assert n == 4
    path = tmp_path / f"vendor_motor_{law}.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def runs(fmus, vendor_fmus, tmp_path_factory):
    dymola = dymola_dir(vendor_fmus)
    tmp = tmp_path_factory.mktemp("vendor_motor")
    out = {}
    for law in ("ofceso", "pid"):
        scenario = load_scenario(localized(law, fmus, dymola, tmp),
                                 {"simulation.stop_time": str(HORIZON)})
        out[law] = run_scenario(scenario, progress=False)
    return out


def errors(r):
    t, z1 = r.time, r["controller.z1"]
    after = t > 5.0
    return abs(z1).max(), abs(z1[after]).max(), float(np.sqrt(np.mean(z1[after] ** 2)))


def test_ofceso_tracks_within_the_measured_bounds(runs):
    r = runs["ofceso"]
    assert r.completed and r.time[-1] == HORIZON
    max_all, max_after, rms = errors(r)
    assert max_all <= MAX_Z1, max_all
    assert max_after <= MAX_Z1_AFTER_5S, max_after
    assert rms <= RMS_AFTER_5S, rms


def test_ofceso_beats_pid_on_rms_after_5s(runs):
    rms_ofceso, rms_pid = errors(runs["ofceso"])[2], errors(runs["pid"])[2]
    assert 2.0 * rms_ofceso <= rms_pid, (rms_ofceso, rms_pid)   # measured: 3.1 x


@pytest.mark.parametrize("law", ["ofceso", "pid"])
def test_voltage_stays_within_the_limits_without_saturating(runs, law):
    u = runs[law]["controller.u"]
    assert -12.0 <= u.min() and u.max() <= 12.0
    assert np.max(np.abs(u)) < 0.5 * 12.0, (u.min(), u.max())   # measured 0 .. 2.4 V


@pytest.mark.parametrize("law", ["ofceso", "pid"])
def test_the_loop_is_closed_through_the_vendor_motor(runs, law):
    r = runs[law]
    # z1 is x1d minus the vendor rotor angle, sampled with no delay (Gauss-Seidel order)
    np.testing.assert_allclose(r["controller.z1"], r["reference.x1d"] - r["mass.phiA"], atol=1e-15)
    # the 0.2 N.m load is carried by the current: I = M_load / k = 2 A once settled
    late = r.time > 5.0
    assert np.mean(r["emachine.I"][late]) == pytest.approx(0.2 / 0.1, rel=0.02)


def test_nominal_parameters_are_derived_from_the_motor_data():
    for law in ("ofceso", "pid"):
        doc = tomllib.loads((SCENARIOS / f"vendor_motor_{law}.toml").read_text())
        e = doc["instances"]["emachine"]["parameters"]
        m = doc["instances"]["mass"]["parameters"]
        c = doc["instances"]["controller"]["parameters"]
        k, R = e["emf.k"], e["resistor.R"]
        assert c["kf_nom"] == pytest.approx(k / R)
        assert c["B_nom"] == pytest.approx(k * k / R + m["damper.d"])
        assert c["m_nom"] == pytest.approx(m["inertia.J"])
        assert c["l1_nom"] == 0.0 and c["l3_nom"] == 0.0
        assert c["saturate"] is True and (c["u_min"], c["u_max"]) == (-12.0, 12.0)
        assert c["law"] == {"ofceso": 2, "pid": 0}[law]
