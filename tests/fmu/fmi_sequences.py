"""Random sequences of FMI calls with arbitrary arguments against one FMU (Hypothesis stateful testing).

    python fmi_sequences.py FMU EXAMPLES STEPS

Run by test_call_sequences.py in a subprocess, so that a crash of the FMU is a test failure, not a crash
of the test run; not collected by pytest. Exit status 0 when every sequence passed, with a JSON line
counting each function's statuses; Hypothesis prints the shortest failing sequence otherwise.

FMI 2.0 and FMI 3.0 FMUs are both driven. Every call goes through fmpy's low-level API (FMU2Slave/FMU2Model
or FMU3Slave/FMU3Model, one object of each class for the whole run; a function of the other interface is
called through the other class's object, since both wrap the same binary). The rules name the calls by
their FMI 2.0 names; Api maps each onto the FMU's version (fmi2SetReal is fmi3SetFloat64 in FMI 3.0, with
its extra arguments). The oracle is the version's table of which function is allowed in which state (FMI
2.0 sections 3.2.3 and 4.2.4; FMI 3.0's state machine, where an instance that returned fmi3Error accepts
only fmi3Reset, fmi3FreeInstance, the FMU-state functions and fmi3SetDebugLogging), the argument rules of
the model description (value references, types, causality, variability, min/max) and the rule that a
refused call puts the instance in the error state. After every call:

- the status is one of fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, and the one the oracle expects
  (where the outcome depends on the numbers, e.g. an evaluation with huge parameters, either is accepted);
- a Discard or Error on a live instance came with a message through that instance's logger naming the
  function; calls with freed, foreign or NULL pointers return fmi2Error and log nothing anywhere;
- values the oracle knows (the FMU's time, an instance's states after a restore) are what it returns.

A rule resets an instance and checks that it then reproduces a fresh instance's run bit for bit.
"""

from __future__ import annotations

import ctypes
import json
import math
import sys
from collections import Counter
from dataclasses import dataclass, field, replace

import hypothesis.strategies as st
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2CoSimulation, fmi2EventInfo, fmi2ModelExchange
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3IntermediateUpdateCallback
from hypothesis import HealthCheck, settings
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

from fmu.runtime import LoadedFmu, MessageLog

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
STATUS_NAMES = {OK: "ok", WARNING: "warning", DISCARD: "discard", ERROR: "error"}
#: (function, status name) -> how often, over the whole run: printed at the end, so that the test can check
#: that the sequences reached the interesting outcomes and did not just bounce off the first refusal
OUTCOMES: Counter = Counter()
ANY = frozenset({"instantiated", "init", "event", "continuous", "step", "failed", "terminated", "error"})
GET = frozenset({"init", "event", "continuous", "step", "failed", "terminated", "error"})
SET = frozenset({"instantiated", "init", "event", "continuous", "step"})
BEFORE_INIT_DONE = frozenset({"instantiated", "init"})
ME_GET = frozenset({"init", "event", "continuous", "terminated", "error"})
CS_STATUS = frozenset({"step", "failed", "terminated"})
MODES = {"ME": ANY - {"step", "failed"}, "CS": ANY - {"event", "continuous"}}

# FMI 2.0: the states in which each function is allowed, and the interface it belongs to (None: both)
ALLOWED = {
    "fmi2SetDebugLogging": (None, ANY),
    "fmi2SetupExperiment": (None, {"instantiated"}),
    "fmi2EnterInitializationMode": (None, {"instantiated"}),
    "fmi2ExitInitializationMode": (None, {"init"}),
    "fmi2Terminate": (None, {"event", "continuous", "step", "failed"}),
    "fmi2Reset": (None, ANY),
    "fmi2GetReal": (None, GET),
    "fmi2SetReal": (None, SET),
    "fmi2GetFMUstate": (None, ANY),
    "fmi2SetFMUstate": (None, ANY),
    "fmi2FreeFMUstate": (None, ANY),
    "fmi2SerializedFMUstateSize": (None, ANY),
    "fmi2SerializeFMUstate": (None, ANY),
    "fmi2DeSerializeFMUstate": (None, ANY),
    "fmi2GetDirectionalDerivative": (None, GET),
    "fmi2SetRealInputDerivatives": ("CS", {"instantiated", "init", "step"}),
    "fmi2GetRealOutputDerivatives": ("CS", {"step", "failed", "terminated", "error"}),
    "fmi2DoStep": ("CS", {"step"}),
    "fmi2CancelStep": ("CS", ANY),
    "fmi2GetStatus": ("CS", CS_STATUS),
    "fmi2GetRealStatus": ("CS", CS_STATUS),
    "fmi2GetIntegerStatus": ("CS", CS_STATUS),
    "fmi2GetBooleanStatus": ("CS", CS_STATUS),
    "fmi2GetStringStatus": ("CS", CS_STATUS),
    "fmi2EnterEventMode": ("ME", {"event", "continuous"}),
    "fmi2NewDiscreteStates": ("ME", {"event"}),
    "fmi2EnterContinuousTimeMode": ("ME", {"event"}),
    "fmi2CompletedIntegratorStep": ("ME", {"continuous"}),
    "fmi2SetTime": ("ME", {"event", "continuous"}),
    "fmi2SetContinuousStates": ("ME", {"continuous"}),
    "fmi2GetDerivatives": ("ME", ME_GET),
    "fmi2GetEventIndicators": ("ME", ME_GET),
    "fmi2GetContinuousStates": ("ME", ME_GET),
    "fmi2GetNominalsOfContinuousStates": ("ME", ME_GET | {"instantiated"}),
    "fmi2GetInteger": (None, GET),
    "fmi2SetInteger": (None, SET),
}

