"""esoservo: FMI co-simulation of servo control (Deng et al., CCC 2015, and beyond).

One import name. The models are the checkout's top-level folders, mapped in by pyproject.toml:
esoservo.plant_fmu (the DC motor), esoservo.controller_fmu (the sampled controllers),
esoservo.trajectory_fmu (the references) and esoservo.scenarios (the shipped scenarios and
studies). Below esoservo/, in rooms by job: base (paths, the compiler driver, atomic files),
servo (what plant and controller share), fmi_layer and native (the FMU side of FMI), the
builds, cosim (the generic master), runs (running our scenarios: workspace, metrics, figures),
study (parameter studies), tune (from a motor file to a tuned controller), report (the
interactive HTML report of an output folder), api (the Python API), verify (cross-check,
plain loop); registry.py lists our models, cli.py is the command line (`esoservo --help`).

The Python API (esoservo.api; README "Python API"):

    import esoservo
    result = esoservo.run("case1_ofceso", set={"simulation.stop_time": 2.0})
    result.time, result["controller.z1"], result.units["controller.z1"], result.metrics

`esoservo.run` and `esoservo.api` are imported at first use (PEP 562): `import esoservo`
loads neither numpy nor fmpy. The API's tune and study are `esoservo.api.tune` and
`esoservo.api.study` (esoservo.tune and esoservo.study are the rooms that do the work).
"""

# the names imported at first use: name -> (module, attribute or None for the module itself)
_LAZY = {"api": ("esoservo.api", None), "run": ("esoservo.api", "run")}


def __getattr__(name):
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib
    module, attribute = _LAZY[name]
    value = importlib.import_module(module)
    return value if attribute is None else getattr(value, attribute)


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
