"""The numbers of Deng et al., CCC 2015, written once (SI units, radians).

The FMUs' variable tables, the physics' defaults, the scenario files (through
the FMUs' defaults) and the tests take them from here.
"""
TS = 2e-4   # s, the controller's sample time; also every FMU's default step

# the plant: inertia kg.m2, torque per volt kf = kt/R N.m/V, viscous friction N.m.s/rad,
# Coulomb level N.m and shape s/rad, Stribeck level N.m and shapes s/rad
PLANT = {"m": 0.02, "kf": 5.0, "B": 10.0, "l1": 0.1, "l2": 700.0, "l3": 0.06,
         "l4": 15.0, "l5": 1.5}

# the fixed robust gain beta (rad/s2) of the comparison controller (28), per case
BETA_BY_CASE = {1: 55.0, 2: 105.0}

# alpha 1, gamma 1/s, w0 rad/s, beta_hat0 and beta rad/s2, kp V/rad, ki V/(rad.s),
# kd V.s/rad, Tf s (the baseline's derivative filter: not in the paper, off)
GAINS = {"alpha": 100.0, "gamma": 200.0, "w0": 1000.0, "beta_hat0": 0.0,
         "beta": BETA_BY_CASE[1], "kp": 100.0, "ki": 500.0, "kd": 0.1, "Tf": 0.0}

# the disturbance f(t) = f_const + f_amp*sin(f_omega*t + f_phase) of each case (N.m, rad/s)
DISTURBANCE = {1: {"f_const": 1.0}, 2: {"f_amp": 1.0, "f_omega": 1.0}}

# the horizons of the paper's figures, s
HORIZON = {1: 50.0, 2: 100.0}
