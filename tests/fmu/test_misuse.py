"""Misuse the FMI API beyond the bad calls of test_fmi_api.py: freed and foreign pointers, FMU states that
belong to another instance or were forged, out-of-range setup values, model-exchange calls, status
queries. Each is refused with a defined status and, when there is an instance to log to, its reason.

test_memory.py runs the same kinds of calls under valgrind and the sanitizers, which prove that a refused
pointer is never dereferenced; here we check statuses and messages. The tests that take `target` run on the
plant FMU and on the SNS controller FMU (tests/fmu/conftest.py), the model-exchange ones on the plant (the
controller has no model-exchange interface)."""

from __future__ import annotations

import ctypes
import math
import struct

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2DoStepStatus, fmi2FMUstate, fmi2LastSuccessfulTime, fmi2PendingStatus

from fmu.runtime import MessageLog
from tests.fmu.helpers import FMI2_ERROR, expect_error, raw_call, started

FMI2_DISCARD = 2


def _double_p(array: np.ndarray):
    return array.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def _status_of(call) -> int:
    """The status of a call through fmpy's low-level API (which raises for anything worse than a warning)."""
    try:
        call()
    except FMICallException as error:
        return error.status
    return 0


def test_calls_with_a_freed_instance_return_an_error(target):
    fmu = target.fmu
    anchor = fmu.instantiate(name="anchor")  # keeps the binary loaded: fmpy's freeInstance dlcloses it
    s = started(fmu)
    component = s.component
    s.fmi2FreeInstance(component)  # the low-level call: the library stays loaded
    records = len(s.message_log.records)
    vr = (ctypes.c_uint * 1)(fmu.vr[target.output])
    value = (ctypes.c_double * 1)()
    state = fmi2FMUstate()
    calls = [
        lambda: s.fmi2DoStep(component, 0.0, 0.01, 1),
        lambda: s.fmi2GetReal(component, vr, 1, value),
        lambda: s.fmi2SetReal(component, vr, 1, value),
        lambda: s.fmi2Reset(component),
        lambda: s.fmi2Terminate(component),
        lambda: s.fmi2GetFMUstate(component, ctypes.byref(state)),
        lambda: s.fmi2SetupExperiment(component, 0, 0.0, 0.0, 0, 0.0),
        lambda: s.fmi2CancelStep(component),
        lambda: s.fmi2GetStatus(component, fmi2DoStepStatus, ctypes.byref(ctypes.c_int())),
    ]
    for call in calls:
        assert _status_of(call) == FMI2_ERROR
    s.fmi2FreeInstance(component)  # a second free returns quietly
    assert state.value is None
    # the freed instance has no logger any more, and nothing was sent to the one it had
    assert len(s.message_log.records) == records
    anchor.freeInstance()


def test_a_pointer_the_fmu_did_not_create_is_refused(target):
    s = started(target.fmu)
    foreign = ctypes.create_string_buffer(4096)  # holds bytes the FMU must never read
    component = ctypes.addressof(foreign)
    assert _status_of(lambda: s.fmi2DoStep(component, 0.0, 0.01, 1)) == FMI2_ERROR
    assert _status_of(lambda: s.fmi2EnterInitializationMode(None)) == FMI2_ERROR
    s.doStep(0.0, 0.01)  # the real instance is unaffected
    s.freeInstance()


def test_fmu_states_belong_to_the_instance_that_made_them(target):
    a, b = started(target.fmu), started(target.fmu)
    state = a.getFMUstate()
    expect_error(lambda: b.setFMUstate(state), b.message_log, "is not a state of this instance")
    b.reset()
    expect_error(lambda: b.freeFMUstate(state), b.message_log, "is not a state of this instance")
    b.reset()
    copy = fmi2FMUstate(state.value)
    a.freeFMUstate(state)
    assert state.value is None  # fmi2FreeFMUstate sets the caller's pointer to NULL
    # the same pointer again, now freed: refused, not freed twice
    expect_error(lambda: a.setFMUstate(copy), a.message_log, "is not a state of this instance")
    a.reset()
    expect_error(lambda: a.freeFMUstate(copy), a.message_log, "is not a state of this instance")
    a.reset()
    expect_error(lambda: a.serializeFMUstate(copy), a.message_log, "is not a state of this instance")
    a.reset()
    buffer = ctypes.create_string_buffer(512)
    reused = fmi2FMUstate(ctypes.addressof(buffer))  # "reuse" a state the FMU never made
    expect_error(
        lambda: a.fmi2GetFMUstate(a.component, ctypes.byref(reused)),
        a.message_log,
        "is not a state of this instance",
    )
    assert buffer.raw == bytes(512)  # and nothing was written into it
    a.freeInstance()
    b.freeInstance()