# FMI 3.0, by the FMI 2.0 name of each function (Api maps the names): FMI 2.0's table where FMI 3.0 has the
# function, without the error state for the getters (after fmi3Error only reset, free, the FMU-state functions
# and fmi3SetDebugLogging remain), no input derivatives, status queries or cancel, discrete types not set in
# Continuous-Time Mode, and no event mode in co-simulation (Step Mode follows initialization)
GET3, ME_GET3 = GET - {"error"}, ME_GET - {"error"}
FMI2_ONLY = {
    "fmi2SetupExperiment",
    "fmi2SetRealInputDerivatives",
    "fmi2CancelStep",
    "fmi2GetStatus",
    "fmi2GetRealStatus",
    "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
}
ALLOWED_FMI3 = {
    name: (interface, GET3 if modes == GET else ME_GET3 if modes == ME_GET else modes)
    for name, (interface, modes) in ALLOWED.items()
    if name not in FMI2_ONLY
} | {
    "fmi2SetInteger": (None, SET - {"continuous"}),
    "fmi2GetRealOutputDerivatives": ("CS", {"step", "failed", "terminated"}),
    "fmi2GetNominalsOfContinuousStates": ("ME", ME_GET3 | {"instantiated"}),
    "fmi3GetAdjointDerivative": (None, GET3),
    "fmi3EnterConfigurationMode": (None, ANY - {"error"}),  # allowed; the FMU has no structural parameters
    "fmi3EnterStepMode": ("CS", {"event"}),  # never reached without event mode
}


def _same(*args):
    return args


def _with_count(c, vr, n, *values):  # FMI 3.0 also passes the number of values
    return c, vr, n, *values, n


def _directional(c, unknowns, n_unknowns, knowns, n_knowns, seed, sensitivity):
    return c, unknowns, n_unknowns, knowns, n_knowns, seed, n_knowns, sensitivity, n_unknowns


def _adjoint(c, unknowns, n_unknowns, knowns, n_knowns, seed, sensitivity):
    return c, unknowns, n_unknowns, knowns, n_knowns, seed, n_unknowns, sensitivity, n_knowns


def _out_flags(n):
    return [ctypes.byref(ctypes.c_bool()) for _ in range(n)]


def _do_step(c, t, h, no_set_state):
    return c, t, h, bool(no_set_state), *_out_flags(3), ctypes.byref(ctypes.c_double())


def _update_discrete_states(c, event_info):
    return c, *_out_flags(5), ctypes.byref(ctypes.c_double())


def _bytes(buffer):  # fmi3Byte is uint8_t, fmi2Byte char
    return ctypes.cast(buffer, ctypes.POINTER(ctypes.c_uint8))


def _serialize(c, state, buffer, size):
    return c, state, _bytes(buffer), size


def _deserialize(c, buffer, size, state):
    return c, _bytes(buffer), size, state


def _completed_integrator_step(c, no_set_state, enter_event_mode, terminate):
    return c, bool(no_set_state), *_out_flags(2)


# the FMI 3.0 function for an FMI 2.0 name, and its arguments from the FMI 2.0 ones (other names: fmi2 ->
# fmi3)
FMI3_CALLS = {
    "fmi2GetReal": ("fmi3GetFloat64", _with_count),
    "fmi2SetReal": ("fmi3SetFloat64", _with_count),
    "fmi2GetInteger": ("fmi3GetInt32", _with_count),
    "fmi2SetInteger": ("fmi3SetInt32", _with_count),
    "fmi2GetFMUstate": ("fmi3GetFMUState", _same),
    "fmi2SetFMUstate": ("fmi3SetFMUState", _same),
    "fmi2FreeFMUstate": ("fmi3FreeFMUState", _same),
    "fmi2SerializedFMUstateSize": ("fmi3SerializedFMUStateSize", _same),
    "fmi2SerializeFMUstate": ("fmi3SerializeFMUState", _serialize),
    "fmi2DeSerializeFMUstate": ("fmi3DeserializeFMUState", _deserialize),
    "fmi2GetDirectionalDerivative": ("fmi3GetDirectionalDerivative", _directional),
    "fmi3GetAdjointDerivative": ("fmi3GetAdjointDerivative", _adjoint),
    "fmi2DoStep": ("fmi3DoStep", _do_step),
    "fmi2NewDiscreteStates": ("fmi3UpdateDiscreteStates", _update_discrete_states),
    "fmi2CompletedIntegratorStep": ("fmi3CompletedIntegratorStep", _completed_integrator_step),
    "fmi2GetDerivatives": ("fmi3GetContinuousStateDerivatives", _same),
    "fmi2GetRealOutputDerivatives": ("fmi3GetOutputDerivatives", _with_count),
}

CATEGORIES = ["logStatusError", "logStatusDiscard", "logCalls"]
EXTREMES = [0.0, -0.0, 5e-324, 1e-300, 1.0, -1.0, 1e300, -1e300, math.inf, -math.inf, math.nan]
ANY_FLOAT = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(EXTREMES))


@dataclass
class Snapshot:
    """What the oracle knows of a saved state."""

    mode: str
    time: float
    tame: bool
    states: tuple | None  # the continuous states, when known


@dataclass
class Instance:
    """The oracle's view of one live FMU instance."""

    component: int
    kind: str
    log: MessageLog = field(repr=False)
    mode: str = "instantiated"
    time: float = 0.0
    tame: bool = True  # only start values and plausible inputs so far: every evaluation must succeed
    states: dict[int, Snapshot] = field(default_factory=dict)


@dataclass
class Blob:
    data: bytes
    snapshot: Snapshot


class Api:
    """fmpy's low-level functions for both interfaces over one loaded binary, called by FMI 2.0 name."""

    def __init__(self, fmu: LoadedFmu):
        self.version = fmu.fmi_version
        self.allowed = ALLOWED if self.version == 2 else ALLOWED_FMI3
        classes = (FMU2Slave, FMU2Model) if self.version == 2 else (FMU3Slave, FMU3Model)
        kwargs = dict(guid=fmu.guid, unzipDirectory=fmu._dir, instanceName="sequences")
        self.cs = classes[0](modelIdentifier=fmu.description.coSimulation.modelIdentifier, **kwargs)
        self.me = classes[1](modelIdentifier=fmu.description.modelExchange.modelIdentifier, **kwargs)

    def real_name(self, name: str) -> str:
        """The name of the FMU version's function for an FMI 2.0 name."""
        if self.version == 2 or name.startswith("fmi3"):
            return name
        return FMI3_CALLS[name][0] if name in FMI3_CALLS else "fmi3" + name[4:]

    def __call__(self, name: str, *args):
        """The function's result: a status, a component (instantiate) or None (free instance)."""
        if self.version == 3:
            args = FMI3_CALLS.get(name, (None, _same))[1](*args)
        name = self.real_name(name)
        owner = self.cs if hasattr(self.cs, name) else self.me
        try:
            return getattr(owner, name)(*args)
        except FMICallException as error:  # fmpy raises for statuses above a warning
            return error.status

    def instantiate(self, kind: str, guid: bytes, name: bytes, log: MessageLog, logging: bool):
        """A new component of the interface `kind`, or None."""
        if self.version == 2:
            fmu_type = fmi2CoSimulation if kind == "CS" else fmi2ModelExchange
            return self(
                "fmi2Instantiate", name, fmu_type, guid, b"", ctypes.byref(log.callbacks), 0, int(logging)
            )
        if kind == "ME":
            return self(
                "fmi3InstantiateModelExchange", name, guid, b"", False, logging, None, log.fmi3_callback
            )
        no_variables = (ctypes.c_uint * 1)()
        return self(
            "fmi3InstantiateCoSimulation",
            name,
            guid,
            b"",
            False,
            logging,
            False,
            False,
            no_variables,
            0,
            None,
            log.fmi3_callback,
            fmi3IntermediateUpdateCallback(),
        )


