import math
import numpy as np
from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real, Integer


class NativeProbeGain(Fmi2Slave):
    author = "esoservo tests"
    description = "y = k*u, plus math/numpy so extension modules load"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 2.0
        self.u = 0.0
        self.y = 0.0
        self.mode = 0   # 0 ok, 1 do_step returns False, 2 do_step raises
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Integer("mode", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if self.mode == 1 and current_time > 0.25:
            return False
        if self.mode == 2 and current_time > 0.25:
            raise RuntimeError("probe failure requested")
        self.y = float(np.multiply(self.k, self.u)) * math.cos(0.0)
        return True
