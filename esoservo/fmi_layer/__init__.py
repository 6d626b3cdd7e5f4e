"""The FMU side of FMI for the Python builds: the FMI rules written once (rules.py, their C tables
ctables.py), the variable table type, the saved-state layout and the pythonfmu / pythonfmu3
slaves that run a model's interface hooks. Carried inside every Python-built FMU."""