class Layout:
    """Value-reference classes from the model description."""

    def __init__(self, fmu: LoadedFmu):
        variables = fmu.description.modelVariables
        self.n = len(variables)
        self.derivatives = {v.valueReference for v in variables if v.derivative is not None}
        self.states = [v.derivative.valueReference for v in variables if v.derivative is not None]
        self.inputs = [v.valueReference for v in variables if v.causality == "input"]
        self.parameters = {
            v.valueReference: (_bound(v.min, -math.inf), _bound(v.max, math.inf))
            for v in variables
            if v.causality == "parameter"
        }
        self.calculated = {v.valueReference for v in variables if v.causality == "calculatedParameter"}
        self.outputs = [v.valueReference for v in variables if v.causality == "output"]
        self.independent = {v.valueReference for v in variables if v.causality == "independent"}
        self.reals = {v.valueReference for v in variables if v.type in ("Real", "Float64")}
        self.integers = [v.valueReference for v in variables if v.type in ("Integer", "Int32")]
        stored = set(self.states) | set(self.inputs) | set(self.parameters)
        self.computed = set(range(self.n)) - stored
        self.algebraic = self.computed - self.derivatives - self.calculated - self.independent

    def set_outcome(self, vrs, values, mode, reals=True) -> bool:
        """True when setting vrs to values (as Reals, or as Integers) is valid in the mode."""
        for r, v in zip(vrs, values, strict=True):
            if r >= self.n or (r in self.reals) != reals or r in self.computed or not math.isfinite(v):
                return False
            if r in self.states and mode not in BEFORE_INIT_DONE:
                return False
            if r in self.parameters:
                low, high = self.parameters[r]
                if mode not in BEFORE_INIT_DONE or not low <= v <= high:
                    return False
        return True


def _bound(text, default):
    return default if text is None else float(text)


def _array(ctype, values):
    return (ctype * max(len(values), 1))(*values)


def reference_runs(fmu: LoadedFmu, api: Api) -> dict:
    """What a fresh instance of each interface gives for the check after a reset."""
    return {kind: _standard_run(api, _fresh(fmu, api, kind), kind, fmu) for kind in ("CS", "ME")}


def _fresh(fmu, api, kind):
    log = MessageLog()
    component = api.instantiate(kind, fmu.guid.encode(), b"reference", log, False)
    assert component, log.records
    return Instance(component, kind, log)


def _setup_and_enter(api: Api, c, setup) -> int:
    """fmi2SetupExperiment then fmi2EnterInitializationMode, or fmi3EnterInitializationMode with the setup."""
    if api.version == 3:
        return api("fmi2EnterInitializationMode", c, *setup)
    status = api("fmi2SetupExperiment", c, *setup)
    return status if status != OK else api("fmi2EnterInitializationMode", c)


def _standard_run(api: Api, inst: Instance, kind: str, fmu: LoadedFmu) -> bytes:
    """From instantiated: default setup, initialize, then 10 steps of 10 ms with fixed inputs (CS) or the
    derivatives at t = 0 (ME). Returns the bytes of the results, for a bit-exact comparison."""
    c = inst.component
    assert _setup_and_enter(api, c, (0, 0.0, 0.0, 0, 0.0)) == OK, inst.log.records
    assert api("fmi2ExitInitializationMode", c) == OK, inst.log.records
    if kind == "ME":
        nx = len(fmu.description.derivatives)
        dx = (ctypes.c_double * nx)()
        assert api("fmi2GetDerivatives", c, dx, nx) == OK, inst.log.records
        inst.mode = "event"
        return bytes(dx)
    inputs = _array(ctypes.c_uint, [fmu.vr["motor_v_cw"], fmu.vr["motor_v_ccw"]])
    assert api("fmi2SetReal", c, inputs, 2, _array(ctypes.c_double, [-52.0, -56.0])) == OK
    t = 0.0
    for k in range(10):
        t = k * 0.01
        assert api("fmi2DoStep", c, t, 0.01, 1) == OK, inst.log.records
    inst.mode, inst.time = "step", t + 0.01  # the FMU's time is the last point plus the step, as here
    out_vr = _array(ctypes.c_uint, [fmu.vr[n] for n in fmu.names("output")])
    values = (ctypes.c_double * len(out_vr))()
    assert api("fmi2GetReal", c, out_vr, len(out_vr), values) == OK, inst.log.records
    return bytes(values)


