"""The co-simulation of Trajectory + ESOController + DCMotor is the model:
it equals a plain Python loop over the same physics modules, step by step."""
import numpy as np
import pytest

from esoservo.cosim import load_scenario, run_scenario
from esoservo.verify.plain_loop import paper_case, run_plain_loop
from esoservo.servo.paper import TS

HORIZON = 0.6   # s: 3000 samples, through the start-up transient


def cosimulate(scenarios, case, law, **overrides):
    """The paper's scenario (from conftest's scenario_dir, beside a temporary fmus/)."""
    settings = {"simulation.stop_time": str(HORIZON), **overrides}
    return run_scenario(load_scenario(scenarios / f"case{case}_{law}.toml", settings),
                        progress=False)


def plain(case, law, delayed=False):
    return run_plain_loop(law.upper(), HORIZON, delayed=delayed, **paper_case(case))


@pytest.mark.parametrize("case,law", [(1, "pid"), (1, "dofc"), (1, "ofceso"), (2, "ofceso")])
def test_gauss_seidel_equals_the_plain_loop(scenario_dir, case, law):
    co, ref = cosimulate(scenario_dir, case, law), plain(case, law)
    assert np.array_equal(co.time, ref["time"]) or np.allclose(co.time, ref["time"], rtol=0, atol=1e-15)
    for column, name in (("theta_true", "plant.theta_true"), ("u", "controller.u"),
                         ("z1", "controller.z1"), ("x1d", "reference.x1d")):
        difference = np.max(np.abs(co[name] - ref[column]))
        assert difference <= 1e-12, (name, difference)
    assert np.max(np.abs(ref["z1"])) > 1e-4     # the comparison is not between zeros


def test_jacobi_is_the_loop_with_one_sample_of_delay(scenario_dir):
    co = cosimulate(scenario_dir, 1, "ofceso", **{"simulation.algorithm": "jacobi"})
    delayed, undelayed = plain(1, "ofceso", delayed=True), plain(1, "ofceso")
    assert np.max(np.abs(co["plant.theta_true"] - delayed["theta_true"])) <= 1e-12
    assert np.max(np.abs(co["controller.u"] - delayed["u"])) <= 1e-12
    # and the delay is visible: Jacobi is not Gauss-Seidel
    assert np.max(np.abs(co["plant.theta_true"] - undelayed["theta_true"])) > 1e-8


def test_grid_ends_exactly_on_the_stop_time(scenario_dir):
    co = cosimulate(scenario_dir, 2, "pid")
    assert co.time[-1] == HORIZON
    assert len(co.time) == round(HORIZON / TS) + 1


def test_the_mixed_fmi3_scenario_gives_the_fmi2_loop_bit_for_bit(scenario_dir):
    settings = {"simulation.stop_time": "0.3"}
    mixed = run_scenario(load_scenario(scenario_dir / "case1_ofceso_fmi3.toml", settings), progress=False)
    fmi2 = run_scenario(load_scenario(scenario_dir / "case1_ofceso.toml", settings), progress=False)
    assert {i["fmi_version"] for i in mixed.metadata["instances"].values()} == {"2.0", "3.0"}
    for name in fmi2.names:
        assert np.array_equal(mixed[name], fmi2[name]), name
