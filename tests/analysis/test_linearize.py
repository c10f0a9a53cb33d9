"""Linearization of plant and SNS: against finite differences, and against the small-amplitude response."""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import control
import numpy as np
import pytest

from analysis.frf.estimate import band_curve
from analysis.linearize import half_cycle_points, linearize
from analysis.protocol import VALIDATION_GAIN_DB, VALIDATION_PHASE_DEG, run_protocol, stimulus_of
from pipeline.cosim.master import ClosedLoop
from pipeline.study.experiment import load_experiment
from pipeline.study.protocol import Protocol
from pipeline.study.signals import PLANT_OUTPUTS

#: a motor-neuron idle of -56 mV (4 nA bias) gives the muscles enough force slope for a stable linear loop
BIASED = {"sum_bias_nA": 4.0}


def experiment(design=None):
    """The fsa experiment under the first reconstruction (motor neurons idling at rest, 1 nA/deg), whose
    numbers these tests measured, with `design` overrides."""
    x = load_experiment("fsa")
    return dataclasses.replace(x, reading="reconstruction_v1", design=dict(design or {}))


@pytest.fixture(scope="module")
def biased(plant_fmu):
    with ClosedLoop(plant_fmu, experiment(BIASED)) as loop:
        yield loop, linearize(loop)


def test_half_cycle_jacobians_equal_finite_differences_inside_their_pieces(biased):
    loop, lin = biased
    net = loop.network
    v_op = np.array([lin.operating_point["sns_voltages_mV"][n] for n in net.neuron_names])
    a_map, b_map = loop.input_map.A, loop.input_map.b
    y_op = np.array([lin.operating_point["plant_outputs"][n] for n in PLANT_OUTPUTS])
    i_op = a_map @ y_op + b_map
    params = net.parameters(None)
    free = net.spec.free_parameter_defaults()
    # points inside each half-cycle's pieces (1e-6 mV off every threshold); central differences with a
    # 1e-8 mV step then never straddle a kink, and use the numpy equations (not casadi)
    h = 1e-8
    numeric = []
    for v_side in half_cycle_points(net, v_op, free, nudge=1e-6):
        jac = np.empty((net.n_neurons, net.n_neurons))
        for j in range(net.n_neurons):
            dv = np.zeros(net.n_neurons)
            dv[j] = h
            plus = net.derivative((v_side + dv)[None, :], i_op[None, :], params)[0]
            minus = net.derivative((v_side - dv)[None, :], i_op[None, :], params)[0]
            jac[:, j] = (plus - minus) / (2 * h) * 1000.0  # per ms -> per s
        numeric.append(jac)
    # terms proportional to (V_post - E_s) at a shunting synapse scale with the offset: 1e-6 mV moves them
    # by ~2e-4 per s; the finite differences' rounding is of the same order
    for key, jac in zip(("A_ccw_active_per_s", "A_cw_active_per_s"), numeric, strict=True):
        np.testing.assert_allclose(lin.sns_matrices[key], jac, rtol=1e-3, atol=1e-3)
    # and the kinks matter: the CCW-active Jacobian differs from the CW-active one
    assert np.max(np.abs(numeric[0] - numeric[1])) > 1.0


@pytest.mark.parametrize("freq_hz", [0.1, 1.5])
def test_linear_sns_is_the_describing_function_of_the_nonlinear_network(biased, freq_hz):
    # the network alone, a small sinusoid on the theta_now current: the fundamental of each motor neuron
    loop, lin = biased
    net = loop.network
    a_map, b_map = loop.input_map.A, loop.input_map.b
    y_op = np.array([lin.operating_point["plant_outputs"][n] for n in PLANT_OUTPUTS])
    i_op = a_map @ y_op + b_map
    v_op = np.array([lin.operating_point["sns_voltages_mV"][n] for n in net.neuron_names])
    sns = control.ss(
        lin.sns_matrices["A_per_s"], lin.sns_matrices["B_per_s"][:, :1], lin.sns_matrices["C"], 0
    )
    amplitude, dt = 0.01, 2e-4  # nA (0.01 deg), s
    t = np.arange(0.0, 3.0 / freq_hz + 5.0, dt)
    current = np.tile(i_op, (t.size, 1))
    current[:, 0] += amplitude * np.sin(2 * np.pi * freq_hz * t)
    voltages = net.simulate(current[:-1], dt=dt * 1000, V0=v_op[None, :])[:, 0, :]
    linear = control.forced_response(sns, t, amplitude * np.sin(2 * np.pi * freq_hz * t), X0=0).outputs
    window = t > t[-1] - 2.0 / freq_hz
    basis = np.column_stack(
        [
            np.sin(2 * np.pi * freq_hz * t[window]),
            np.cos(2 * np.pi * freq_hz * t[window]),
            np.ones(window.sum()),
        ]
    )
    for j, name in enumerate(("Sum_ccw", "Sum_cw")):
        nonlinear = voltages[:, net.index(name)] - v_op[net.index(name)]
        c_nl = np.linalg.lstsq(basis, nonlinear[window], rcond=None)[0]
        c_lin = np.linalg.lstsq(basis, linear[j][window], rcond=None)[0]
        h_nl, h_lin = complex(c_nl[0], c_nl[1]), complex(c_lin[0], c_lin[1])
        assert abs(h_nl) == pytest.approx(abs(h_lin), rel=0.02), name
        assert abs(np.degrees(np.angle(h_nl / h_lin))) < 2.0, name


