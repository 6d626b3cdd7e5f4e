"""The half of our table-driven FMU state machine that knows nothing of the FMI version.

`TableLogic` is mixed into `esoservo.fmi_layer.slave.TableSlave` (FMI 2.0, pythonfmu) and
`esoservo.fmi_layer.slave3.TableSlave3` (FMI 3.0, pythonfmu3); it imports neither, so an
FMU of one version needs nothing of the other's package. A model names its
interface module, which holds the variable table and functions that know nothing
of FMI: `check(values) -> [problem]`, `create(values) -> model`,
`advance(model, values, t, dt) -> problem or None`, `outputs(model) -> {name: value}`,
and optionally `internal_steps(values, dt) -> (count, parameter)`: how many internal
steps or samples a communication step dt needs, and which parameter sets their length
(checked against rules.MAX_INTERNAL_STEPS before each step, and for DEFAULT_STEP at
the end of initialization);
`values` is any object with one attribute per variable (here: the slave).

When these checks apply. Every Python build made where a C compiler exists has the one C
FMI layer (fmi_layer/c, with its backend forwarding to pythonfmu(3); build/wrapper.py,
called by esoservo.build and esoservo.build.python_fmi3) in front of pythonfmu(3), which applies rules.py to every host call (call allowed in this state,
value references, write rules, doStep's arguments, the experiment's times, NULL pointers) and
forwards only what it accepts: behind it the FMI-rule checks here never refuse anything. They
are what a build made without a compiler has (pythonfmu's library alone, Python hosts only),
so they stay, once, here. What only the model knows (check, the internal-step cap, non-finite
inputs and outputs, a saved state's fields) is checked here in every Python build.

The FMI state machine. Which call is allowed in which state, and which variable may
be written in which state, is not decided here: `esoservo.fmi_layer.rules` holds it for
every build of our FMUs (the C builds' tables are generated from it). Here the state
is tracked from the calls pythonfmu(3) forwards (setup_experiment,
enter/exit_initialization_mode, do_step, terminate; fmi2Reset/fmi3Reset make
pythonfmu(3) build a new Python object, i.e. state `instantiated`) and the rules are
applied to every call: a refused call, a refused write or an unknown value reference
logs one line with status Error and changes nothing (a set call is checked whole
before anything is written). A getter called in a state that forbids it (FMI 2:
`instantiated`) logs its refusal but still returns the values: reading changes
nothing, and pythonfmu(3)'s builder reads the start values that way.

Status convention (agreed with the C FMI layer in front, fmi_layer/c over python_backend.c,
which maps an Error logged during a call to that call's fmi2Error):
* logged with status Error exactly when the call must fail: refused call or write,
  unknown value reference, doStep with illegal arguments (non-finite time, non-finite
  or non-positive step size, a time that is not where the last step ended), parameters
  refused at exitInitializationMode, non-finite outputs or an exception in a step.
  The instance then goes to state `error` where FMI says so (doStep, exit of initialization);
* logged with status Discard when doStep must return Discard: a step the model cannot
  take (controller: h not N*Ts; more than rules.MAX_INTERNAL_STEPS internal steps or
  samples; a non-finite input); the state is unchanged and the host may retry.

What pythonfmu(3) can return from Python, and so what a build without the wrapper
reports (read in their C++, PySlaveInstance.cpp and cppfmu's fmi_functions.cpp of
github.com/NTNU-IHB/PythonFMU and github.com/StephenSmith25/PythonFMU3, pythonfmu3's
home page; the installed binaries import the same Python C API calls):
* doStep: pythonfmu takes a bool (True -> OK, False -> Discard); pythonfmu3 takes an
  Fmi3StepResult whose status it returns as is, so the FMI 3 build returns fmi3Error
  and fmi3Discard from doStep itself;
* every other call (setters, getters, setupExperiment, enter/exitInitializationMode,
  terminate) is `void` on the C++ side: it returns OK, or - after any Python exception -
  Fatal, having freed the Python instance (handle_py_exception throws cppfmu::FatalError),
  after which the host's next call can crash it. No std::exception other than FatalError
  is thrown on that path, so fmi3Error cannot be returned from them.
  So a refused set, an unknown value reference or refused parameters at
  exitInitializationMode are reported in a build without the wrapper (every FMI 3
  build) by the Error line with status OK, and the call changes nothing; where FMI puts
  the instance in state `error` (refused parameters) every later doStep returns
  fmi3Error (FMI 2 without the wrapper: fmi2Discard) with the reason. That is the limit.
Hence also: nothing here may raise into pythonfmu(3). Problems are logged through
`_log`, which each version maps to its own status enum.

What each version supplies: `FMI_VERSION`, `_log(message, level)`, the variable
registration (then `_init_access()`), the FMI-specific getter/setter names and doStep
(mapping `_step`'s outcome to its status), and `_FUNCTION` (the FMI name of each call).
"""
from __future__ import annotations