class FmiCalls(RuleBasedStateMachine):
    fmu: LoadedFmu
    api: Api
    layout: Layout
    reference: dict

    @initialize()
    def start(self):
        self.live: list[Instance] = []
        self.freed: list[int] = []
        self.blobs: list[Blob] = []
        self.foreign = ctypes.create_string_buffer(2048)  # memory the FMU must never read or write
        # every sequence starts with a running instance of each interface and one whose step failed, so that
        # it reaches deep states (the failed one, otherwise reached only by a rare draw, in every sequence)
        for kind, target in (("CS", "step"), ("ME", "continuous"), ("CS", "failed")):
            inst = _fresh(self.fmu, self.api, kind)
            self.live.append(inst)
            self._drive(inst, target)

    def _drive(self, inst: Instance, target: str):
        """Valid calls that take inst from any mode to `target` (through a reset)."""
        self.call(inst, "fmi2Reset")
        inst.mode, inst.time, inst.tame = "instantiated", 0.0, True
        if target == "instantiated":
            return
        stiff = target == "failed"  # a muscle no step can integrate at this tolerance: fmi2DoStep discards
        tolerance = 1e-12 if stiff else 0.0
        if stiff:
            vrs = [self.fmu.vr["muscle_cw.damping"], self.fmu.vr["muscle_cw.serial_stiffness"]]
            self.call(
                inst, "fmi2SetReal", _array(ctypes.c_uint, vrs), 2, _array(ctypes.c_double, [1e-3, 1e8])
            )
            inst.tame = False
        assert self.enter_initialization_with(inst, (int(stiff), tolerance, 0.0, 0, 0.0)) == OK
        inst.mode = "init"
        if target == "init":
            return
        assert self.call(inst, "fmi2ExitInitializationMode", valid=None if stiff else True) == OK
        inst.mode = "step" if inst.kind == "CS" else "event"
        if target == "continuous":
            assert self.call(inst, "fmi2EnterContinuousTimeMode") == OK
            inst.mode = "continuous"
        if stiff:
            drive = _array(ctypes.c_uint, [self.fmu.vr["motor_v_cw"]])
            self.call(inst, "fmi2SetReal", drive, 1, _array(ctypes.c_double, [-40.0]))
            if self.call(inst, "fmi2DoStep", 0.0, 10.0, 1, outcomes={OK, DISCARD}) == DISCARD:
                inst.mode = "failed"
            else:
                inst.time = 10.0

    @precondition(lambda self: self.live)
    @rule(data=st.data(), goal=st.sampled_from(["instantiated", "init", "running", "continuous", "failed"]))
    def drive(self, data, goal):
        inst = self.pick(data)
        running = "step" if inst.kind == "CS" else "event"
        target = {"running": running, "continuous": "continuous" if inst.kind == "ME" else running}.get(
            goal, goal
        )
        if target == "failed" and inst.kind == "ME":
            target = running
        self._drive(inst, target)

    def enter_initialization_with(self, inst: Instance, setup, valid=True) -> int:
        """Set the experiment up and enter initialization mode, as the FMU's version does it."""
        if self.api.version == 3:
            return self.call(inst, "fmi2EnterInitializationMode", *setup, valid=valid)
        status = self.call(inst, "fmi2SetupExperiment", *setup, valid=valid)
        return status if status != OK else self.call(inst, "fmi2EnterInitializationMode")

    # -- the check every call goes through ------------------------------------------------------------

    def call(self, inst: Instance, name: str, *args, valid=True, outcomes=frozenset({OK})):
        """Call `name` on inst; check the status against the oracle and the log; return the status.

        valid: True (the arguments are valid), False (they are not) or None (it depends on the numbers);
        outcomes: the statuses a valid call may return.
        """
        interface, modes = self.api.allowed[name]
        allowed = (interface is None or interface == inst.kind) and inst.mode in modes
        before = len(inst.log.records)
        status = self.api(name, inst.component, *args)
        name = self.api.real_name(name)  # the FMU names its own function in its messages
        assert status in (OK, WARNING, DISCARD, ERROR), f"{name} returned {status!r}"
        OUTCOMES[f"{name} {STATUS_NAMES[status]}"] += 1
        if not allowed or valid is False:
            expected = {ERROR}
        elif valid is None:
            expected = set(outcomes) | {ERROR}
        else:
            expected = set(outcomes)
        assert status in expected, (
            f"{name} on a {inst.kind} instance in mode {inst.mode} returned {status}, expected one of "
            f"{sorted(expected)}; log: {inst.log.records[before:]}"
        )
        if status in (DISCARD, ERROR):
            label = "DISCARD" if status == DISCARD else "ERROR"
            new = [r for r in inst.log.records[before:] if r.status == label]
            assert new and name in new[-1].message, f"{name} returned {label} without naming itself: {new}"
        if status == ERROR:
            inst.mode = "error"
        return status

    def pick(self, data) -> Instance:
        return data.draw(st.sampled_from(self.live), label="instance")

    # -- lifecycle ------------------------------------------------------------------------------------

    @precondition(lambda self: len(self.live) < 4)
    @rule(
        kind=st.sampled_from(["CS", "ME"]),
        right_guid=st.booleans(),
        name=st.binary(max_size=12).map(lambda b: b.replace(b"\0", b"")),  # any bytes, even not UTF-8
        logging=st.booleans(),
    )
    def instantiate(self, kind, right_guid, name, logging):
        log = MessageLog()
        guid = self.fmu.guid if right_guid else "{00000000-0000-0000-0000-000000000000}"
        component = self.api.instantiate(kind, guid.encode(), name, log, logging)
        if not right_guid:
            assert component is None
            assert "does not match this FMU's GUID" in log.last("ERROR")
            return
        assert component, log.records
        self.live.append(Instance(component, kind, log))

    @precondition(lambda self: self.live)
    @rule(data=st.data())
    def free_instance(self, data):
        inst = self.pick(data)
        self.api("fmi2FreeInstance", inst.component)
        self.live.remove(inst)
        self.freed.append(inst.component)

    @precondition(lambda self: self.live)
    @rule(data=st.data(), on=st.booleans(), categories=st.lists(st.sampled_from(CATEGORIES + ["logAll"])))
    def set_debug_logging(self, data, on, categories):
        inst = self.pick(data)
        encoded = _array(ctypes.c_char_p, [c.encode() for c in categories])
        valid = all(c in CATEGORIES for c in categories)
        self.call(inst, "fmi2SetDebugLogging", int(on), len(categories), encoded, valid=valid)

    @precondition(lambda self: self.live)
    @rule(
        data=st.data(),
        tolerance=st.one_of(st.none(), ANY_FLOAT, st.floats(1e-10, 1e-3)),
        start=st.one_of(st.just(0.0), ANY_FLOAT),
        stop=st.one_of(st.none(), ANY_FLOAT),
    )
    def setup_experiment(self, data, tolerance, start, stop):
        """fmi2SetupExperiment, or in FMI 3.0 fmi3EnterInitializationMode, which takes the same setup."""
        inst = self.pick(data)
        valid = (
            (tolerance is None or 0.0 < tolerance < 1.0)
            and math.isfinite(start)
            and (stop is None or stop >= start)
        )
        args = (int(tolerance is not None), tolerance or 0.0, start, int(stop is not None), stop or 0.0)
        name = "fmi2SetupExperiment" if self.api.version == 2 else "fmi2EnterInitializationMode"
        if self.call(inst, name, *args, valid=valid) == OK:
            inst.time = start
            if self.api.version == 3:
                inst.mode = "init"

    @precondition(lambda self: self.live)
    @rule(data=st.data())
    def enter_initialization(self, data):
        inst = self.pick(data)
        setup = () if self.api.version == 2 else (0, 0.0, 0.0, 0, 0.0)  # FMI 3.0 sets the experiment up here
        if self.call(inst, "fmi2EnterInitializationMode", *setup) == OK:
            inst.mode = "init"
            if self.api.version == 3:
                inst.time = 0.0

    @precondition(lambda self: self.live)
    @rule(data=st.data())
    def exit_initialization(self, data):
        inst = self.pick(data)
        # the derivatives are evaluated here: with extreme parameters they may not be finite
        if self.call(inst, "fmi2ExitInitializationMode", valid=True if inst.tame else None) == OK:
            inst.mode = "step" if inst.kind == "CS" else "event"

    @precondition(lambda self: self.live)
    @rule(data=st.data())
    def terminate(self, data):
        inst = self.pick(data)
        if self.call(inst, "fmi2Terminate") == OK:
            inst.mode = "terminated"

    @precondition(lambda self: self.live)
    @rule(data=st.data())
    def reset(self, data):
        inst = self.pick(data)
        self.call(inst, "fmi2Reset")
        inst.mode, inst.time, inst.tame = "instantiated", 0.0, True

    @precondition(lambda self: self.live)
    @rule(data=st.data())
    def reset_and_check_a_standard_run(self, data):
        inst = self.pick(data)
        self.call(inst, "fmi2Reset")
        inst.mode, inst.time, inst.tame = "instantiated", 0.0, True
        got = _standard_run(self.api, inst, inst.kind, self.fmu)
        assert got == self.reference[inst.kind], "after fmi2Reset the instance no longer gives a fresh run"

    @precondition(lambda self: self.live)
    @rule(data=st.data(), n=st.integers(1, 20), h=st.floats(1e-4, 0.05))
    def advance(self, data, n, h):
        """A burst of valid steps with plausible inputs: co-simulation steps, or explicit Euler steps through
        the model-exchange calls, so that sequences also reach states well into a run."""
        inst = self.pick(data)
        running = "step" if inst.kind == "CS" else "continuous"
        if inst.mode != running or math.isnan(inst.time):
            self._drive(inst, running)
        inputs = _array(ctypes.c_uint, self.layout.inputs)
        nx = len(self.layout.states)
        x, dx = (ctypes.c_double * nx)(), (ctypes.c_double * nx)()
        for _ in range(n):
            u = data.draw(st.lists(st.floats(-70.0, -40.0), min_size=len(inputs), max_size=len(inputs)))
            self.call(inst, "fmi2SetReal", inputs, len(inputs), _array(ctypes.c_double, u))
            if inst.kind == "CS":
                status = self.call(inst, "fmi2DoStep", inst.time, h, 1, outcomes={OK, DISCARD})
                if status != OK:
                    inst.mode = "failed"
                    return
                inst.time += h
                continue
            # tame instances keep finite derivatives; a step of the stiff muscle may still blow up the
            # states, which the FMU must then refuse in fmi2SetContinuousStates or report as non-finite
            if self.call(inst, "fmi2GetDerivatives", dx, nx, valid=True if inst.tame else None) != OK:
                return
            self.call(inst, "fmi2GetContinuousStates", x, nx)
            stepped = [xi + h * di for xi, di in zip(x, dx, strict=True)]
            self.call(inst, "fmi2SetTime", inst.time + h)
            inst.time += h
            valid = all(math.isfinite(v) for v in stepped)
            if self.call(inst, "fmi2SetContinuousStates", _array(ctypes.c_double, stepped), nx, valid=valid):
                return
            inst.tame = inst.tame and all(abs(v) < 1e6 for v in stepped)  # Euler on a stiff plant diverges
            flags = ctypes.c_int(), ctypes.c_int()
            self.call(inst, "fmi2CompletedIntegratorStep", 1, *map(ctypes.byref, flags))

    @precondition(lambda self: self.live)
    @rule(data=st.data())
    def round_trip(self, data):
        """Save a state, serialize it, restore it in any live instance: the states must come back exactly."""
        source, target = self.pick(data), self.pick(data)
        state = ctypes.c_void_p()
        if self.call(source, "fmi2GetFMUstate", ctypes.byref(state)) != OK:
            return
        snapshot = Snapshot(source.mode, source.time, source.tame, self._continuous_states(source))
        source.states[state.value] = snapshot
        size = ctypes.c_size_t()
        self.call(source, "fmi2SerializedFMUstateSize", state, ctypes.byref(size))
        buffer = ctypes.create_string_buffer(size.value)
        self.call(source, "fmi2SerializeFMUstate", state, buffer, size.value)
        self.blobs.append(Blob(buffer.raw, snapshot))
        restored = ctypes.c_void_p()
        compatible = snapshot.mode in MODES[target.kind]
        status = self.call(
            target, "fmi2DeSerializeFMUstate", buffer, size.value, ctypes.byref(restored), valid=compatible
        )
        if status != OK:
            return
        target.states[restored.value] = snapshot
        self.call(target, "fmi2SetFMUstate", restored)
        target.mode, target.time, target.tame = snapshot.mode, snapshot.time, snapshot.tame
        if snapshot.states is not None:
            assert self._continuous_states(target) == snapshot.states, (
                "a state moved between instances differs"
            )

    # -- values ---------------------------------------------------------------------------------------

    @precondition(lambda self: self.live)
    @rule(
        data=st.data(),
        plausible=st.booleans(),
        n=st.integers(0, 4),
    )
    def set_real(self, data, plausible, n):
        inst = self.pick(data)
        layout = self.layout
        if plausible:  # inputs the plant is made for: the instance stays tame
            vrs = data.draw(st.lists(st.sampled_from(layout.inputs), min_size=n, max_size=n))
            values = data.draw(st.lists(st.floats(-70.0, -40.0), min_size=n, max_size=n))
        else:
            vrs = data.draw(
                st.lists(st.integers(0, layout.n + 3) | st.just(2**32 - 1), min_size=n, max_size=n)
            )
            values = data.draw(st.lists(ANY_FLOAT, min_size=n, max_size=n))
        valid = layout.set_outcome(vrs, values, inst.mode)
        status = self.call(
            inst, "fmi2SetReal", _array(ctypes.c_uint, vrs), n, _array(ctypes.c_double, values), valid=valid
        )
        if status == OK and not plausible and n > 0:
            inst.tame = False

    @precondition(lambda self: self.live)
    @rule(
        data=st.data(),
        vrs=st.lists(st.integers(0, 200) | st.just(2**32 - 1), max_size=5),
        valid_references=st.booleans(),
    )
    def get_real(self, data, vrs, valid_references):
        inst = self.pick(data)
        layout = self.layout
        if valid_references:
            vrs = data.draw(st.lists(st.sampled_from(sorted(layout.reals)), max_size=5), label="vrs")
        if any(r >= layout.n or r not in layout.reals for r in vrs):
            valid = False
        elif inst.tame or not any(r in layout.computed for r in vrs):
            valid = True
        else:
            valid = None
        values = (ctypes.c_double * max(len(vrs), 1))()
        if self.call(inst, "fmi2GetReal", _array(ctypes.c_uint, vrs), len(vrs), values, valid=valid) == OK:
            if inst.tame:
                assert all(math.isfinite(v) for v in values[: len(vrs)]), list(values)

    @precondition(lambda self: self.live)
    @rule(
        data=st.data(),
        unknowns=st.lists(st.integers(0, 200), max_size=6),
        knowns=st.lists(st.integers(0, 200), max_size=6),
        plausible_seed=st.booleans(),
        adjoint=st.booleans(),
        valid_references=st.booleans(),
    )
    def directional_derivative(self, data, unknowns, knowns, plausible_seed, adjoint, valid_references):
        inst = self.pick(data)
        layout = self.layout
        if valid_references:  # half the calls ask for derivatives that exist, in a running instance
            if inst.mode not in GET3 or math.isnan(inst.time):
                self._drive(inst, "step" if inst.kind == "CS" else "continuous")
            rows = sorted(layout.derivatives | layout.algebraic)
            columns = sorted(set(layout.states) | set(layout.inputs))
            unknowns = data.draw(st.lists(st.sampled_from(rows), max_size=6), label="unknowns")
            knowns = data.draw(st.lists(st.sampled_from(columns), max_size=6), label="knowns")
            plausible_seed = True
        adjoint = adjoint and self.api.version == 3  # fmi3GetAdjointDerivative: one seed per unknown
        n_seed, n_out = (len(unknowns), len(knowns)) if adjoint else (len(knowns), len(unknowns))
        seeds = data.draw(
            st.lists(st.floats(-1, 1) if plausible_seed else ANY_FLOAT, min_size=n_seed, max_size=n_seed)
        )
        columns = set(layout.states) | set(layout.inputs)
        rows = layout.derivatives | layout.algebraic
        shape_ok = all(r in rows for r in unknowns) and all(r in columns for r in knowns)
        valid = shape_ok and all(math.isfinite(s) for s in seeds)
        if valid and not inst.tame:
            valid = None
        out = (ctypes.c_double * max(n_out, 1))()
        self.call(
            inst,
            "fmi3GetAdjointDerivative" if adjoint else "fmi2GetDirectionalDerivative",
            _array(ctypes.c_uint, unknowns),
            len(unknowns),
            _array(ctypes.c_uint, knowns),
            len(knowns),
            _array(ctypes.c_double, seeds),
            out,
            valid=valid,
        )

    @precondition(lambda self: self.live)
    @rule(
        data=st.data(),
        values=st.lists(st.integers(1, 2) | st.integers(-3, 4), max_size=3),
        any_vr=st.booleans(),
        get=st.booleans(),
        before_initialization=st.booleans(),
    )
    def integers(self, data, values, any_vr, get, before_initialization):
        """Get or set the Integer variables (the muscle sides), or pass other value references."""
        inst = self.pick(data)
        layout = self.layout
        if before_initialization and not get:  # where parameters can be set
            self._drive(inst, "instantiated")
        choices = st.integers(0, layout.n + 3) if any_vr else st.sampled_from(layout.integers)
        vrs = data.draw(st.lists(choices, min_size=len(values), max_size=len(values)))
        if get:
            valid = all(r in layout.integers for r in vrs)
            out = (ctypes.c_int * max(len(vrs), 1))()
            self.call(inst, "fmi2GetInteger", _array(ctypes.c_uint, vrs), len(vrs), out, valid=valid)
            return
        valid = layout.set_outcome(vrs, values, inst.mode, reals=False)
        self.call(
            inst,
            "fmi2SetInteger",
            _array(ctypes.c_uint, vrs),
            len(vrs),
            _array(ctypes.c_int, values),
            valid=valid,
        )

    @precondition(lambda self: self.live and self.api.version == 3)
    @rule(data=st.data())
    def unsupported(self, data):
        """A function of FMI 3.0 this FMU does not implement: refused with the reason."""
        self.call(self.pick(data), "fmi3EnterConfigurationMode", valid=False)

    # -- co-simulation --------------------------------------------------------------------------------

    @precondition(lambda self: self.live)
    @rule(
        data=st.data(),
        on_time=st.sampled_from([True, True, True, False]),
        t=ANY_FLOAT,
        h=st.one_of(
            st.floats(1e-4, 0.1), st.floats(1e-6, 1.0), ANY_FLOAT.filter(lambda h: not 100.0 < h < math.inf)
        ),
    )
    def do_step(self, data, on_time, t, h):
        inst = self.pick(data)
        t = inst.time if on_time else t
        if math.isnan(inst.time):  # restored from damaged bytes: the oracle does not know the time
            return
        valid = (
            math.isfinite(t)
            and math.isfinite(h)
            and h > 0.0
            and abs(t - inst.time) <= 1e-9 * max(1.0, abs(t))
            and math.isfinite(t + h)
        )  # a step with t + h == t is a no-op that returns OK (docs/plant.md)
        status = self.call(inst, "fmi2DoStep", t, h, 1, valid=valid, outcomes={OK, DISCARD})
        if status == OK:
            inst.time = t + h
        elif status == DISCARD:
            inst.mode = "failed"

    @precondition(lambda self: self.live and self.api.version == 2)  # FMI 3.0 has no status queries
    @rule(
        data=st.data(),
        function=st.sampled_from(["status", "real", "integer", "boolean", "string", "cancel"]),
        kind=st.integers(-1, 4),
    )
    def status_query(self, data, function, kind):
        inst = self.pick(data)
        if function == "cancel":
            self.call(inst, "fmi2CancelStep", valid=False)  # steps are never asynchronous in this FMU
            return
        name, ctype, answered = {
            "status": ("fmi2GetStatus", ctypes.c_int, 0),
            "real": ("fmi2GetRealStatus", ctypes.c_double, 2),
            "integer": ("fmi2GetIntegerStatus", ctypes.c_int, None),
            "boolean": ("fmi2GetBooleanStatus", ctypes.c_int, 3),
            "string": ("fmi2GetStringStatus", ctypes.c_char_p, None),
        }[function]
        value = ctype()
        outcome = OK if kind == answered else DISCARD
        status = self.call(inst, name, kind, ctypes.byref(value), outcomes={outcome})
        if status == OK and function == "status":
            assert value.value == (DISCARD if inst.mode == "failed" else OK)
        if status == OK and function == "real" and not math.isnan(inst.time):
            assert value.value == inst.time, (value.value, inst.time)

    @precondition(lambda self: self.live)
    @rule(data=st.data(), n=st.integers(0, 2), which=st.sampled_from(["input", "output"]))
    def real_io_derivatives(self, data, n, which):
        if self.api.version == 3:
            which = "output"  # FMI 3.0 has no input derivatives to set
        inst = self.pick(data)
        vrs = _array(ctypes.c_uint, self.layout.inputs[:n] if which == "input" else self.layout.outputs[:n])
        order = _array(ctypes.c_int, [1] * n)
        values = _array(ctypes.c_double, [0.0] * n)
        name = "fmi2SetRealInputDerivatives" if which == "input" else "fmi2GetRealOutputDerivatives"
        self.call(inst, name, vrs, n, order, values, valid=n == 0)

    # -- model exchange -------------------------------------------------------------------------------

    @precondition(lambda self: self.live)
    @rule(data=st.data(), event=st.booleans())
    def switch_mode(self, data, event):
        inst = self.pick(data)
        name = "fmi2EnterEventMode" if event else "fmi2EnterContinuousTimeMode"
        if self.call(inst, name) == OK:
            inst.mode = "event" if event else "continuous"

    @precondition(lambda self: self.live)
    @rule(data=st.data())
    def new_discrete_states(self, data):
        info = fmi2EventInfo()
        if self.call(self.pick(data), "fmi2NewDiscreteStates", ctypes.byref(info)) == OK:
            assert not info.newDiscreteStatesNeeded and not info.terminateSimulation

    @precondition(lambda self: self.live)
    @rule(data=st.data())
    def completed_integrator_step(self, data):
        flags = ctypes.c_int(), ctypes.c_int()
        self.call(self.pick(data), "fmi2CompletedIntegratorStep", 1, *map(ctypes.byref, flags))

    @precondition(lambda self: self.live)
    @rule(data=st.data(), t=st.one_of(st.floats(0, 10), ANY_FLOAT))
    def set_time(self, data, t):
        inst = self.pick(data)
        if self.call(inst, "fmi2SetTime", t, valid=math.isfinite(t)) == OK:
            inst.time = t

    @precondition(lambda self: self.live)
    @rule(data=st.data(), n=st.integers(0, 6), plausible=st.booleans())
    def set_continuous_states(self, data, n, plausible):
        inst = self.pick(data)
        values = data.draw(st.lists(st.floats(-0.1, 0.1) if plausible else ANY_FLOAT, min_size=n, max_size=n))
        valid = n == len(self.layout.states) and all(math.isfinite(v) for v in values)
        if self.call(inst, "fmi2SetContinuousStates", _array(ctypes.c_double, values), n, valid=valid) == OK:
            inst.tame = inst.tame and plausible

    @precondition(lambda self: self.live)
    @rule(
        data=st.data(),
        function=st.sampled_from(
            ["fmi2GetDerivatives", "fmi2GetContinuousStates", "fmi2GetNominalsOfContinuousStates"]
        ),
        n=st.integers(0, 6),
    )
    def get_vector(self, data, function, n):
        inst = self.pick(data)
        valid = n == len(self.layout.states)
        if valid and function == "fmi2GetDerivatives" and not inst.tame:
            valid = None
        out = (ctypes.c_double * max(n, 1))()
        self.call(inst, function, out, n, valid=valid)

    @precondition(lambda self: self.live)
    @rule(data=st.data(), n=st.integers(0, 2))
    def event_indicators(self, data, n):
        out = (ctypes.c_double * max(n, 1))()
        self.call(self.pick(data), "fmi2GetEventIndicators", out, n, valid=n == 0)

    # -- FMU states -----------------------------------------------------------------------------------

    def state_pointer(self, data, inst: Instance) -> int | None:
        """A state pointer to pass: one of inst's, another instance's, a freed one, a foreign one, NULL."""
        others = [p for other in self.live if other is not inst for p in other.states]
        choices = [("own", p) for p in inst.states] * 3 + [("other", p) for p in others]
        choices += [("foreign", ctypes.addressof(self.foreign)), ("null", None)]
        return data.draw(st.sampled_from(choices), label="state")[1]

    @precondition(lambda self: self.live)
    @rule(data=st.data())
    def get_state(self, data):
        inst = self.pick(data)
        pointer = self.state_pointer(data, inst)
        state = ctypes.c_void_p(pointer)
        valid = pointer is None or pointer in inst.states
        if self.call(inst, "fmi2GetFMUstate", ctypes.byref(state), valid=valid) == OK:
            inst.states[state.value] = Snapshot(
                inst.mode, inst.time, inst.tame, self._continuous_states(inst)
            )
        else:
            assert state.value == pointer  # a refused call leaves the caller's pointer alone

    def _continuous_states(self, inst: Instance):
        """The instance's states, read through fmi2GetReal where the mode allows it (None otherwise)."""
        if inst.mode not in GET:
            return None
        values = (ctypes.c_double * len(self.layout.states))()
        vrs = _array(ctypes.c_uint, self.layout.states)
        if self.api("fmi2GetReal", inst.component, vrs, len(vrs), values) != OK:
            return None
        return tuple(values)

    @precondition(lambda self: self.live)
    @rule(data=st.data())
    def set_state(self, data):
        inst = self.pick(data)
        pointer = self.state_pointer(data, inst)
        snapshot = inst.states.get(pointer)
        if self.call(inst, "fmi2SetFMUstate", pointer, valid=snapshot is not None) == OK:
            inst.mode, inst.time, inst.tame = snapshot.mode, snapshot.time, snapshot.tame
            if snapshot.states is not None:
                assert self._continuous_states(inst) == snapshot.states, "a restored state differs"

    @precondition(lambda self: self.live)
    @rule(data=st.data())
    def free_state(self, data):
        inst = self.pick(data)
        pointer = self.state_pointer(data, inst)
        state = ctypes.c_void_p(pointer)
        valid = pointer is None or pointer in inst.states
        if self.call(inst, "fmi2FreeFMUstate", ctypes.byref(state), valid=valid) == OK:
            inst.states.pop(pointer, None)
            assert state.value is None

    @precondition(lambda self: self.live)
    @rule(data=st.data())
    def serialize_state(self, data):
        inst = self.pick(data)
        pointer = self.state_pointer(data, inst)
        size = ctypes.c_size_t()
        valid = pointer in inst.states
        if self.call(inst, "fmi2SerializedFMUstateSize", pointer, ctypes.byref(size), valid=valid) != OK:
            return
        buffer = ctypes.create_string_buffer(size.value)
        if self.call(inst, "fmi2SerializeFMUstate", pointer, buffer, size.value) == OK:
            self.blobs.append(Blob(buffer.raw, inst.states[pointer]))

    @precondition(lambda self: self.live and self.blobs)
    @rule(data=st.data(), damage=st.sampled_from(["none", "bit", "truncate", "extend"]))
    def deserialize_state(self, data, damage):
        inst = self.pick(data)
        blob = data.draw(st.sampled_from(self.blobs), label="blob")
        raw = bytearray(blob.data)
        if damage == "bit":  # one flipped bit: a mode stays a mode or becomes invalid, never another one
            bit = data.draw(st.integers(0, 8 * len(raw) - 1), label="bit")
            raw[bit // 8] ^= 1 << (bit % 8)
        elif damage == "truncate":
            raw = raw[: data.draw(st.integers(0, len(raw) - 1), label="length")]
        elif damage == "extend":
            raw += b"\0"
        pointer = self.state_pointer(data, inst)
        state = ctypes.c_void_p(pointer)
        target_ok = pointer is None or pointer in inst.states
        compatible = blob.snapshot.mode in MODES[inst.kind]
        if damage in ("truncate", "extend") or not target_ok or (damage == "none" and not compatible):
            valid = False
        elif damage == "bit":
            valid = None  # a flipped bit in a value can leave a valid state
        else:
            valid = True
        buffer = ctypes.create_string_buffer(bytes(raw), max(len(raw), 1))
        if (
            self.call(inst, "fmi2DeSerializeFMUstate", buffer, len(raw), ctypes.byref(state), valid=valid)
            == OK
        ):
            snapshot = blob.snapshot
            if damage == "bit":
                # unknown values, maybe another time; a mode bit flip is always refused, so the mode stands
                snapshot = replace(snapshot, tame=False, states=None, time=math.nan)
            inst.states[state.value] = snapshot

    # -- pointers the FMU did not make or has freed ---------------------------------------------------

    @precondition(lambda self: self.freed)
    @rule(
        data=st.data(),
        function=st.sampled_from(["fmi2DoStep", "fmi2GetReal", "fmi2Reset", "fmi2SetupExperiment", "free"]),
    )
    def call_a_freed_or_foreign_pointer(self, data, function):
        targets = self.freed + [ctypes.addressof(self.foreign), None, 1, 2**48 + 8]
        component = data.draw(st.sampled_from(targets), label="pointer")
        if component in [inst.component for inst in self.live]:
            return  # the allocator gave a freed instance's memory to a new one: that pointer is live again
        counts = [len(inst.log.records) for inst in self.live]
        args = {
            "fmi2DoStep": (0.0, 1e-3, 1),
            "fmi2GetReal": (_array(ctypes.c_uint, [0]), 1, (ctypes.c_double * 1)()),
            "fmi2Reset": (),
            "fmi2SetupExperiment": (0, 0.0, 0.0, 0, 0.0),
        }
        if function == "fmi2SetupExperiment" and self.api.version == 3:
            function = "fmi2EnterInitializationMode"  # takes the setup in FMI 3.0
        if function == "free":
            self.api("fmi2FreeInstance", component)
        else:
            setup = args.get(function, (0, 0.0, 0.0, 0, 0.0))
            assert self.api(function, component, *setup) == ERROR
        assert [len(inst.log.records) for inst in self.live] == counts  # no live instance was touched
        assert self.foreign.raw == bytes(len(self.foreign))

    @invariant()
    def no_fatal_messages(self):
        for inst in getattr(self, "live", []):
            assert all(r.status in ("OK", "WARNING", "DISCARD", "ERROR") for r in inst.log.records)

    def teardown(self):
        for inst in getattr(self, "live", []):
            self.api("fmi2FreeInstance", inst.component)


def main(argv: list[str]) -> None:
    path, examples, steps = argv[1], int(argv[2]), int(argv[3])
    from hypothesis.stateful import run_state_machine_as_test

    with LoadedFmu(path) as fmu:
        FmiCalls.fmu = fmu
        FmiCalls.api = Api(fmu)
        FmiCalls.layout = Layout(fmu)
        FmiCalls.reference = reference_runs(fmu, FmiCalls.api)
        run_state_machine_as_test(
            FmiCalls,
            settings=settings(
                max_examples=examples,
                stateful_step_count=steps,
                deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
            ),
        )
    print(json.dumps({"examples": examples, "steps": steps, "outcomes": dict(sorted(OUTCOMES.items()))}))


if __name__ == "__main__":
    main(sys.argv)
