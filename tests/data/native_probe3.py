"""A plain pythonfmu3 model (not ours) for tests/test_fmi3_calling_sequences.py: any pythonfmu3 FMU can be wrapped."""
from pythonfmu3 import Fmi3Causality, Fmi3Slave, Fmi3Variability, Float64
from pythonfmu3.fmi3slave import Fmi3StepResult


class NativeProbe3(Fmi3Slave):
    """y = k * u; a step raises when k < 0 (an exception reaching pythonfmu3: Fatal)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.k = 2.0
        self.u = 1.0
        self.y = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("k", causality=Fmi3Causality.parameter,
                                       variability=Fmi3Variability.tunable, start=2.0))
        self.register_variable(Float64("u", causality=Fmi3Causality.input, start=1.0))
        self.register_variable(Float64("y", causality=Fmi3Causality.output))

    def do_step(self, current_time, step_size):
        if self.k < 0:
            raise RuntimeError("k < 0")
        self.y = self.k * self.u
        self.time = current_time + step_size
        return Fmi3StepResult()