import math
import operator
import sys

from . import rules, saved_state

CAST = {"Real": float, "Integer": int, "Boolean": bool}

# the outcome of a step, which each version maps to its status: DISCARD when this
# step cannot be taken, ERROR when the call failed (the instance is in state `error`
# if the failure was the FMU's, or the call was refused and changed nothing)
OK, DISCARD, ERROR = "ok", "discard", "error"
# the levels of `_log`
LOG_ERROR, LOG_DISCARD, LOG_WARNING = "error", "discard", "warning"

INSTANTIATED, INITIALIZATION, STEP, TERMINATED, FAILED = (
    rules.INSTANTIATED, rules.INITIALIZATION, rules.STEP, rules.TERMINATED, rules.ERROR)
STATES = (INSTANTIATED, INITIALIZATION, STEP, TERMINATED, FAILED)   # those Python can be in


def _tuple_getter(names):
    """obj -> tuple of its attributes `names` (attrgetter gives a bare value for one name)."""
    get = operator.attrgetter(*names)
    return get if len(names) > 1 else (lambda obj: (get(obj),))


def _one_line(exc: BaseException) -> str:
    """An exception as one line: its repr and where it was raised (file:line)."""
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    where = f" at {tb.tb_frame.f_code.co_filename.rsplit('/', 1)[-1]}:{tb.tb_lineno}" if tb else ""
    return (f"{exc!r}{where}").replace("\n", " ")


def _ranges(numbers) -> str:
    """[0, 1, 2, 5] -> 'value references 0-2, 5' (none: 'none')."""
    if not numbers:
        return "none"
    parts, start, prev = [], numbers[0], numbers[0]
    for n in list(numbers[1:]) + [None]:
        if n is not None and n == prev + 1:
            prev = n
            continue
        parts.append(f"{start}" if start == prev else f"{start}-{prev}")
        if n is not None:
            start = prev = n
    return "value references " + ", ".join(parts)




