"""tune's screening and refinement machinery: the batched linear runs against python-control's
own simulation, the rule that sends the refinement's runs to a local Dask cluster, and the same
trials from the cluster as from this process."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import control as ct
import numpy as np
import pytest

from esoservo.controller_fmu.laws import Gains
from esoservo.servo.model import MotorParameters
from esoservo.trajectory_fmu.trajectory import TrajectorySettings
from esoservo.tune import linear, refine
from esoservo.tune.motorfile import read_motor_file
from esoservo.tune.nominal import nominal_model

EXAMPLE = Path(__file__).parent / "data" / "motor_example.toml"
TS = 2e-4


@pytest.mark.parametrize("law,gains_list", [
    ("OFCESO", [Gains(alpha=100, w0=1000), Gains(alpha=2000, w0=2000), Gains(alpha=30, w0=300)]),
    ("DOFC", [Gains(alpha=100), Gains(alpha=1000)]),
    ("PID", [Gains(), Gains(kp=30.0, ki=900.0, kd=0.3, Tf=0.003)]),
])
def test_the_batched_linear_runs_are_python_controls_forced_response(law, gains_list):
    """simulate_many steps many closed loops together; python-control's forced_response
    (scipy's dlsim) runs each alone: the same outputs to rounding."""
    nominal = MotorParameters()
    r = linear.reference_samples(TrajectorySettings("paper"), TS, 3.0)
    t, y = linear.simulate_many(law, gains_list, nominal, TS, r, 3.0, load=1.0, batch=2, block=1000)
    inputs = np.vstack([r, np.full((1, r.shape[1]), 1.0), np.zeros((1, r.shape[1]))])
    for gains, ours in zip(gains_list, y):
        theirs = np.asarray(ct.forced_response(linear.closed_loop(law, gains, nominal, TS), t,
                                               inputs).outputs)
        for a, b in zip(ours, theirs):
            assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b)) + 1e-12
        assert np.max(np.abs(theirs[2])) > 1e-7        # an error worth comparing


def test_the_cluster_rule(monkeypatch):
    """The runs left go to the cluster only when start-up + rounds of free workers beat one
    after another: never for native runs of 0.1 s, from a few runs for Python runs of 5 s on
    2 free cores, never without a free core, never with --workers 0 or 1."""
    start = refine.CLUSTER_START_S
    assert not refine.use_cluster(20, 0.1, 2, free_cores=2.0)
    # Python builds: n runs of 5 s; 2 at a time: start + ceil(n/2)*5 < 5n
    n = next(n for n in range(2, 1000) if start + math.ceil(n / 2) * 5.0 < 5.0 * n)
    assert refine.use_cluster(n, 5.0, 2, free_cores=2.0)
    assert not refine.use_cluster(n - 1, 5.0, 2, free_cores=2.0)
    assert not refine.use_cluster(100, 5.0, 2, free_cores=1.5)    # the cores busy
    assert not refine.use_cluster(100, 5.0, 0, free_cores=2.0)
    assert not refine.use_cluster(100, 5.0, 1, free_cores=2.0)
    assert not refine.use_cluster(1, 1000.0, 2, free_cores=2.0)
    # free cores from the load average (this process counts in it)
    monkeypatch.setattr(refine.os, "cpu_count", lambda: 2)
    monkeypatch.setattr(refine.os, "getloadavg", lambda: (1.0, 1.0, 1.0))
    assert refine.use_cluster(100, 5.0, None)
    monkeypatch.setattr(refine.os, "getloadavg", lambda: (10.0, 10.0, 10.0))
    assert not refine.use_cluster(100, 5.0, None)


@pytest.mark.slow
def test_the_refinement_on_the_cluster_gives_the_trials_of_this_process(fmus, monkeypatch):
    """DOFC on the example motor (15 runs, none meets 2 mrad): the cluster's trials (forced by
    a free machine and no start-up cost) are this process's, bit for bit."""
    motor = read_motor_file(EXAMPLE)
    nominal, _ = nominal_model(motor)
    here = refine.search("DOFC", motor, nominal, fmus["DCMotor"].parent, workers=0)
    monkeypatch.setattr(refine, "CLUSTER_START_S", 0.0)
    monkeypatch.setattr(refine.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    monkeypatch.setattr(refine.os, "cpu_count", lambda: 2)
    there = refine.search("DOFC", motor, nominal, fmus["DCMotor"].parent, workers=2)
    assert not here.cluster and there.cluster
    assert here.chosen is None and there.chosen is None and len(here.trials) == 15
    assert [(t.gains, dataclasses.asdict(t.metrics)) for t in there.trials] == \
        [(t.gains, dataclasses.asdict(t.metrics)) for t in here.trials]
