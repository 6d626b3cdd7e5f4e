"""Verification of our models outside the master: the FMI cross-check folders of our FMUs
(crosscheck, its model list from esoservo.registry) and the plain Python loop of the physics
modules (plain_loop), the oracle the co-simulations are compared with."""
