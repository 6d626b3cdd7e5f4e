"""Building our FMUs, one builder per kind: the Python builds (python: pythonfmu for FMI 2.0,
pythonfmu3 for FMI 3.0, entry points python_fmi2 / python_fmi3; each wrapped in the one C FMI
layer by wrapper) and the Python-free native builds (native). Every build writes its
modelDescription.xml with description, takes its generated C headers from headers (the C tables
of ctables among them) and compiles with esoservo.base.cc.compile_c. Imports nothing of the
master (esoservo.cosim); nothing of it is carried inside an FMU."""
