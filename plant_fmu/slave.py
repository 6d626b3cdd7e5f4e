"""The FMI 2.0 Co-Simulation slave of DCMotor: the table-driven state machine of
fmu_support.slave over plant_fmu.interface. Built by `esoservo build`."""
from fmu_support.slave import TableSlave
from plant_fmu import interface


class DCMotor(TableSlave):
    INTERFACE = interface
    description = interface.DESCRIPTION
