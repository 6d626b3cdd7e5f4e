"""cosim: a small fixed-step co-simulation master for FMI 2.0 / 3.0 Co-Simulation FMUs on fmpy.

    system = System()
    system.add("plant", "DCMotor.fmu", parameters={"J": 2e-3})
    system.connect("controller.u", "plant.u")
    result = simulate(system, stop_time=1.0, step_size=1e-3, record=["plant.theta"])

The names below are imported when first used (PEP 562), so that importing one module of
the package (e.g. esoservo.cosim.values to check a value) does not load fmpy and the master.
"""

from .version import VERSION as __version__

from .errors import (ConfigurationError, CosimError, DivergedError, Interrupted, OutputError,
                     ScenarioError, TimeLimitExceeded)

_LAZY = {"Instance": "instance", "TickGrid": "grid", "simulate": "master", "Result": "result",
         "read_csv": "result", "SignalTable": "signals", "read_signal_csv": "signals",
         "System": "system", "Scenario": "scenario", "load_scenario": "scenario",
         "run_scenario": "scenario"}

__all__ = ["System", "simulate", "Result", "read_csv", "load_scenario", "run_scenario",
           "Scenario", "CosimError", "ConfigurationError", "ScenarioError", "Instance",
           "TickGrid", "Interrupted", "OutputError", "TimeLimitExceeded", "DivergedError",
           "SignalTable", "read_signal_csv"]


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
