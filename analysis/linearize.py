"""Linearization of the plant (CasADi, from the Modelica source) and of the SNS (its casadi equations).

The closed loop is assembled at the upright steady state with the platform still. The plant comes from
BalancePlant.Plants.BlockPersonDrivenPlatform, the same components as the FMU's BlockPerson but with the
platform angle and angular velocity as inputs; the SNS from the network's casadi derivative.

One-sided derivatives. At upright the error, product and differentiator neurons of both halves sit
exactly at their outgoing synapses' thresholds, so the network's Jacobian is one-sided there, and kinks
follow each other along each half's chain. Convention: the describing function of each mirror-symmetric
CW/CCW pair for a small sinusoid around upright. During the half-cycle that leans the body CCW the CCW half
is active along its whole chain and the CW half is silent, and the other way round; so the SNS is
linearized twice, once with every neuron at a threshold moved a hair to its active side if it belongs to
the CCW half and to its silent side if it belongs to the CW half, once mirrored; the linear SNS is the two
linearized networks in parallel, each output weighted 1/2. Each half's chain then contributes half of its
full small-signal gain, the describing function of a rectifying chain (a chain of rectifiers is one
rectifier: averaging the two Jacobians instead would halve every link, i.e. scale a chain of k links by
2^-k); the pair together acts like one linear path. A neuron shared by both halves
must not sit at a threshold (refused). tests/analysis/test_linearize.py checks the convention against the
small-amplitude empirical response.

The platform velocity enters the plant (the ankle velocity drives the muscle dashpots and the stop), so
the closed loop has two inputs, platform angle and platform velocity; a response to the platform angle
is H(jw) = H_angle(jw) + jw H_velocity(jw).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import control
import numpy as np

from fmu.causalize import ExplicitModel, causalize
from fmu.modelica import load_model
from pipeline.cosim.compiled import affine_input_map
from pipeline.cosim.master import ClosedLoop
from pipeline.cosim.signals import PLANT_OUTPUTS
from pipeline.units import MS_PER_S

DRIVEN_PLANT = "BlockPersonDrivenPlatform"
OUTPUTS = ("body_angle", "ankle_angle", "ankle_torque")


@dataclass
class Linearization:
    """The linearized closed loop and what it was built from."""

    closed_loop: control.StateSpace  # inputs (platform_angle, platform_velocity), outputs OUTPUTS
    loop_transfer: control.StateSpace  # L(s): the loop broken at the sensed ankle angle, negative feedback
    operating_point: dict
    plant_matrices: dict
    sns_matrices: dict

    def frequency_response(self, freq_hz) -> np.ndarray:
        """Complex response (len(OUTPUTS), len(freq_hz)) of each output to the platform angle."""
        w = 2 * math.pi * np.asarray(freq_hz, dtype=float)
        h = self.closed_loop(1j * w)  # shape (outputs, inputs, frequencies)
        return h[:, 0, :] + 1j * w * h[:, 1, :]

    def poles(self) -> np.ndarray:
        return control.poles(self.closed_loop)


def _plant_model() -> ExplicitModel:
    return causalize(load_model(DRIVEN_PLANT))


def _parameter_values(model: ExplicitModel, loop: ClosedLoop) -> np.ndarray:
    """The driven plant's parameters: the FMU's start values for every name the two models share."""
    p = np.array(model.parameter_values, dtype=float)
    for i, name in enumerate(model.parameters):
        if name in loop.fmu.variables and loop.fmu.variables[name].causality == "parameter":
            p[i] = loop.fmu.start_value(name)
    return p


#: how far a neuron at a threshold is moved to one side, mV (slopes are piecewise constant, so any small
#: value gives the same one-sided Jacobian; it only has to exceed rounding)
KINK_NUDGE_MV = 1e-9
#: a presynaptic voltage this close to a threshold counts as sitting on it, mV
KINK_TOLERANCE_MV = 1e-7


def half_cycle_points(net, v_op: np.ndarray, free, nudge: float = KINK_NUDGE_MV) -> list[np.ndarray]:
    """The operating voltages with every neuron at a threshold moved to its side for each half-cycle.

    Returns [CCW-active point, CW-active point]. A neuron at a threshold of one of its outgoing synapses
    goes to the active side (+) if it belongs to the active half and to the silent side (-) otherwise.
    """
    params = net.parameters(free)
    halves = net.spec.metadata["halves"]
    thresholds: dict[str, list[float]] = {}
    for k, syn in enumerate(net.spec.synapses):
        thresholds.setdefault(syn.pre, []).extend([params.E_lo[0, k], params.E_hi[0, k]])
    at_kink = {
        n
        for n, levels in thresholds.items()
        if np.min(np.abs(v_op[net.index(n)] - np.array(levels))) < KINK_TOLERANCE_MV
    }
    shared = sorted(n for n in at_kink if halves[n] == "shared")
    if shared:
        raise ValueError(
            f"neurons shared by both halves sit at a synaptic threshold: {shared}; the "
            "half-cycle linearization needs every kink inside one half"
        )
    points = []
    for active in ("ccw", "cw"):
        v = v_op.copy()
        for n in at_kink:
            v[net.index(n)] += nudge if halves[n] == active else -nudge
        points.append(v)
    return points


def linearize(loop: ClosedLoop, free_parameters=None) -> Linearization:
    """Linearize plant and SNS of `loop` (its design and experiment) at upright, platform still."""
    model = _plant_model()
    net = loop.network
    free = (
        net.spec.free_parameter_defaults() if free_parameters is None else np.asarray(free_parameters, float)
    )
    p_plant = _parameter_values(model, loop)
    idx_in = {n: model.inputs.index(n) for n in model.inputs}
    out_rows = [model.algebraics.index(n) for n in PLANT_OUTPUTS]
    motor_names = ("motor_v_cw", "motor_v_ccw")
    motor_cols = [idx_in[n] for n in motor_names]

    def plant_inputs(motor, zeros):
        """The driven plant's input vector: platform still, the given motor voltages."""
        u = zeros(model.u.numel())
        for col, value in zip(motor_cols, motor, strict=True):
            u[col] = value
        return u

    # plant functions of (x, u) with the driven platform at rest
    f_plant = ca.Function(
        "f",
        [model.x, model.u],
        [ca.substitute(model.xdot, ca.vertcat(model.time, model.p), ca.vertcat(0, p_plant))],
    )
    g_plant = ca.Function(
        "g",
        [model.x, model.u],
        [ca.substitute(model.z[out_rows], ca.vertcat(model.time, model.p), ca.vertcat(0, p_plant))],
    )
    a_map, b_map = affine_input_map(loop)
    dvdt = net.casadi_derivative()
    out_index = [net.index(net.spec.outputs[n]) for n in ("motor_cw", "motor_ccw")]

    # operating point: plant states and SNS voltages with every derivative zero, platform still
    xs = ca.SX.sym("x", model.x.numel())
    vs = ca.SX.sym("V", net.n_neurons)
    u = plant_inputs([vs[k] for k in out_index], ca.SX.zeros)
    y = g_plant(xs, u)
    currents = ca.mtimes(ca.DM(a_map), y) + ca.DM(b_map)
    residual = ca.vertcat(f_plant(xs, u), dvdt(vs, currents, free))
    root = ca.rootfinder(
        "operating_point",
        "newton",
        ca.Function("r", [ca.vertcat(xs, vs)], [residual]),
        {"abstol": 1e-9, "max_iter": 100},
    )
    # a good start for Newton: alternate plant steady state (muscle tensions) and SNS steady state
    xp = ca.SX.sym("xp", model.x.numel())
    up = ca.SX.sym("up", model.u.numel())
    plant_root = ca.rootfinder(
        "plant_steady",
        "newton",
        ca.Function("rp", [xp, up], [f_plant(xp, up)]),
        {"abstol": 1e-9, "max_iter": 100},
    )
    # tensions start positive: at zero the output clip makes the Jacobian singular
    x_guess = np.array([100.0 if "tension" in n else 0.0 for n in model.states])
    v_guess = net.steady_state(np.zeros((1, len(PLANT_OUTPUTS))) @ a_map.T + b_map, net.parameters(free))[0]
    for _ in range(50):
        u_guess = plant_inputs(v_guess[out_index], np.zeros)
        try:
            x_guess = np.array(plant_root(x_guess, u_guess)).ravel()
        except RuntimeError as exc:
            raise RuntimeError(
                f"no plant steady state for motor voltages {u_guess[motor_cols]} mV "
                "(a latched or saturated muscle?); the upright operating point does not exist for this design"
            ) from exc
        y_guess = np.array(g_plant(x_guess, u_guess)).ravel()
        v_new = net.steady_state((a_map @ y_guess + b_map)[None, :], net.parameters(free))[0]
        change, v_guess = float(np.max(np.abs(v_new - v_guess))), v_new
        if change < 1e-10:
            break
    try:
        solution = np.array(root(np.concatenate([x_guess, v_guess]))).ravel()
    except RuntimeError as exc:
        raise RuntimeError("Newton did not converge to the upright operating point of plant and SNS") from exc
    x_op, v_op = solution[: xs.numel()], solution[xs.numel() :]
    res_norm = float(np.max(np.abs(np.array(ca.Function("r", [ca.vertcat(xs, vs)], [residual])(solution)))))
    if not res_norm < 1e-8:
        raise RuntimeError(f"the upright operating point was not found (residual {res_norm:.3g})")
    u_op = plant_inputs(v_op[out_index], np.zeros)
    y_op = np.array(g_plant(x_op, u_op)).ravel()

    # plant Jacobians (smooth at upright)
    jac = ca.Function(
        "plant_jacobians",
        [model.x, model.u],
        [
            ca.jacobian(f_plant(model.x, model.u), model.x),
            ca.jacobian(f_plant(model.x, model.u), model.u),
            ca.jacobian(g_plant(model.x, model.u), model.x),
            ca.jacobian(g_plant(model.x, model.u), model.u),
        ],
    )
    ap, bp, cp, dp = (np.array(m) for m in jac(x_op, u_op))

    # SNS Jacobians for the CCW-active and the CW-active half-cycle (module docstring); ms -> s
    vsym, isym = ca.SX.sym("V", net.n_neurons), ca.SX.sym("I", net.n_inputs)
    fs = dvdt(vsym, isym, free)
    jac_s = ca.Function("sns_jacobians", [vsym, isym], [ca.jacobian(fs, vsym), ca.jacobian(fs, isym)])
    i_op = a_map @ y_op + b_map
    halves = [[np.array(m) * MS_PER_S for m in jac_s(v, i_op)] for v in half_cycle_points(net, v_op, free)]
    c_half = np.zeros((2, net.n_neurons))
    for j, k in enumerate(out_index):
        c_half[j, k] = 1.0
    # the two half-cycle networks in parallel, outputs averaged
    a_s = np.block([[halves[0][0], np.zeros_like(halves[0][0])], [np.zeros_like(halves[1][0]), halves[1][0]]])
    b_s = np.vstack([halves[0][1], halves[1][1]])
    c_s = 0.5 * np.hstack([c_half, c_half])

    # interconnection: motor voltages -> plant inputs; plant outputs -> currents
    plat_cols = [idx_in["platform_angle_in"], idx_in["platform_velocity_in"]]
    bp_m, bp_plat = bp[:, motor_cols], bp[:, plat_cols]
    dp_m, dp_plat = dp[:, motor_cols], dp[:, plat_cols]
    nx = ap.shape[0]
    a_cl = np.block([[ap, bp_m @ c_s], [b_s @ a_map @ cp, a_s + b_s @ a_map @ dp_m @ c_s]])
    b_cl = np.vstack([bp_plat, b_s @ a_map @ dp_plat])
    rows = [PLANT_OUTPUTS.index(n) for n in OUTPUTS]
    c_cl = np.hstack([cp[rows], dp_m[rows] @ c_s])
    d_cl = dp_plat[rows]
    closed = control.ss(
        a_cl,
        b_cl,
        c_cl,
        d_cl,
        inputs=["platform_angle", "platform_velocity"],
        outputs=list(OUTPUTS),
        name="sns_closed_loop",
    )

    # loop transfer: inject at the sensed ankle angle (the theta_now current), read the ankle angle
    phi_index = PLANT_OUTPUTS.index("ankle_angle")
    sensed = np.zeros((len(PLANT_OUTPUTS), 1))
    sensed[phi_index, 0] = 1.0
    a_open = np.block(
        [
            [ap, bp_m @ c_s],
            [
                b_s @ a_map @ (cp - np.outer(sensed[:, 0], cp[phi_index])),
                a_s + b_s @ a_map @ (dp_m - np.outer(sensed[:, 0], dp_m[phi_index])) @ c_s,
            ],
        ]
    )
    b_open = np.vstack([np.zeros((nx, 1)), b_s @ a_map @ sensed])
    c_open = np.hstack([cp[phi_index], dp_m[phi_index] @ c_s])[None, :]
    loop_tf = control.ss(a_open, b_open, -c_open, np.zeros((1, 1)), name="sns_loop")

    operating_point = {
        "states": dict(zip(model.states, map(float, x_op), strict=True)),
        "plant_outputs": dict(zip(PLANT_OUTPUTS, map(float, y_op), strict=True)),
        "motor_voltages_mV": dict(zip(motor_names, map(float, v_op[out_index]), strict=True)),
        "sns_voltages_mV": dict(zip(net.neuron_names, map(float, v_op), strict=True)),
        "residual": res_norm,
        "kink_convention": "half-cycle describing function: the CCW-active and the CW-active linearized "
        "networks in parallel, outputs averaged",
    }
    return Linearization(
        closed_loop=closed,
        loop_transfer=loop_tf,
        operating_point=operating_point,
        plant_matrices={
            "A": ap,
            "B": bp,
            "C": cp,
            "D": dp,
            "inputs": list(model.inputs),
            "outputs": list(PLANT_OUTPUTS),
            "states": list(model.states),
        },
        sns_matrices={
            "A_ccw_active_per_s": halves[0][0],
            "A_cw_active_per_s": halves[1][0],
            "B_ccw_active_per_s": halves[0][1],
            "B_cw_active_per_s": halves[1][1],
            "A_per_s": a_s,
            "B_per_s": b_s,
            "C": c_s,
            "neurons": list(net.neuron_names),
        },
    )
