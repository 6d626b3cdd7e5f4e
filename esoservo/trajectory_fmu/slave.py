"""The FMI 2.0 Co-Simulation slave of Trajectory: the table-driven state machine of
esoservo.fmu_support.slave over esoservo.trajectory_fmu.interface. Built by `esoservo build`."""
from ..fmu_support.slave import TableSlave
from . import interface


class Trajectory(TableSlave):
    INTERFACE = interface
    description = interface.DESCRIPTION