def test_plant_jacobian_equals_central_differences(biased, plant_fmu):
    loop, lin = biased
    from analysis.linearize import _parameter_values, _plant_model

    model = _plant_model()
    p = _parameter_values(model, loop)
    f = ca.Function(
        "f",
        [model.x, model.u],
        [ca.substitute(model.xdot, ca.vertcat(model.time, model.p), ca.vertcat(0, p))],
    )
    x_op = np.array([lin.operating_point["states"][n] for n in model.states])
    u_op = np.zeros(len(model.inputs))
    for name, value in lin.operating_point["motor_voltages_mV"].items():
        u_op[model.inputs.index(name)] = value
    for matrix, point, size in (("A", x_op, len(x_op)), ("B", u_op, len(u_op))):
        numeric = np.empty((len(x_op), size))
        for j in range(size):
            step = 1e-6 * max(1.0, abs(point[j]))
            d = np.zeros(size)
            d[j] = step
            args_p = (x_op + d, u_op) if matrix == "A" else (x_op, u_op + d)
            args_m = (x_op - d, u_op) if matrix == "A" else (x_op, u_op - d)
            numeric[:, j] = (np.array(f(*args_p)).ravel() - np.array(f(*args_m)).ravel()) / (2 * step)
        scale = np.abs(numeric).max()
        np.testing.assert_allclose(lin.plant_matrices[matrix], numeric, rtol=1e-5, atol=1e-7 * scale)


@pytest.fixture(scope="module")
def biased_protocol(biased, driven_plant_fmu):
    """Peterka's protocol (80-state PRTS, 6 cycles) on the biased design at 0.05, 0.5 and 1 deg p-p."""
    loop, _ = biased
    protocol = Protocol(states=80, amplitudes_deg=(0.05, 0.5, 1.0), cycles=6, human_amplitudes_deg=())
    free = loop.network.spec.free_parameter_defaults()
    return run_protocol(driven_plant_fmu, experiment(BIASED), free, protocol)


def test_upright_linearization_predicts_the_small_amplitude_response(biased, biased_protocol):
    """At 0.05 deg p-p the loop stays near upright: the half-cycle describing function at upright predicts
    the co-simulated PRTS response. Measured: within 0.6 dB and 2 deg in every band; the difference grows
    with frequency, where the closed loop feeds back the harmonics the rectifiers make."""
    _, lin = biased
    small = biased_protocol.conditions[0]
    assert small.condition.amplitude_deg == 0.05 and small.failure is None
    upright = band_curve(stimulus_of(small.condition), lin.frequency_response, "upright")
    ratio = upright.response / small.frf.response
    assert np.all(np.abs(20 * np.log10(np.abs(ratio))) < 1.0), 20 * np.log10(np.abs(ratio))
    assert np.all(np.abs(np.degrees(np.angle(ratio))) < 3.0), np.degrees(np.angle(ratio))
    assert np.all(small.frf.coherence > 0.95)