DISTINCT_PARAMETER = 61.234567  # values that occur once in a serialized state, to find their bytes
DISTINCT_STORED = 0.0123456789


@pytest.fixture()
def serialized(target):
    """(instance, bytes): a co-simulation instance after initialization, and its serialized state."""
    fmu = target.fmu
    s = fmu.instantiate()
    s.setupExperiment()
    s.setReal([fmu.vr[target.parameter], fmu.vr[target.stored]], [DISTINCT_PARAMETER, DISTINCT_STORED])
    s.enterInitializationMode()
    s.exitInitializationMode()
    blob = s.serializeFMUstate(s.getFMUstate())
    yield s, blob
    s.freeInstance()


def _replace_double(blob: bytes, old: float, new: float) -> bytes:
    packed = struct.pack("=d", old)
    assert blob.count(packed) == 1
    return blob.replace(packed, struct.pack("=d", new))


@pytest.mark.parametrize(
    ("forge", "fragment"),
    [
        (
            lambda b, g: _replace_double(b, DISTINCT_PARAMETER, -1.0),
            "parameter '{parameter}' = -1 is outside its range",
        ),
        (
            lambda b, g: _replace_double(b, DISTINCT_PARAMETER, math.nan),
            "parameter '{parameter}' = nan is outside",
        ),
        (lambda b, g: _replace_double(b, DISTINCT_STORED, math.inf), "'{stored}' = inf is not finite"),
        (lambda b, g: b.replace(g.encode(), g.encode()[:-5] + b"0000}"), "saved by an FMU with another GUID"),
        (lambda b, g: b[:-1], "bytes, expected"),
        (lambda b, g: b + b"\0", "bytes, expected"),
    ],
    ids=["negative-parameter", "nan-parameter", "infinite-value", "other-guid", "truncated", "too-long"],
)
def test_forged_serialized_states_are_refused_naming_what_is_wrong(target, serialized, forge, fragment):
    s, blob = serialized
    s.deSerializeFMUstate(blob)  # the genuine bytes are accepted
    fragment = fragment.format(parameter=target.parameter, stored=target.stored)
    expect_error(lambda: s.deSerializeFMUstate(forge(blob, target.fmu.guid)), s.message_log, fragment)


def test_a_model_exchange_state_is_refused_by_a_co_simulation_instance(plant):
    cs = started(plant)
    me = plant.instantiate("ModelExchange")
    me.setupExperiment()
    me.enterInitializationMode()
    me.exitInitializationMode()  # event mode, which a co-simulation instance has not
    blob = me.serializeFMUstate(me.getFMUstate())
    expect_error(
        lambda: cs.deSerializeFMUstate(blob), cs.message_log, "is not one of a co-simulation instance"
    )
    me.freeInstance()
    cs.freeInstance()


@pytest.mark.parametrize(
    ("setup", "fragment"),
    [
        (dict(tolerance=math.nan), "tolerance nan is outside (0, 1)"),
        (dict(tolerance=-1e-6), "tolerance -1e-06 is outside (0, 1)"),
        (dict(tolerance=1.0), "tolerance 1 is outside (0, 1)"),
        (dict(startTime=math.inf), "startTime inf is not finite"),
        (dict(startTime=1.0, stopTime=0.5), "stopTime 0.5 is before startTime 1"),
        (dict(stopTime=math.nan), "stopTime nan is before startTime 0"),
    ],
)
def test_bad_experiment_setups_are_refused(target, setup, fragment):
    s = target.fmu.instantiate()
    expect_error(lambda: s.setupExperiment(**setup), s.message_log, fragment)
    s.freeInstance()


@pytest.mark.parametrize(
    ("start", "step", "fragment"),
    [
        (1e308, 1e308, "leaves the finite doubles"),  # the end of the step overflows
        (0.0, math.inf, "must be finite"),
    ],
)
def test_steps_whose_end_is_not_finite_are_refused(target, start, step, fragment):
    # (a step with t + h == t, such as 1.0 at t = 1e17, is a no-op: test_residual_steps.py)
    s = target.fmu.instantiate()
    s.setupExperiment(startTime=start)
    s.enterInitializationMode()
    s.exitInitializationMode()
    expect_error(lambda: s.doStep(start, step), s.message_log, fragment)
    s.freeInstance()


