"""The half of our table-driven FMU state machine that knows nothing of the FMI version.

`TableLogic` is mixed into `fmu_support.slave.TableSlave` (FMI 2.0, pythonfmu) and
`fmu_support.slave3.TableSlave3` (FMI 3.0, pythonfmu3); it imports neither, so an
FMU of one version needs nothing of the other's package. A model names its
interface module, which holds the variable table and four functions that know
nothing of FMI: `check(values) -> [problem]`, `create(values) -> model`,
`advance(model, values, t, dt) -> problem or None`, `outputs(model) -> {name: value}`;
`values` is any object with one attribute per variable (here: the slave).

Why everything here is guarded: after a Python exception inside an FMU call,
pythonfmu and pythonfmu3 free the Python instance and the host's next call can
crash the host. So no call from the host may raise. Problems are logged with
status Error through `_log_error`, which each version maps to its own status enum.

What each version supplies: `_log_error(message)`, the variable registration,
the FMI-specific getters/setters and doStep (mapping `_step`'s outcome to its
status), and the names `_GET_STATE` / `_SET_STATE` of its FMU-state calls.
"""
from __future__ import annotations

import copy
import math
import operator
import pickle
import traceback

CAST = {"Real": float, "Integer": int, "Boolean": bool}

# the outcome of a step, which each version maps to its status: DISCARD when this
# step cannot be taken, ERROR when the instance can no longer step (self.problem)
OK, DISCARD, ERROR = "ok", "discard", "error"


def _tuple_getter(names):
    """obj -> tuple of its attributes `names` (attrgetter gives a bare value for one name)."""
    get = operator.attrgetter(*names)
    return get if len(names) > 1 else (lambda obj: (get(obj),))


class TableLogic:
    INTERFACE = None            # the model's interface module
    DEFAULTS: dict = {}         # start values overridden at build time
    _GET_STATE = _SET_STATE = ""   # the FMI names of get/set FMU state, for messages

    def _init_table_state(self) -> None:
        """Called by each version's __init__ after the pythonfmu(3) base's."""
        self.VARIABLES = self.INTERFACE.VARIABLES
        self.model = None
        self.problem = None     # why the instance cannot step, once something failed
        self.in_initialization = False
        self.start_time = 0.0   # s
        # the Real variables of each causality, looked up once: checked at every step
        self._reals = {c: tuple(v for v in self.VARIABLES if v.causality == c and v.type == "Real")
                       for c in ("parameter", "input", "output", "local")}
        # and their values fetched in one call
        self._read_reals = {c: _tuple_getter([v.name for v in reals])
                            for c, reals in self._reals.items() if reals}
        for var in self.VARIABLES:
            setattr(self, var.name, CAST[var.type](self.DEFAULTS.get(var.name, var.start)))

    def _log_error(self, message: str) -> None:
        raise NotImplementedError("each FMI version logs with its own status enum")

    # ---- hooks: the model's interface module does the work --------------------
    def check_parameters(self) -> list[str]:
        return self.INTERFACE.check(self)

    def create_model(self):
        return self.INTERFACE.create(self)

    def advance(self, t: float, dt: float) -> str | None:
        return self.INTERFACE.advance(self.model, self, t, dt)

    def publish(self) -> None:
        self.__dict__.update(self.INTERFACE.outputs(self.model))

    # ---- the state machine -----------------------------------------------------
    def _fail(self, message: str) -> None:
        self.problem = message
        self._log_error(message)

    def _check_finite(self, causality: str) -> str | None:
        read = self._read_reals.get(causality)
        if read is None or all(map(math.isfinite, read(self))):
            return None   # the usual case, on every step: one pass in C
        for var in self._reals[causality]:
            value = getattr(self, var.name)
            if not math.isfinite(value):
                return (f"{causality} {var.name} = {value} [{var.unit}] is not finite; "
                        f"a finite real number is accepted")
        return None

    def _build(self) -> bool:
        """(Re)build the model from parameters and inputs; False if they are unusable."""
        try:  # never let anything reach pythonfmu, the interface's own checks included
            problems = self.check_parameters()
            for causality in ("parameter", "input"):
                bad = self._check_finite(causality)
                if bad:
                    problems.append(bad)
            if problems:
                self._fail(f"{self.instance_name}: cannot initialize: " + "; ".join(problems))
                return False
            self.model = self.create_model()
            self.publish()
        except Exception as exc:
            self._fail(f"{self.instance_name}: initialization failed: {exc!r}")
            return False
        self.problem = None
        return True

    def _build_quietly(self) -> None:
        """For outputs asked for during initialization: computed from what is set now."""
        try:
            if not self.check_parameters() and not self._check_finite("parameter") \
                    and not self._check_finite("input"):
                self.model = self.create_model()
                self.publish()
        except Exception:
            pass  # reported at exitInitializationMode

    def enter_initialization_mode(self):
        self.in_initialization = True

    def exit_initialization_mode(self):
        self.in_initialization = False
        self._build()

    def _step(self, current_time, step_size) -> str:
        """The body of doStep: OK, DISCARD or ERROR."""
        try:
            if self.model is None or self.problem:
                self._log_error(f"{self.instance_name}: cannot step at t = {current_time} s: "
                                f"{self.problem or 'not initialized'}")
                return ERROR if self.problem else DISCARD
            bad = self._check_finite("input")
            if bad:
                self._log_error(f"{self.instance_name}: at t = {current_time} s: {bad}")
                return DISCARD
            problem = self.advance(current_time, step_size)
            if problem:
                self._log_error(f"{self.instance_name}: at t = {current_time} s: {problem}")
                return DISCARD
            self.publish()
            bad = self._check_finite("output")
            if bad:
                self._fail(f"{self.instance_name}: at t = {current_time + step_size} s: {bad}")
                return ERROR
            return OK
        except Exception:
            self._fail(f"{self.instance_name}: step at t = {current_time} s raised:\n"
                       + traceback.format_exc(limit=4))
            return ERROR

    def _guard(self, call, name, vrs, fallback, *args):
        try:
            return call(vrs, *args)
        except Exception as exc:
            self._log_error(f"{self.instance_name}: {name} failed for value references "
                            f"{list(vrs)}: {exc!r}")
            return fallback

    # ---- FMU state: every variable and the whole physics object ------------------
    def _state(self) -> dict:
        return {"variables": {v.name: getattr(self, v.name) for v in self.VARIABLES},
                "model": self.model, "problem": self.problem,
                "in_initialization": self.in_initialization, "start_time": self.start_time}

    def _restore(self, state: dict) -> None:
        for name, value in state["variables"].items():
            setattr(self, name, value)
        self.model = state["model"]
        self.problem = state["problem"]
        self.in_initialization = state["in_initialization"]
        self.start_time = state["start_time"]

    def _get_fmu_state(self):
        try:
            return copy.deepcopy(self._state())
        except Exception as exc:
            self._log_error(f"{self.instance_name}: {self._GET_STATE} failed: {exc!r}")
            return {}

    def _set_fmu_state(self, state):
        try:
            self._restore(copy.deepcopy(state))   # the same state may be restored again later
        except Exception as exc:
            self._fail(f"{self.instance_name}: {self._SET_STATE} got an unusable state: {exc!r}")

    # pickle, not pythonfmu's JSON: the state holds the physics object
    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return pickle.dumps(state)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes):
        return pickle.loads(state)
