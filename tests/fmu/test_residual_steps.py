"""Steps that are not whole multiples of the controller's SNS step, and steps too small to advance time, on
the plant and the controller FMU in both FMI versions (issue 28, items 2 and 3).

A master that accumulates time (OMSimulator) ends a 10 s run with a 1e-13 s step and a 60 s run with
5e-11 s. The controller takes such a step as a partial SNS sub-step (docs/ssp.md, "Stepping"): checked here
against the numpy path of the Python SNS stepped by the same rule. The plant integrates any step; checked
against its own derivative. A step with t + h == t is a no-op returning OK (docs/plant.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi2 import fmi2LastSuccessfulTime

from fmu.runtime import LoadedFmu
from pipeline.cosim.controller_fmu import VOLTAGE_SUFFIX
from pipeline.cosim.master import ClosedLoop
from pipeline.study.experiment import load_experiment
from pipeline.study.signals import PLANT_OUTPUTS, input_map
from tests.fmu.helpers import get_values, initialize, set_values

SNS_STEP_S = load_experiment("fsa").simulation.sns_step_ms / 1000.0
#: the residual steps: from below one ulp of t = 10 ms ... to half the SNS step
RESIDUALS_S = [1e-15, 1e-13, 5e-11, 1e-9, 1e-7, 1e-5, 0.5 * SNS_STEP_S]
#: the FMU and numpy evaluate the same equations in another order (test_controller.py's tolerance)
NEURON_TOL_MV = 1e-9
H = 1e-3
INPUTS = {"ankle_angle": 0.03, "tension_cw": 400.0, "tension_ccw": 20.0}


@pytest.fixture(scope="module")
def plants(plant_fmus):
    loaded = {v: LoadedFmu(p) for v, p in plant_fmus.items()}
    yield loaded
    for fmu in loaded.values():
        fmu.close()


@pytest.fixture(scope="module")
def network(plant_fmu):
    """The Python SNS of the controller (the fsa experiment's design) and its input currents for INPUTS."""
    with ClosedLoop(plant_fmu, load_experiment("fsa")) as loop:
        net, design = loop.network, loop.design
        params = net.parameters(net.spec.free_parameter_defaults())
    y = np.zeros((1, len(PLANT_OUTPUTS)))
    for name, value in INPUTS.items():
        y[0, PLANT_OUTPUTS.index(name)] = value
    return net, params, input_map(design).currents(y)


def step(fmu: LoadedFmu, s, t: float, h: float) -> float:
    """One doStep; the FMU's time after it (lastSuccessfulTime). fmpy raises on a status above Warning."""
    if fmu.fmi_version == 2:
        s.doStep(t, h)
        return s.getRealStatus(fmi2LastSuccessfulTime)
    return s.doStep(t, h)[3]


def _controller_after_whole_steps(fmu, net, n=10):
    names = [n_.name + VOLTAGE_SUFFIX for n_ in net.spec.neurons]
    s = initialize(fmu, fmu.instantiate())
    set_values(fmu, s, INPUTS)
    t = 0.0
    for _ in range(n):
        t_next = step(fmu, s, t, H)
        assert t_next == t + H
        t = t_next
    return s, names, t


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("residual", RESIDUALS_S, ids=lambda r: f"{r:.0e}")
def test_the_controller_takes_a_residual_step_as_a_partial_sns_step(controllers, network, version, residual):
    fmu = controllers[version]
    net, params, currents = network
    s, names, t = _controller_after_whole_steps(fmu, net)
    before = np.array([get_values(fmu, s, names)])
    assert step(fmu, s, t, residual) == t + residual  # taken, not discarded
    after = np.array(get_values(fmu, s, names))
    expected = net.step(before, currents, params, dt=residual * 1000.0)[0]
    np.testing.assert_allclose(after, expected, rtol=0, atol=NEURON_TOL_MV)
    # teeth: the network is moving, and a residual step moves it by about its rate times the step
    rate = (net.step(before, currents, params, dt=1e-6)[0] - before[0]) / 1e-6  # mV per ms
    assert np.abs(rate).max() > 1e-3
    if residual <= 1e-5:  # (over longer steps the network's ms time constants bend the line)
        np.testing.assert_allclose(after - before[0], rate * residual * 1000.0, rtol=0.05, atol=1e-12)
    else:
        assert np.abs(after - before[0]).max() > 1e-3
    # the run goes on with whole steps from the new time
    assert step(fmu, s, t + residual, H) == t + residual + H
    s.terminate()
    s.freeInstance()


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("multiple", [1.3, 2.75, 0.999])
def test_a_step_that_is_not_a_multiple_is_whole_sns_steps_and_then_the_partial_rest(
    controllers, network, version, multiple
):
    fmu = controllers[version]
    net, params, currents = network
    s, names, t = _controller_after_whole_steps(fmu, net, n=3)
    V = np.array([get_values(fmu, s, names)])
    h = multiple * SNS_STEP_S
    assert step(fmu, s, t, h) == t + h
    h_ms, dt = h * 1000.0, SNS_STEP_S * 1000.0
    full = math.floor(h_ms / dt)
    for _ in range(full):
        V = net.step(V, currents, params, dt=dt)
    V = net.step(V, currents, params, dt=h_ms - full * dt)
    np.testing.assert_allclose(get_values(fmu, s, names), V[0], rtol=0, atol=NEURON_TOL_MV)
    s.freeInstance()


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("residual", RESIDUALS_S, ids=lambda r: f"{r:.0e}")
def test_the_plant_takes_a_residual_step(plants, version, residual):
    fmu = plants[version]
    s = initialize(fmu, fmu.instantiate(), values={"body.angle": 0.05})
    set_values(fmu, s, {"motor_v_cw": -52.0, "motor_v_ccw": -57.0})
    t = 0.0
    for _ in range(10):
        t = step(fmu, s, t, H)
    names = ["body.angle", "muscle_cw.internal_tension"]
    before = np.array(get_values(fmu, s, names))
    rate = np.array(get_values(fmu, s, ["der(body.angle)", "der(muscle_cw.internal_tension)"]))
    assert np.abs(rate).min() > 1e-3  # the states move: the comparison has teeth
    assert step(fmu, s, t, residual) == t + residual
    after = np.array(get_values(fmu, s, names))
    # the change is the derivative times the step, up to the curvature over the step and the states' rounding
    np.testing.assert_allclose(after - before, rate * residual, rtol=1e-2, atol=4 * np.spacing(before).max())
    assert step(fmu, s, t + residual, H) == t + residual + H
    s.terminate()
    s.freeInstance()


@pytest.fixture(params=["plant", "controller"])
def any_fmu(request, plants, controllers):
    return {"plant": plants, "controller": controllers}[request.param]


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize(("start", "tiny"), [(1.0, 1e-300), (1e-3, 1e-20), (1e17, 1.0)])
def test_a_step_too_small_to_advance_time_is_a_no_op_that_returns_ok(any_fmu, version, start, tiny):
    fmu = any_fmu[version]
    assert start + tiny == start
    s = fmu.instantiate(logging_on=True)
    s.setDebugLogging(True, ["logCalls"])
    if fmu.fmi_version == 2:
        s.setupExperiment(startTime=start)
        s.enterInitializationMode()
    else:
        s.enterInitializationMode(startTime=start)
    s.exitInitializationMode()
    names = fmu.names("output")
    before = get_values(fmu, s, names)
    assert step(fmu, s, start, tiny) == start  # OK (fmpy raises on Discard and Error), time unchanged
    assert get_values(fmu, s, names) == before
    assert any("does not advance time" in r.message and "no-op" in r.message for r in s.message_log.records)
    # the instance lives on: the next step is an ordinary one (at 1e17 s, where 1 ms is itself below the
    # resolution of time, a status query stands for it)
    if start + H > start:
        assert step(fmu, s, start, H) == start + H
    elif fmu.fmi_version == 2:
        assert s.getRealStatus(fmi2LastSuccessfulTime) == start
    assert all(map(math.isfinite, get_values(fmu, s, names)))
    s.terminate()
    s.freeInstance()


@pytest.mark.parametrize("version", [2, 3])
def test_a_tiny_step_at_t_0_advances_time_and_is_taken(any_fmu, version):
    """At t = 0, 1e-300 s does advance time (0 + 1e-300 > 0): it is a real step, and taken."""
    fmu = any_fmu[version]
    s = initialize(fmu, fmu.instantiate())
    assert step(fmu, s, 0.0, 1e-300) == 1e-300
    assert all(map(math.isfinite, get_values(fmu, s, fmu.names("output"))))
    s.freeInstance()
