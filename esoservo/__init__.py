"""esoservo: FMI co-simulation of servo control (Deng et al., CCC 2015, and beyond).

One import name. The models are the checkout's top-level folders, mapped in by pyproject.toml:
esoservo.plant_fmu (the DC motor), esoservo.controller_fmu (the sampled controllers),
esoservo.trajectory_fmu (the references) and esoservo.scenarios (the shipped scenarios and
studies). Below esoservo/, in rooms by job: base (paths, the compiler driver, atomic files),
servo (what plant and controller share), fmi_layer and native (the FMU side of FMI), the
builds, cosim (the generic master), runs (running our scenarios: workspace, metrics, figures),
study (parameter studies), tune (from a motor file to a tuned controller), verify (cross-check,
plain loop); registry.py lists our models, cli.py is the command line (`esoservo --help`).
"""
