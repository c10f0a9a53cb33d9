"""The FMI 3.0 FMUs: the same plant as the FMI 2.0 ones, through FMI 3.0's own API and state machine."""

from __future__ import annotations

import ctypes
import math
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from fmu.accuracy import reference_case, simulate_reference_case
from fmu.check import exported_symbols
from fmu.runtime import LoadedFmu, MessageLog
from tests.fmu.helpers import ERROR, expect_error, initialize, set_values


@pytest.fixture(scope="module")
def plant3(plant_fmus):
    with LoadedFmu(plant_fmus[3]) as fmu:
        yield fmu


def test_both_fmi3_plants_validate_and_export_fmi3_functions_only(plant_fmus, driven_plant_fmus):
    for path in (plant_fmus[3], driven_plant_fmus[3]):
        assert validate_fmu(str(path)) == [], path
        symbols = exported_symbols(path)
        assert [s for s in symbols if not s.startswith("fmi3")] == []
        # every function of the standard is there, the ones the FMU does not support included
        assert {
            "fmi3DoStep",
            "fmi3GetAdjointDerivative",
            "fmi3ActivateModelPartition",
            "fmi3GetClock",
        } <= set(symbols)


def test_the_fmi3_description_declares_both_interfaces_with_states_and_derivatives(plant_fmus):
    with zipfile.ZipFile(plant_fmus[3]) as archive:
        names = set(archive.namelist())
        root = ET.fromstring(archive.read("modelDescription.xml"))
    assert root.get("fmiVersion") == "3.0" and root.get("instantiationToken")
    both = {
        "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true",
        "providesDirectionalDerivatives": "true",
        "providesAdjointDerivatives": "true",
    }
    me, cs = root.find("ModelExchange").attrib, root.find("CoSimulation").attrib
    assert both.items() <= me.items() and both.items() <= cs.items()
    assert me["needsCompletedIntegratorStep"] == "false"
    assert {
        "canHandleVariableCommunicationStepSize": "true",
        "providesIntermediateUpdate": "false",
        "hasEventMode": "false",
    }.items() <= cs.items()
    assert {
        "binaries/x86_64-linux/BlockPerson.so",
        "sources/buildDescription.xml",
        "sources/fmi3_functions.c",
    } <= names
    assert "sources/fmi2_functions.c" not in names


@pytest.mark.parametrize("plant", ["plant_fmus", "driven_plant_fmus"])
def test_the_fmi3_variables_are_the_fmi2_variables_plus_time(plant, request):
    fmus = request.getfixturevalue(plant)
    v2 = read_model_description(str(fmus[2])).modelVariables
    v3 = read_model_description(str(fmus[3])).modelVariables
    types = {"Real": "Float64", "Integer": "Int32"}
    attributes = (
        "name",
        "valueReference",
        "causality",
        "variability",
        "initial",
        "unit",
        "displayUnit",
        "start",
        "min",
        "max",
        "nominal",
        "description",
    )
    assert [tuple(getattr(v, a) for a in attributes) for v in v2] == [
        tuple(getattr(v, a) for a in attributes) for v in v3[:-1]
    ]
    assert [types[v.type] for v in v2] == [v.type for v in v3[:-1]]
    time = v3[-1]
    assert (time.name, time.causality, time.unit, time.valueReference) == (
        "time",
        "independent",
        "s",
        len(v2),
    )
    # FMI 3.0 points from a derivative to its state by value reference, FMI 2.0 by index
    states3 = {v.name: v.derivative.name for v in v3 if v.derivative is not None}
    assert states3 == {v.name: v.derivative.name for v in v2 if v.derivative is not None}


def test_the_fmi3_model_structure_is_the_fmi2_one(plant_fmus):
    md2, md3 = (read_model_description(str(plant_fmus[v])) for v in (2, 3))

    def structure(md):
        # FMI 3.0's initial unknowns also list the independent variable, which FMI 2.0 has no variable for
        return [
            [
                (u.variable.name, sorted(d.name for d in (u.dependencies or []) if d.name != "time"))
                for u in group
            ]
            for group in (md.outputs, md.derivatives, md.initialUnknowns)
        ]

    assert structure(md2) == structure(md3)
    on_time = {u.variable.name for u in md3.initialUnknowns if "time" in {d.name for d in u.dependencies}}
    assert "platform_angle" in on_time and "body_angle" not in on_time


def test_co_simulation_is_bit_identical_to_fmi2(plant_fmus):
    signal, _ = reference_case()
    options = dict(stop_time=5.0, output_interval=0.01, input=signal, relative_tolerance=1e-6)
    cs2, cs3 = (simulate_fmu(str(plant_fmus[v]), fmi_type="CoSimulation", **options) for v in (2, 3))
    for name in cs2.dtype.names:
        np.testing.assert_array_equal(cs3[name], cs2[name], err_msg=name)


