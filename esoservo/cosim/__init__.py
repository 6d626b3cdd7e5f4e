"""cosim: a small fixed-step co-simulation master for FMI 2.0 / 3.0 Co-Simulation FMUs on fmpy.

    system = System()
    system.add("plant", "DCMotor.fmu", parameters={"J": 2e-3})
    system.connect("controller.u", "plant.u")
    result = simulate(system, stop_time=1.0, step_size=1e-3, record=["plant.theta"])
"""

from .version import VERSION as __version__

from .errors import ConfigurationError, CosimError, Interrupted, OutputError, ScenarioError, TimeLimitExceeded
from .errors import DivergedError
from .fmu import Instance
from .grid import TickGrid
from .master import simulate
from .result import Result, read_csv
from .signals import SignalTable, read_signal_csv
from .system import System

from .scenario import Scenario, load_scenario, run_scenario

__all__ = ["System", "simulate", "Result", "read_csv", "load_scenario", "run_scenario",
           "Scenario", "CosimError", "ConfigurationError", "ScenarioError", "Instance",
           "TickGrid", "Interrupted", "OutputError", "TimeLimitExceeded", "DivergedError",
           "SignalTable", "read_signal_csv"]
