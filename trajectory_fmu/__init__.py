"""The Trajectory FMU's model: the paper's reference with analytic derivatives, a sine and a
point-to-point move (trajectory.py), its variable table and hooks (interface.py) and its C port
(c/). No FMI here: the builds wrap it."""
