"""The DCMotor FMU's model: the DC motor with nonlinear friction (eqs. 1-4 of the paper), RK4,
sensor noise and encoder (motor.py), its variable table and hooks (interface.py) and its C port
for the Python-free builds (c/). No FMI here: the builds wrap it."""
