"""The FMI 2.0 Co-Simulation slave of Trajectory: the table-driven state machine of
fmu_support.slave over trajectory_fmu.interface. Built by `esoservo build`."""
from fmu_support.slave import TableSlave
from trajectory_fmu import interface


class Trajectory(TableSlave):
    INTERFACE = interface
    description = interface.DESCRIPTION