@pytest.mark.parametrize("amplitude", [0.5, 1.0])
def test_trajectory_linearization_predicts_the_empirical_frf_in_coherent_bands(biased_protocol, amplitude):
    """The acceptance criterion: in every band of coherence >= 0.9 the linearization about the visited
    trajectory and the co-simulated FRF agree within 2 dB and 15 deg (biased design, whose loop is
    quasi-linear at these amplitudes. Measured: 0.8 dB and 13 deg at most, in 11 and 10 bands. At 2 deg
    its loop leaves that regime, and so does the study's design at every amplitude: docs/analysis.md)."""
    result = next(c for c in biased_protocol.conditions if c.condition.amplitude_deg == amplitude)
    check = result.validation()
    assert check["checked_bands"] >= 8, check
    assert check["holds"], check["failed_bands"]
    coherent = result.frf.coherence >= 0.9
    ratio = result.linear.response[coherent] / result.frf.response[coherent]
    assert np.max(np.abs(20 * np.log10(np.abs(ratio)))) < VALIDATION_GAIN_DB
    assert np.max(np.abs(np.degrees(np.angle(ratio)))) < VALIDATION_PHASE_DEG
    assert result.max_ankle_deg < 7.0  # off the stop


def test_the_study_design_is_linearly_unstable_at_upright(plant_fmu):
    # motor neurons idling at rest: the sigmoid's slope there (about 6 N/mV) gives a restoring stiffness far
    # below m*g*h, so the linearized loop falls; the nonlinear loop balances on the steeper parts instead
    with ClosedLoop(plant_fmu, experiment()) as loop:
        lin = linearize(loop)
    assert lin.operating_point["motor_voltages_mV"]["motor_v_cw"] == pytest.approx(-60.0, abs=1e-6)
    assert np.max(lin.poles().real) > 0.5
    stiffness = -lin.plant_matrices["A"][1, 0] * loop.plant_constants.inertia_kg_m2  # passive part only
    assert stiffness < 0  # gravity wins in the plant alone (positive real pole without the controller)
    assert math.isfinite(stiffness)


def test_loop_margins_of_the_sns_loop_are_computed_or_explained_without_warnings(plant_fmu):
    """Before: {"error": "Array must not contain infs or NaNs"} and "invalid value encountered in subtract"
    (python-control converts the 60-state loop to transfer-function polynomials, which overflow)."""
    import warnings

    from analysis.frequency_step import upright_stability
    from pipeline.cosim.master import ClosedLoop
    from pipeline.study.experiment import load_experiment

    fsa = load_experiment("fsa")
    summaries = {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # motor neurons idling at rest (the study's choice: an unstable linear loop) and 4 mV above it
        for name, bias in (("at_rest", 0.0), ("raised", 4.0)):
            experiment = dataclasses.replace(fsa, design={**fsa.design, "sum_bias_nA": bias})
            with ClosedLoop(plant_fmu, experiment, 1) as loop:
                summaries[name] = upright_stability(loop, loop.network.spec.free_parameter_defaults())
    unstable = summaries["at_rest"]["loop_margins"]
    assert unstable["available"] is False and not summaries["at_rest"]["closed_loop_stable"]
    assert unstable["reason"].startswith("the loop is unstable at the operating point (closed-loop pole")
    margins = summaries["raised"]["loop_margins"]
    assert margins["available"] and margins["closed_loop_stable"]
    assert margins["gain_crossover_hz"] and all(0 < pm < 180 for pm in margins["phase_margins_deg"])
    assert 0 < margins["stability_margin"] < 1
    # the body's unstable pole: lowering the gain destabilizes (at 0 Hz), and so does raising it
    lower, *upper = margins["gain_margins"]
    assert margins["phase_crossover_hz"][0] == 0.0 and 0 < lower < 1 and upper and min(upper) > 1


def test_an_upright_point_with_a_shared_neuron_at_a_threshold_is_reported_not_linearized(plant_fmu):
    """The reweighting's conflict neuron belongs to both halves and is silent at upright, on its threshold:
    which side it takes depends on the signal, so the half-cycle linearization refuses it by name, and the
    frequency step records that instead of failing."""
    from analysis.frequency_step import upright_stability
    from analysis.linearize import NotLinearizable

    vestibular = {**BIASED, "vestibular_gain": 0.5, "reweighting_ratio": 0.5}
    with ClosedLoop(plant_fmu, experiment(vestibular)) as loop:
        with pytest.raises(NotLinearizable, match="conflict"):
            linearize(loop)
        upright = upright_stability(loop, None)
    assert upright["linearizable"] is False and "conflict" in upright["reason"]
    assert upright["closed_loop_stable"] is None