def test_model_exchange_matches_fmi2_and_co_simulation(plant_fmus):
    # constant inputs: fmpy interpolates input signals in model exchange but holds them in co-simulation
    options = dict(
        stop_time=5.0,
        output_interval=0.01,
        relative_tolerance=1e-8,
        start_values={"motor_v_cw": -52.0, "motor_v_ccw": -56.0, "platform.amplitude": 0.03},
        output=["body_angle", "tension_cw", "tension_ccw", "ankle_torque"],
    )
    me2, me3 = (simulate_fmu(str(plant_fmus[v]), fmi_type="ModelExchange", **options) for v in (2, 3))
    cs3 = simulate_fmu(str(plant_fmus[3]), fmi_type="CoSimulation", **options)
    for name in options["output"]:
        # the same equations through fmpy's CVODE: identical
        np.testing.assert_array_equal(me3[name], me2[name], err_msg=name)
        # two integrators at tolerance 1e-8: 1e-4 relative plus 1e-5 of the peak, as for FMI 2.0
        peak = np.max(np.abs(me3[name]))
        assert np.all(np.abs(cs3[name] - me3[name]) <= 1e-4 * np.abs(me3[name]) + 1e-5 * peak), name


def test_fmi3_reproduces_the_shipped_cvodes_reference(plant_fmus):
    _, reference = reference_case()
    result = simulate_reference_case(plant_fmus[3], 1e-8)
    for name in reference:
        if name != "time":
            peak = np.max(np.abs(reference[name]))
            assert (
                np.max(np.abs(result[name] - reference[name]))
                <= 1e-4 * peak + 1e-4 * np.abs(reference[name]).max()
            )


def _run(fmu, s, t0, n, h=0.01):
    t = t0
    for _ in range(n):
        s.doStep(t, h)
        t += h
    return t


def _outputs(fmu, s):
    return np.array(s.getFloat64([fmu.vr[n] for n in fmu.names("output")]))


def test_fmu_states_round_trip_and_serialize_into_another_instance_bit_exactly(plant3):
    a = initialize(plant3, plant3.instantiate())
    set_values(plant3, a, {"motor_v_cw": -52.0, "motor_v_ccw": -57.0})
    t = _run(plant3, a, 0.0, 40)
    saved = a.getFMUState()
    blob = a.serializeFMUState(saved)
    _run(plant3, a, t, 40)
    first = _outputs(plant3, a)
    a.setFMUState(saved)
    _run(plant3, a, t, 40)
    assert np.array_equal(_outputs(plant3, a), first)
    b = initialize(plant3, plant3.instantiate(name="other"), values={"body.mass": 70.0})
    b.setFMUState(b.deserializeFMUState(blob))
    _run(plant3, b, t, 40)
    assert np.array_equal(_outputs(plant3, b), first)
    damaged = bytearray(blob)
    damaged[0] ^= 0xFF
    expect_error(lambda: b.deserializeFMUState(bytes(damaged)), b.message_log, "not a serialized state")
    a.freeFMUState(saved)
    for s in (a, b):
        s.freeInstance()


def _model_exchange(fmu):
    me = initialize(fmu, fmu.instantiate("ModelExchange"))
    me.updateDiscreteStates()
    me.enterContinuousTimeMode()
    return me


def test_directional_and_adjoint_derivatives_match_finite_differences(plant3):
    me = _model_exchange(plant3)
    states = [
        "body.angle",
        "body.angular_velocity",
        "muscle_cw.internal_tension",
        "muscle_ccw.internal_tension",
    ]
    inputs = ["motor_v_cw", "motor_v_ccw"]
    observed = ["ankle_torque", "length_cw", "tension_ccw"]
    x0, u0 = np.array([0.05, -0.2, 600.0, 40.0]), np.array([-53.0, -55.0])
    me.setTime(1.3)

    def evaluate(point):
        x = np.ascontiguousarray(point[:4])
        me.setContinuousStates(x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), 4)
        me.setFloat64([plant3.vr[n] for n in inputs], list(point[4:]))
        dx = np.zeros(4)
        me.getContinuousStateDerivatives(dx.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), 4)
        return np.concatenate([dx, me.getFloat64([plant3.vr[n] for n in observed])])

    point = np.concatenate([x0, u0])
    unknowns = [plant3.vr[f"der({n})"] for n in states] + [plant3.vr[n] for n in observed]
    knowns = [plant3.vr[n] for n in states + inputs]
    columns = []
    for j in range(len(knowns)):
        step = 1e-6 * max(1.0, abs(point[j]))
        plus, minus = point.copy(), point.copy()
        plus[j] += step
        minus[j] -= step
        columns.append((evaluate(plus) - evaluate(minus)) / (2 * step))
    numeric = np.column_stack(columns)
    evaluate(point)
    directional = np.column_stack(
        [
            me.getDirectionalDerivative(unknowns, knowns, list(np.eye(len(knowns))[j]))
            for j in range(len(knowns))
        ]
    )
    adjoint = np.vstack(
        [
            me.getAdjointDerivative(
                unknowns, knowns, list(np.eye(len(unknowns))[i]), nSensitivity=len(knowns)
            )
            for i in range(len(unknowns))
        ]
    )
    scale = 1e-6 * (1 + np.abs(numeric).max())
    np.testing.assert_allclose(directional, numeric, rtol=1e-5, atol=scale)
    np.testing.assert_array_equal(adjoint, directional)  # the same Jacobian, transposed
    me.freeInstance()