class TableLogic:
    INTERFACE = None            # the model's interface module
    DEFAULTS: dict = {}         # start values overridden at build time
    FMI_VERSION = 0             # 2 or 3
    # the FMI name of each call, e.g. {"do_step": "fmi2DoStep", "Real": ("fmi2GetReal", "fmi2SetReal")}
    _FUNCTION: dict = {}

    def _init_table_state(self) -> None:
        """Called by each version's __init__ after the pythonfmu(3) base's."""
        self.VARIABLES = self.INTERFACE.VARIABLES
        self._by_name = {v.name: v for v in self.VARIABLES}
        self.model = None
        self.problem = None     # why the instance is in state `error`
        self.fmi_state = INSTANTIATED
        self.start_time = 0.0   # s
        self.t_end = None       # s, where the last step ended (None: not known yet)
        # the Real variables of each causality, looked up once: checked at every step
        self._reals = {c: tuple(v for v in self.VARIABLES if v.causality == c and v.type == "Real")
                       for c in ("parameter", "input", "output", "local")}
        # and their values fetched in one call
        self._read_reals = {c: _tuple_getter([v.name for v in reals])
                            for c, reals in self._reals.items() if reals}
        for var in self.VARIABLES:
            setattr(self, var.name, CAST[var.type](self.DEFAULTS.get(var.name, var.start)))

    def _init_access(self) -> None:
        """After registration: per FMI type, which value references may be read and written
        in which state (from `self.vars`, pythonfmu(3)'s {vr: variable}, and rules.may_set)."""
        self._allowed = {}      # FMI function -> the states it is allowed in (rules)
        self._names = {}        # FMI type -> {vr: attribute name}
        self._writable = {}     # FMI type -> {state: {vr: name} or None (call not allowed)}
        self._info = {}         # vr -> (name, FMI type, causality, variability)
        for vr, var in self.vars.items():
            fmi_type = self._fmi_type(var)
            self._info[vr] = (var.name, fmi_type, var.causality.name, var.variability.name)
            self._names.setdefault(fmi_type, {})[vr] = var.name
        for fmi_type in self._FUNCTION["types"]:
            setter = self._FUNCTION["types"][fmi_type][1]
            allowed = self._states_of(setter)
            table = {}
            for state in STATES:
                if state not in allowed:
                    table[state] = None
                    continue
                table[state] = {vr: name for vr, (name, t, caus, variab) in self._info.items()
                                if t == fmi_type and rules.write_rule(caus, variab, state) is None}
            self._writable[fmi_type] = table
        self._readable_states = frozenset(self._states_of(self._FUNCTION["types"][
            next(iter(self._FUNCTION["types"]))][0]))
        self._drop_repeated_resource_path()

    def _drop_repeated_resource_path(self) -> None:
        """pythonfmu(3) put the resources folder first on sys.path at each instantiation:
        a process making thousands of instances of one FMU keeps only the first entry."""
        resources = getattr(self, "resources", None)
        if not resources:
            return
        try:
            seen = False
            keep = []
            for entry in sys.path:
                if entry == resources:
                    if seen:
                        continue
                    seen = True
                keep.append(entry)
            if len(keep) != len(sys.path):
                sys.path[:] = keep
        except Exception:
            pass

    def _fmi_type(self, var) -> str:
        raise NotImplementedError

    def _log(self, message: str, level: str = LOG_ERROR) -> None:
        raise NotImplementedError("each FMI version logs with its own status enum")

    def _log_error(self, message: str) -> None:
        self._log(message, LOG_ERROR)

    def _states_of(self, function: str) -> tuple:
        states = self._allowed.get(function)
        if states is None:
            states = self._allowed[function] = tuple(rules.allowed_states(function, self.FMI_VERSION))
        return states

    def _call_allowed(self, function: str, extra: str = "") -> bool:
        """Whether `function` may be called now; if not, log the one-line refusal."""
        states = self._states_of(function)
        if self.fmi_state in states:
            return True
        why = f"; the instance failed: {self.problem}" if self.fmi_state == FAILED and self.problem else ""
        self._log_error(rules.CALL_REFUSED.format(
            instance=self.instance_name, function=function + extra, state=self.fmi_state,
            allowed=rules.describe_states(states)) + why)
        return False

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
        """The FMU cannot go on: state `error` (FMI: only getters, FMU state, reset, free)."""
        self.problem = self.problem or message
        self.fmi_state = FAILED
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

    def _work_problem(self, dt: float) -> str | None:
        """Why a step of dt [s] needs more internal steps than rules.MAX_INTERNAL_STEPS, or None."""
        internal_steps = getattr(self.INTERFACE, "internal_steps", None)
        if internal_steps is None:
            return None   # an interface without it does bounded work per step
        count, parameter = internal_steps(self, dt)
        limit = rules.MAX_INTERNAL_STEPS
        if count <= limit * (1.0 + 1e-9):   # h = MAX*Ts up to rounding is accepted; nan is not
            return None
        var = self._by_name[parameter]
        value = getattr(self, parameter)
        longest = dt * limit / count if count > 0 and math.isfinite(count) else 0.0
        return (f"communication step {dt!r} s needs {count:.6g} internal steps of "
                f"{parameter} = {value!r} {var.unit}, more than the {limit} allowed in one "
                f"call; accepted: 0 < h <= {longest:.6g} s")

    def _parameter_problems(self, inputs: bool = True) -> list[str]:
        """Everything wrong with the parameters (and the inputs), each naming the variable.
        A restored FMU state is checked without its inputs: a host may have set a non-finite
        input before saving it (the next doStep discards, as it would have)."""
        problems = list(self.check_parameters())   # each names its variable, value and unit
        for causality in ("parameter", "input") if inputs else ("parameter",):
            bad = self._check_finite(causality)
            if bad and not any(p.startswith(bad.split(" ")[1] + " ") for p in problems):
                problems.append(bad)
        internal_steps = getattr(self.INTERFACE, "internal_steps", None)
        dt = getattr(self.INTERFACE, "DEFAULT_STEP", None)
        if not problems and internal_steps and dt:
            # Ts / h_internal so short that a default step would be unbounded work
            count, parameter = internal_steps(self, dt)
            if not count <= rules.MAX_INTERNAL_STEPS:
                var = self._by_name[parameter]
                value = getattr(self, parameter)
                shortest = value * count / rules.MAX_INTERNAL_STEPS if math.isfinite(count) else math.inf
                problems.append(
                    f"{parameter} = {value!r} {var.unit} makes the default step of {dt!r} s "
                    f"need {count:.6g} internal steps, more than the {rules.MAX_INTERNAL_STEPS} "
                    f"allowed in one call; accepted: {parameter} >= {shortest:.6g} {var.unit}")
        return problems

    def _build(self) -> bool:
        """(Re)build the model from parameters and inputs; False if they are unusable."""
        try:  # never let anything reach pythonfmu, the interface's own checks included
            problems = self._parameter_problems()
            if problems:
                for problem in problems:   # one line per problem
                    self._log_error(f"{self.instance_name}: cannot initialize: {problem}")
                self.problem = "cannot initialize: " + "; ".join(problems)
                self.fmi_state = FAILED
                return False
            self.model = self.create_model()
            self.publish()
        except Exception as exc:
            self._fail(f"{self.instance_name}: initialization failed: {_one_line(exc)}")
            return False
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

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            if not self._call_allowed(self._FUNCTION["setup_experiment"]):
                return
            start = float(start_time)
            if not math.isfinite(start):
                self._log_error(f"{self.instance_name}: {self._FUNCTION['setup_experiment']}: "
                                f"start time {start} s is not finite; a finite time is accepted")
                return
            self.start_time = self.t_end = start
        except Exception as exc:
            self._log_error(f"{self.instance_name}: setup of the experiment failed: {_one_line(exc)}")

    def enter_initialization_mode(self):
        try:
            if self._call_allowed(self._FUNCTION["enter_initialization_mode"]):
                self.fmi_state = INITIALIZATION
        except Exception as exc:
            self._log_error(f"{self.instance_name}: enterInitializationMode failed: {_one_line(exc)}")

    def exit_initialization_mode(self):
        try:
            if self._call_allowed(self._FUNCTION["exit_initialization_mode"]):
                if self._build():
                    self.fmi_state = STEP
        except Exception as exc:
            self._fail(f"{self.instance_name}: exitInitializationMode failed: {_one_line(exc)}")

    def terminate(self):
        try:
            if self._call_allowed(self._FUNCTION["terminate"]):
                self.fmi_state = TERMINATED
        except Exception as exc:
            self._log_error(f"{self.instance_name}: terminate failed: {_one_line(exc)}")

    def _step(self, current_time, step_size) -> str:
        """The body of doStep: OK, DISCARD or ERROR."""
        try:
            function = self._FUNCTION["do_step"]
            if not self._call_allowed(function, f"(t = {current_time} s)"):
                return ERROR
            name = self.instance_name
            illegal = rules.step_problem(
                current_time, step_size, current_time if self.t_end is None else self.t_end)
            if illegal:
                self._fail(f"{name}: {function} at t = {current_time} s: {illegal}")
                return ERROR
            bad = self._check_finite("input") or self._work_problem(step_size)
            if bad:
                self._log(f"{name}: {function} at t = {current_time} s: {bad}", LOG_DISCARD)
                return DISCARD
            problem = self.advance(current_time, step_size)
            if problem:
                self._log(f"{name}: {function} at t = {current_time} s: {problem}", LOG_DISCARD)
                return DISCARD
            self.publish()
            self.t_end = current_time + step_size
            bad = self._check_finite("output")
            if bad:
                self._fail(f"{name}: at t = {current_time + step_size} s: {bad}")
                return ERROR
            return OK
        except Exception as exc:
            self._fail(f"{self.instance_name}: step at t = {current_time} s raised "
                       f"{_one_line(exc)}")
            return ERROR

    # ---- getters and setters by value reference ---------------------------------
    def _get_values(self, fmi_type: str, vrs, fallback):
        """Values of `vrs` of one FMI type. A call the state forbids logs its refusal
        (status Error) and still gives the values: reading changes nothing, and
        pythonfmu(3)'s builder reads the start values before any FMI call. An unknown
        reference logs Error and gives `fallback` for every value."""
        try:
            if self.fmi_state == INITIALIZATION:   # outputs follow what is set now
                self._build_quietly()
            function = self._FUNCTION["types"][fmi_type][0]
            if self.fmi_state not in self._readable_states:
                self._call_allowed(function)
            names = self._names.get(fmi_type, {})
            try:
                return [getattr(self, names[vr]) for vr in vrs]
            except KeyError:
                self._refuse_access(function, fmi_type, vrs, None, state_checked=True)
        except Exception as exc:
            self._log_error(f"{self.instance_name}: get of {fmi_type} values failed: {_one_line(exc)}")
        return [fallback] * len(vrs)

    def _set_values(self, fmi_type: str, vrs, values) -> bool:
        """Write `values` to `vrs` (one FMI type) if every one may be written now; else
        log each refusal (status Error) and write nothing."""
        try:
            writable = self._writable.get(fmi_type, {}).get(self.fmi_state)
            if writable is not None and len(values) == len(vrs):
                try:
                    names = [writable[vr] for vr in vrs]
                except KeyError:
                    names = None
                if names is not None:
                    cast = bool if fmi_type == "Boolean" else None
                    for name, value in zip(names, values):
                        setattr(self, name, cast(value) if cast else value)
                    return True
            self._refuse_access(self._FUNCTION["types"][fmi_type][1], fmi_type, vrs, values)
        except Exception as exc:
            self._log_error(f"{self.instance_name}: set of {fmi_type} values failed: {_one_line(exc)}")
        return False

    def _refuse_access(self, function, fmi_type, vrs, values, state_checked=False) -> None:
        """Log why a get (values None) or set call is refused: one line per problem."""
        if not state_checked and not self._call_allowed(function):
            return
        if values is not None and len(values) != len(vrs):
            self._log_error(f"{self.instance_name}: {function}: {len(vrs)} value references "
                            f"but {len(values)} values")
            return
        for vr in vrs:
            info = self._info.get(vr)
            if info is None:
                known = sorted(v for v, i in self._info.items() if i[1] == fmi_type)
                self._log_error(rules.UNKNOWN_VR.format(
                    instance=self.instance_name, function=function, vr=vr, type=fmi_type,
                    known=_ranges(known)))
                continue
            name, its_type, causality, variability = info
            if its_type != fmi_type:
                self._log_error(f"{self.instance_name}: {function}: value reference {vr} is "
                                f"{name}, a {its_type} variable, not {fmi_type}")
                continue
            if values is not None:
                rule = rules.write_rule(causality, variability, self.fmi_state)
                if rule is not None:
                    self._log_error(rules.SET_REFUSED.format(
                        instance=self.instance_name, name=name, causality=causality,
                        variability=variability, state=self.fmi_state, rule=rule))

    # ---- FMU state: the bytes of fmi_layer/saved_state.py, checked before use -------
    def _saved(self):
        return getattr(self.INTERFACE, "SAVED", ())

    def _state(self) -> bytes:
        """This instance as a saved FMU state (an immutable byte string)."""
        fields = None if self.model is None else self.INTERFACE.save(self.model)
        return saved_state.encode(self.INTERFACE.MODEL_NAME, self.VARIABLES, self._saved(),
                                  self.FMI_VERSION, self.fmi_state, self.start_time, self.t_end,
                                  [getattr(self, v.name) for v in self.VARIABLES], fields)

    @classmethod
    def _checked(cls, data) -> dict:
        """The content of saved state `data`, every field checked, and the model made again
        from it; Refused (one line) if anything is wrong. Touches no instance: pythonfmu(3)
        call _fmu_state_from_bytes on the class."""
        content = saved_state.decode(data, cls.INTERFACE.MODEL_NAME, cls.INTERFACE.VARIABLES,
                                     getattr(cls.INTERFACE, "SAVED", ()), cls.FMI_VERSION)
        candidate = cls.__new__(cls)   # the restored values, checked as exitInitializationMode does
        candidate._init_table_state()
        for var, value in zip(candidate.VARIABLES, content["values"]):
            setattr(candidate, var.name, CAST[var.type](value))
        candidate.start_time, candidate.t_end = content["start_time"], content["t_end"]
        model = None
        if content["fields"] is not None:
            if content["state"] in (STEP, TERMINATED):
                problems = candidate._parameter_problems(inputs=False)
                if problems:
                    raise saved_state.Refused("its parameters are refused: " + "; ".join(problems))
            model = cls.INTERFACE.create(candidate)
            cls.INTERFACE.load(model, content["fields"])
        content["model"] = model
        content["values"] = {v.name: getattr(candidate, v.name) for v in candidate.VARIABLES}
        return content

    def _restore(self, content: dict) -> None:
        self.__dict__.update(content["values"])
        self.model = content["model"]
        self.problem = None
        self.fmi_state = content["state"]
        self.start_time = content["start_time"]
        self.t_end = content["t_end"]

    def _refuse_state(self, function: str, why) -> None:
        self._log_error(rules.STATE_REFUSED.format(instance=self.instance_name, function=function, why=why))

    def _get_fmu_state(self):
        try:
            if not self._call_allowed(self._FUNCTION["get_fmu_state"]):
                return b""
            return self._state()
        except Exception as exc:
            self._log_error(f"{self.instance_name}: {self._FUNCTION['get_fmu_state']} failed: "
                            f"{_one_line(exc)}")
            return b""

    def _set_fmu_state(self, state):
        function = self._FUNCTION["set_fmu_state"]
        try:
            if not self._call_allowed(function):
                return
            if isinstance(state, _RefusedState):
                raise saved_state.Refused(state.why)
            content = self._checked(state)
        except saved_state.Refused as why:
            self._refuse_state(function, why)
            return
        except Exception as exc:
            self._refuse_state(function, _one_line(exc))
            return
        self._restore(content)

    # The state is already bytes: nothing to convert, nothing decoded by a code-running
    # decoder. pythonfmu(3) call these on the class, so a refused buffer cannot be logged
    # here: it becomes a _RefusedState whose bytes say why, which the C layer in front
    # (fmi_layer/c/python_backend.c) turns into Error with that line at deserialization; a build
    # without it refuses the state at setFMUstate.
    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        if isinstance(state, _RefusedState):
            return saved_state.REFUSED_PREFIX + state.why.encode("utf-8", "replace")
        return bytes(state)

    @classmethod
    def _fmu_state_from_bytes(cls, data):
        try:
            cls._checked(data)
        except saved_state.Refused as why:
            return _RefusedState(str(why))
        except Exception as exc:
            return _RefusedState(_one_line(exc))
        return bytes(data)


class _RefusedState:
    """A deserialized buffer that is not a usable state (why: one line)."""

    def __init__(self, why: str):
        self.why = why
