"""esoservo: FMI co-simulation of servo control (Deng et al., CCC 2015, and beyond).

One import name. The models are the checkout's top-level folders, mapped in by pyproject.toml:
esoservo.plant_fmu (the DC motor), esoservo.controller_fmu (the sampled controllers),
esoservo.trajectory_fmu (the references) and esoservo.scenarios (the shipped scenarios and
studies). Below esoservo/: the generic master (cosim), the FMU side of FMI (fmi_layer), the
builds, tune, the studies and the command line (`esoservo --help`).
"""