def test_status_queries(target):
    s = started(target.fmu)
    s.doStep(0.0, 0.01)
    assert s.getStatus(fmi2DoStepStatus) == 0
    assert s.getRealStatus(fmi2LastSuccessfulTime) == 0.01
    for query, kind in [(s.getStatus, fmi2PendingStatus), (s.getIntegerStatus, fmi2DoStepStatus)]:
        with pytest.raises(FMICallException) as error:
            query(kind)
        assert error.value.status == FMI2_DISCARD
        assert "is not provided by this FMU" in s.message_log.last("DISCARD")
    expect_error(
        lambda: s.fmi2GetStatus(s.component, fmi2DoStepStatus, None), s.message_log, "argument value is NULL"
    )
    s.reset()
    expect_error(s.cancelStep, s.message_log, "never asynchronous")
    s.freeInstance()


def test_unknown_log_categories_and_instance_types_are_refused(target):
    s = target.fmu.instantiate()
    expect_error(lambda: s.setDebugLogging(True, ["logEverything"]), s.message_log, "unknown log category")
    s.freeInstance()
    log = MessageLog()
    instantiate = s.dll.fmi2Instantiate
    instantiate.restype = ctypes.c_void_p
    component = instantiate(b"x", 7, target.fmu.guid.encode(), b"", ctypes.byref(log.callbacks), 0, 0)
    assert component is None
    assert "unknown fmuType 7" in log.last("ERROR")


_DO_STEP = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]


def _model_exchange(plant):
    me = plant.instantiate("ModelExchange")
    me.setupExperiment()
    me.enterInitializationMode()
    me.exitInitializationMode()
    me.newDiscreteStates()
    me.enterContinuousTimeMode()
    return me


@pytest.mark.parametrize(
    ("call", "fragment"),
    [
        (lambda me, x: me.setContinuousStates(_double_p(x), 3), "nx = 3, this FMU has 4 states"),
        (lambda me, x: me.getDerivatives(_double_p(x), 5), "nx = 5, this FMU has 4 states"),
        (lambda me, x: me.setTime(math.nan), "time nan is not finite"),
        (lambda me, x: me.getEventIndicators(_double_p(x), 1), "has no event indicators"),
        (
            lambda me, x: raw_call(me, "fmi2DoStep", _DO_STEP, me.component, 0.0, 0.01, 1),
            "fmi2DoStep is not a function of a model-exchange instance",
        ),
    ],
)
def test_bad_model_exchange_calls_are_refused(plant, call, fragment):
    me = _model_exchange(plant)
    x = np.zeros(8)
    expect_error(lambda: call(me, x), me.message_log, fragment)
    me.freeInstance()


def test_model_exchange_functions_are_refused_by_a_co_simulation_instance(plant):
    s = plant.instantiate()
    s.setupExperiment()
    s.enterInitializationMode()  # a mode both interfaces have
    dx = np.zeros(4)
    expect_error(
        lambda: raw_call(
            s,
            "fmi2GetDerivatives",
            [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t],
            s.component,
            dx.ctypes.data,
            4,
        ),
        s.message_log,
        "fmi2GetDerivatives is not a function of a co-simulation instance",
    )
    assert not dx.any()
    s.freeInstance()


def test_non_finite_continuous_states_are_refused_and_change_nothing(plant):
    me = _model_exchange(plant)
    before = np.zeros(4)
    me.getContinuousStates(_double_p(before), 4)
    x = before.copy()
    x[2] = math.nan
    expect_error(
        lambda: me.setContinuousStates(_double_p(x), 4),
        me.message_log,
        "x[2] (muscle_cw.internal_tension) = nan is not finite",
    )
    after = np.zeros(4)
    me.getContinuousStates(_double_p(after), 4)  # allowed in the error state
    assert np.array_equal(before, after)
    me.freeInstance()


def test_directional_derivatives_refuse_bad_references_and_accept_repeated_ones(plant):
    me = _model_exchange(plant)
    der = [plant.vr[f"der({n})"] for n in ("body.angle", "body.angular_velocity")]
    known = [plant.vr["body.angle"]]
    many = der * 100  # more unknowns than the Jacobian has rows
    values = me.getDirectionalDerivative(many, known, [1.0])
    assert values == values[:2] * 100
    for unknowns, knowns, seed, fragment in [
        ([plant.vr["body.mass"]], known, [1.0], "is not a state derivative or an algebraic variable"),
        (der, [plant.vr["ankle_torque"]], [1.0], "is not a state or an input"),
        (der, known, [math.inf], "seed[0] = inf is not finite"),
    ]:
        expect_error(
            lambda u=unknowns, k=knowns, v=seed: me.getDirectionalDerivative(u, k, v),
            me.message_log,
            fragment,
        )
        me.reset()
        me.setupExperiment()
        me.enterInitializationMode()
    me.freeInstance()
