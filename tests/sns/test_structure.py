"""The structure that human sway data need (pipeline.study.balance, BalanceDesign's structure options):
the study's network unchanged while they are off, and each option against its closed form — the delay
chain's operating point and lag (pipeline.sns.fsa.delay_chain), the slow torque path's time constant and
rectified net torque, the vestibular channel's input and the reweighting's division."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math

import numpy as np
import pytest

from pipeline.sns import fsa
from pipeline.sns.model import SpecError
from pipeline.sns.network import CompiledNetwork
from pipeline.study.balance import (
    STUDY_PSO,
    VESTIBULAR_INPUT,
    BalanceDesign,
    build_balance_network,
    small_signal_gains,
)
from pipeline.study.signals import PLANT_OUTPUTS, input_map

#: sha256 of the study's network (neurons, synapses, inputs, outputs) at the Hilts and the PSO values,
#: computed at commit 6bf450d, before the structure options existed
STUDY_NETWORK_SHA256 = {
    "hilts": "9ee702763f6b80ffade39d5e540df650e26734897904d6b80624ae1efe76c114",
    "pso": "0c27b9c1dcedb20e19380e41b84f17e639d5951688c22832a3eb48023f037f25",
}
ALL_ON = {"transport_delay_ms": 120.0, "slow_torque_tau_ms": 15000.0, "vestibular_gain": 1.0}


def _network_sha256(design: BalanceDesign) -> str:
    spec = build_balance_network(design)
    blob = json.dumps(
        [
            [dataclasses.asdict(n) for n in spec.neurons],
            [dataclasses.asdict(s) for s in spec.synapses],
            list(spec.inputs),
            dict(spec.outputs),
        ],
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()


@pytest.mark.parametrize("values", ["hilts", "pso"])
def test_with_every_option_off_the_network_is_the_studys_to_the_bit(values):
    free = {} if values == "hilts" else {"free_parameters": dict(STUDY_PSO)}
    assert _network_sha256(BalanceDesign(**free)) == STUDY_NETWORK_SHA256[values]
    assert BalanceDesign().structure == ()


def test_each_option_adds_its_own_neurons_and_nothing_else_changes_name():
    base = {n.name for n in build_balance_network(BalanceDesign()).neurons}
    added = {
        "transport_delay_ms": {f"transport{k}_{x}" for k in range(1, 5) for x in ("ccw", "cw")},
        "slow_torque_tau_ms": {"slowT_ccw", "slowT_cw"},
        "vestibular_gain": {VESTIBULAR_INPUT, "prop_ccw", "prop_cw", "vest_ccw", "vest_cw"},
    }
    for field, neurons in added.items():
        spec = build_balance_network(BalanceDesign(**{field: ALL_ON[field]}))
        assert {n.name for n in spec.neurons} == base | neurons
    spec = build_balance_network(BalanceDesign(vestibular_gain=1.0, reweighting_ratio=0.5))
    assert {n.name for n in spec.neurons} - base == added["vestibular_gain"] | {
        "conflict",
        "conf_ccw",
        "conf_cw",
    }


@pytest.mark.parametrize(
    ("field", "value", "expected"),
    [
        ("transport_delay_ms", -1.0, ">= 0"),
        ("transport_delay_stages", 2.5, "whole number"),
        ("slow_torque_gain", 0.0, "positive"),
        ("reweighting_ratio", 1.5, "(0, 1]"),
        ("vestibular_gain", -0.1, ">= 0"),
    ],
)
def test_bad_structure_values_are_refused_by_name(field, value, expected):
    with pytest.raises(SpecError, match=f"{field}.*{expected}" if "(" not in expected else field):
        BalanceDesign(**{field: value})


def test_the_closed_form_gains_refuse_a_network_with_structure():
    with pytest.raises(SpecError, match="transport_delay"):
        small_signal_gains(BalanceDesign(transport_delay_ms=100.0))


def _chain_network(chain: fsa.DelayChainDesign):
    b = fsa.NetworkBuilder()
    b.neuron("in", C_m=5.0, G_m=chain.G_m, E_r=-60.0)
    previous = "in"
    for k in range(chain.stages):
        b.neuron(f"s{k}", C_m=chain.C_m, G_m=chain.G_m, E_r=-60.0)
        b.synapse(previous, f"s{k}", chain.link)
        previous = f"s{k}"
    return CompiledNetwork(b.build(inputs=("in",), outputs={"out": previous}))


def test_a_delay_chain_passes_its_operating_point_through_every_stage():
    for operating in (0.0, 6.3, 12.0, fsa.R_MV):
        net = _chain_network(fsa.delay_chain(120.0, 4, operating_mV=operating))
        V = net.steady_state(np.array([[operating]]))  # G_m = 1: U_in = I
        np.testing.assert_allclose(V[0] + 60.0, operating, atol=1e-9)
    with pytest.raises(fsa.DesignError, match="operating point"):
        fsa.delay_chain(120.0, 4, operating_mV=25.0)
    with pytest.raises(fsa.DesignError, match="whole number"):
        fsa.delay_chain(120.0, 0)


def test_a_delay_chain_lags_by_its_closed_form_and_close_to_a_pure_delay():
    """A small sinusoid about the operating point U0: each stage is first order with time constant
    C_m / (G_m + g u0) and gain g dE G_m / (R (G_m + g u0)^2) (the FSA steady state's slope)."""
    U0, f, amplitude = 6.3, 1.0, 0.2
    chain = fsa.delay_chain(120.0, 4, operating_mV=U0)
    net = _chain_network(chain)
    dt = 0.1
    t = np.arange(0, 6000.0, dt)
    drive = U0 + amplitude * np.sin(2 * np.pi * f * t / 1000.0)
    V = net.steady_state(np.array([[U0]]))
    out = np.empty(len(t))
    for k, current in enumerate(drive):
        V = net.step(V, np.array([[current]]), dt=dt)
        out[k] = V[0, -1] + 60.0
    settled = t >= 3000.0
    basis = np.exp(-2j * np.pi * f * t[settled] / 1000.0)
    response = 2 * np.mean((out[settled] - out[settled].mean()) * basis)
    stimulus = 2 * np.mean((drive[settled] - drive[settled].mean()) * basis)
    G, g, dE, R = chain.G_m, chain.link.g_max, chain.link.delta_E, fsa.R_MV
    u0 = U0 / R
    w = 2 * np.pi * f / 1000.0
    stage = g * dE * G / (R * (G + g * u0) ** 2) / (1 + 1j * w * chain.C_m / (G + g * u0))
    expected = stage**chain.stages / (1 + 1j * w * 5.0)  # the input neuron: 5 ms
    assert abs(response / stimulus) == pytest.approx(abs(expected), rel=2e-3)
    assert math.degrees(np.angle(response / stimulus / expected)) == pytest.approx(0.0, abs=0.3)
    assert chain.phase_lag_deg(f, u0) == pytest.approx(math.degrees(np.angle(stage**chain.stages)), abs=1e-9)
    # four stages of 30 ms against a pure 120 ms delay: within 0.5 deg at 1 Hz, 4 deg at 2 Hz
    assert chain.phase_lag_deg(1.0) == pytest.approx(-360 * 1.0 * 0.120, abs=0.6)
    assert chain.phase_lag_deg(2.0) == pytest.approx(-360 * 2.0 * 0.120, abs=4.0)


def test_the_motor_outputs_are_the_delay_chains_last_neurons():
    spec = build_balance_network(BalanceDesign(transport_delay_ms=120.0, transport_delay_stages=3))
    assert dict(spec.outputs) == {"motor_cw": "transport3_ccw", "motor_ccw": "transport3_cw"}
    C = {n.name: n.C_m for n in spec.neurons}
    assert C["transport1_ccw"] == C["transport3_cw"] == pytest.approx(40.0)


def _design(**structure) -> BalanceDesign:
    return BalanceDesign(tension_gain_nA_per_N=0.01, free_parameters=dict(STUDY_PSO), **structure)


def test_the_slow_torque_path_senses_the_rectified_net_torque_with_its_time_constant():
    d = _design(slow_torque_tau_ms=15000.0)
    net = CompiledNetwork(build_balance_network(d))
    ccw, cw = net.index("slowT_ccw"), net.index("slowT_cw")
    equal = net.steady_state(d.input_currents(0.0, 800.0, 800.0)[None])
    np.testing.assert_allclose(equal[0, [ccw, cw]] + 60.0, 0.0, atol=1e-9)
    currents = d.input_currents(0.0, 1200.0, 400.0)[None]  # the calf (CW) pulls harder
    final = net.steady_state(currents)
    # the other half's neuron hyperpolarizes below rest, where its synapse does not transmit
    assert final[0, ccw] + 60.0 > 2.0 and final[0, cw] + 60.0 < 0.0
    # from the equal state, the step's response at t = tau_eff is 1 - 1/e of the way, with
    # tau_eff = C_m / (G_m + sum g u) of its two synapses at the new tensions
    spec, R = net.spec, d.R
    U = final[0] + 60.0
    conductance = d.G_m + sum(
        s.g_max * min(max(U[net.index(s.pre)] / R, 0.0), 1.0) for s in spec.synapses if s.post == "slowT_ccw"
    )
    tau_eff = 15000.0 / conductance
    V, dt = equal.copy(), 1.0
    for _ in range(round(tau_eff / dt)):
        V = net.step(V, currents, dt=dt)
    share = (V[0, ccw] + 60.0) / U[ccw]
    assert share == pytest.approx(1 - math.exp(-1), abs=0.01)


def test_the_vestibular_channel_senses_the_body_in_space_on_the_ankle_angles_scale():
    d = _design(vestibular_gain=1.0)
    assert d.input_names[-1] == VESTIBULAR_INPUT
    m = input_map(d)
    row = m.A[-1]
    assert np.flatnonzero(row).tolist() == [PLANT_OUTPUTS.index("body_angle")]
    assert row[PLANT_OUTPUTS.index("body_angle")] == pytest.approx(d.theta_gain_nA_per_deg * 180 / math.pi)
    assert m.b[-1] == d.theta_center_nA
    with pytest.raises(SpecError, match="body_angle_deg"):
        d.input_currents(1.0, 0.0, 0.0)
    # standing upright in space on a tilted platform, only the proprioceptive error moves
    net = CompiledNetwork(build_balance_network(d))
    V = net.steady_state(d.input_currents(1.0, 0.0, 0.0, body_angle_deg=0.0)[None])[0] + 60.0
    assert V[net.index("prop_ccw")] > 1.0 and V[net.index("vest_ccw")] == pytest.approx(0.0, abs=1e-9)


def test_reweighting_divides_the_proprioceptive_error_by_its_closed_form_as_the_conflict_grows():
    """With the conflict neuron at u_c, prop_x's steady state is its unshunted one times
    D / (D + g_shunt u_c), D = G_m + the conductances of its two subtraction synapses."""
    ratio = 0.3
    plain, reweighted = (_design(vestibular_gain=1.0, reweighting_ratio=r) for r in (1.0, ratio))
    nets = [CompiledNetwork(build_balance_network(d)) for d in (plain, reweighted)]
    exc, inh = fsa.subtraction(1.0)
    weights = []
    for ankle in (0.5, 1.0, 2.0, 4.0):  # the body upright in space: the conflict is the ankle angle
        currents = plain.input_currents(ankle, 0.0, 0.0, body_angle_deg=0.0)[None]
        U_plain, U_rw = (n.steady_state(currents)[0] + 60.0 for n in nets)
        prop_plain, prop = nets[0].index("prop_ccw"), nets[1].index("prop_ccw")
        u_now = min(U_rw[nets[1].index("theta_now")] / fsa.R_MV, 1.0)
        u_ref = min(U_rw[nets[1].index("theta_ref")] / fsa.R_MV, 1.0)
        u_c = min(U_rw[nets[1].index("conflict")] / fsa.R_MV, 1.0)
        D = 1.0 + exc.g_max * u_now + inh.g_max * u_ref
        g_shunt = 1.0 / ratio - 1.0
        assert U_rw[prop] == pytest.approx(U_plain[prop_plain] * D / (D + g_shunt * u_c), rel=1e-9)
        weights.append(U_rw[prop] / U_plain[prop_plain])
    assert all(a > b for a, b in zip(weights, weights[1:], strict=False))  # the weight falls with the tilt