def test_calls_the_fmi3_state_machine_forbids_are_refused(plant3):
    s = plant3.instantiate()
    expect_error(lambda: s.doStep(0.0, 0.01), s.message_log, "fmi3DoStep is not allowed in Instantiated")
    s.reset()
    initialize(plant3, s)
    expect_error(s.enterStepMode, s.message_log, "fmi3EnterStepMode is not allowed in Step Mode")
    # after an error only reset, free and the FMU-state functions remain
    expect_error(lambda: s.getFloat64([0]), s.message_log, "fmi3GetFloat64 is not allowed in the error state")
    s.reset()
    initialize(plant3, s)
    s.doStep(0.0, 0.01)
    s.freeInstance()


@pytest.mark.parametrize(
    ("call", "fragment"),
    [
        (lambda s, vr: s.doStep(0.5, 0.01), "does not match the FMU's time"),
        (lambda s, vr: s.doStep(0.0, -0.01), "must be > 0"),
        (lambda s, vr: s.setFloat64([vr["motor_v_cw"]], [math.nan]), "is not finite"),
        (lambda s, vr: s.setFloat64([vr["body.mass"]], [70.0]), "can only be set before initialization"),
        (lambda s, vr: s.setFloat64([vr["time"]], [1.0]), "'time' is computed by the FMU"),
        (lambda s, vr: s.getFloat64([10_000]), "unknown value reference 10000"),
        (lambda s, vr: s.getInt32([vr["body.mass"]]), "is a Real (Float64) variable"),
        (lambda s, vr: s.getBoolean([vr["body.mass"]]), "this FMU has none"),
        (lambda s, vr: s.getOutputDerivatives([vr["body_angle"]], [1]), "maxOutputDerivativeOrder = 0"),
        (
            lambda s, vr: s.enterEventMode(),
            "fmi3EnterEventMode is not a function of a co-simulation instance",
        ),
    ],
)
def test_bad_fmi3_calls_are_refused_with_a_logged_reason(plant3, call, fragment):
    s = initialize(plant3, plant3.instantiate())
    expect_error(lambda: call(s, plant3.vr), s.message_log, fragment)
    s.freeInstance()


def test_the_time_variable_is_the_fmus_time(plant3):
    s = initialize(plant3, plant3.instantiate())
    _run(plant3, s, 0.0, 3, h=0.25)
    assert s.getFloat64([plant3.vr["time"]]) == [0.75]
    _, _, _, last = s.doStep(0.75, 0.25)
    assert last == 1.0
    s.freeInstance()


def test_instantiation_refuses_event_mode_and_a_wrong_token(plant3):
    log = MessageLog()
    slave = FMU3Slave(
        guid=plant3.guid, unzipDirectory=plant3._dir, modelIdentifier="BlockPerson", instanceName="events"
    )
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate(eventModeUsed=True, logMessage=log.fmi3_callback)
    assert "this FMU has no event mode (hasEventMode = false)" in log.last("ERROR")
    wrong = FMU3Slave(
        guid="{00000000-0000-0000-0000-000000000000}",
        unzipDirectory=plant3._dir,
        modelIdentifier="BlockPerson",
        instanceName="wrong",
    )
    with pytest.raises(Exception, match="Failed to instantiate"):
        wrong.instantiate(logMessage=log.fmi3_callback)
    assert "does not match this FMU's GUID" in log.last("ERROR")


def test_a_freed_instance_is_refused_without_being_read(plant3):
    anchor = plant3.instantiate(name="anchor")  # keeps the binary loaded
    s = initialize(plant3, plant3.instantiate())
    component = s.component
    s.fmi3FreeInstance(component)
    records = len(s.message_log.records)
    for call in (
        lambda: s.fmi3Reset(component),
        lambda: s.fmi3Terminate(component),
        lambda: s.fmi3EnterInitializationMode(component, False, 0.0, 0.0, False, 0.0),
    ):
        with pytest.raises(FMICallException) as error:
            call()
        assert error.value.status == ERROR
    s.fmi3FreeInstance(component)  # a second free returns quietly
    assert len(s.message_log.records) == records
    anchor.freeInstance()
