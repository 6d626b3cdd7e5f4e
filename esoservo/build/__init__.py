"""Building our FMUs: the Python builds (python_fmi2 over pythonfmu, python_fmi3 over
pythonfmu3, each wrapped in the one C FMI layer by wrapper), the Python-free native builds
(native), and the C tables generated from the Python ones (ctables). Imports nothing of the
master (esoservo.cosim); nothing of it is carried inside an FMU."""
