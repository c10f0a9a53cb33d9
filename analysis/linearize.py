"""Linearizations of the closed loop: plant (CasADi, from the Modelica source) and SNS (its casadi equations).

Two operating conditions, one assembly:

* **upright** (:func:`linearize`): the steady state with the platform still. A stability finding: with the
  motor neurons idling at rest the loop is unstable there (docs/analysis.md).
* **along the visited trajectory** (:class:`OrbitLinearization`): the closed loop's Jacobian at every
  sample of a co-simulated PRTS response; the fast neuromuscular part (muscle tensions, SNS) frozen at
  each sample, its frequency response averaged over the samples, the body closed around the average: the
  quasi-static describing function of the loop at the amplitude and spectrum it actually sees. This is
  the linearization that predicts the co-simulated frequency response.

The plant comes from BalancePlant.Plants.BlockPersonDrivenPlatform, the same components as the FMU's
BlockPerson but with the platform angle and angular velocity as inputs; the SNS from the network's casadi
derivative. Plant, current map and SNS are wired with ``control.interconnect`` (named signals). The
platform velocity enters the plant (the ankle velocity drives the muscle dashpots and the stop), so the
closed loop has two inputs, platform angle and platform velocity; a response to the platform angle is
H(jw) = H_angle(jw) + jw H_velocity(jw) (:func:`analysis.frf.curve.angle_response`).

One-sided derivatives at upright. There the error, product and differentiator neurons of both halves sit
exactly at their outgoing synapses' thresholds, so the network's Jacobian is one-sided, and kinks follow
each other along each half's chain. Convention: the describing function of each mirror-symmetric CW/CCW
pair for a small sinusoid around upright. During the half-cycle that leans the body CCW the CCW half is
active along its whole chain and the CW half is silent, and the other way round; so the SNS is linearized
twice, once with every neuron at a threshold moved a hair to its active side if it belongs to the CCW half
and to its silent side if it belongs to the CW half, once mirrored; the linear SNS is the two linearized
networks in parallel, each output weighted 1/2. Each half's chain then contributes half of its full
small-signal gain, the describing function of a rectifying chain (a chain of rectifiers is one rectifier:
averaging the two Jacobians instead would halve every link, i.e. scale a chain of k links by 2^-k). A
neuron shared by both halves must not sit at a threshold (refused). Along a trajectory no such convention
is needed: the samples visit both sides of every kink, in the proportions the loop produces, and freezing
the fast part keeps the products of the slopes along each active chain.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import control
import numpy as np

from analysis.frf.curve import angle_response
from fmu.causalize import ExplicitModel, causalize
from fmu.modelica import load_model
from pipeline.cosim.master import ClosedLoop, Trajectories
from pipeline.study.signals import PLANT_OUTPUTS
from pipeline.units import MS_PER_S

DRIVEN_PLANT = "BlockPersonDrivenPlatform"
OUTPUTS = ("body_angle", "ankle_angle", "ankle_torque")
PLATFORM = ("platform_angle_in", "platform_velocity_in")
MOTOR = ("motor_v_cw", "motor_v_ccw")


@dataclass
class Linearization:
    """The linearized closed loop and what it was built from."""

    closed_loop: control.StateSpace  # inputs (platform_angle, platform_velocity), outputs OUTPUTS
    loop_transfer: control.StateSpace  # L(s): the loop broken at the sensed ankle angle, negative feedback
    operating_point: dict
    plant_matrices: dict
    sns_matrices: dict

    def frequency_response(self, freq_hz) -> control.FrequencyResponseData:
        """Response of :data:`OUTPUTS` to the platform angle (its velocity being its derivative)."""
        return angle_response(control.frd(self.closed_loop, 2 * math.pi * np.asarray(freq_hz, dtype=float)))

    def poles(self) -> np.ndarray:
        return control.poles(self.closed_loop)


@functools.cache
def _plant_model() -> ExplicitModel:
    """The driven plant, causalized once per process (read only)."""
    return causalize(load_model(DRIVEN_PLANT))


def _parameter_values(model: ExplicitModel, loop: ClosedLoop) -> np.ndarray:
    """The driven plant's parameters: the FMU's start values for every name the two models share, and the
    experiment's plant values (its reading's) where it sets them, as the co-simulation does."""
    p = np.array(model.parameter_values, dtype=float)
    overrides = loop.experiment.plant_start_values()
    for i, name in enumerate(model.parameters):
        if name in overrides:
            p[i] = overrides[name]
        elif name in loop.fmu.variables and loop.fmu.variables[name].causality == "parameter":
            p[i] = loop.fmu.start_value(name)
    return p


#: how far a neuron at a threshold is moved to one side, mV (slopes are piecewise constant, so any small
#: value gives the same one-sided Jacobian; it only has to exceed rounding)
KINK_NUDGE_MV = 1e-9
#: a presynaptic voltage this close to a threshold counts as sitting on it, mV
KINK_TOLERANCE_MV = 1e-7


class NotLinearizable(ValueError):
    """The network's upright point has no half-cycle linearization (a finding about a design: a neuron of
    both halves, such as the reweighting's conflict neuron, sits at a threshold, so which side it takes
    depends on the signal, not on the half)."""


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
        raise NotLinearizable(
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


class LoopJacobians:
    """CasADi functions of one closed loop (its design, its free parameters): plant dynamics, outputs and
    Jacobians; SNS derivative and Jacobians (per s); the affine plant-to-current map."""

    def __init__(self, loop: ClosedLoop, free_parameters=None):
        self.loop = loop
        self.model = model = _plant_model()
        self.net = net = loop.network
        self.free = (
            net.spec.free_parameter_defaults()
            if free_parameters is None
            else np.asarray(free_parameters, dtype=float)
        )
        p_plant = _parameter_values(model, loop)
        fixed = (ca.vertcat(model.time, model.p), ca.vertcat(0, p_plant))
        out_rows = [model.algebraics.index(n) for n in PLANT_OUTPUTS]
        xdot = ca.substitute(model.xdot, *fixed)
        y = ca.substitute(model.z[out_rows], *fixed)
        self.f_plant = ca.Function("f", [model.x, model.u], [xdot])
        self.g_plant = ca.Function("g", [model.x, model.u], [y])
        self.plant_jacobians = ca.Function(
            "plant_jacobians",
            [model.x, model.u],
            [
                ca.jacobian(xdot, model.x),
                ca.jacobian(xdot, model.u),
                ca.jacobian(y, model.x),
                ca.jacobian(y, model.u),
            ],
        )
        self.sns_derivative = net.casadi_derivative()
        v, i = ca.SX.sym("V", net.n_neurons), ca.SX.sym("I", net.n_inputs)
        dv = self.sns_derivative(v, i, self.free) * MS_PER_S  # mV/ms -> mV/s
        self.sns_jacobians = ca.Function("sns_jacobians", [v, i], [ca.jacobian(dv, v), ca.jacobian(dv, i)])
        self.a_map, self.b_map = loop.input_map.A, loop.input_map.b
        self.motor_index = [net.index(net.spec.outputs[n]) for n in ("motor_cw", "motor_ccw")]
        self.input_columns = {name: model.inputs.index(name) for name in (*PLATFORM, *MOTOR)}

    def currents(self, plant_outputs) -> np.ndarray:
        return plant_outputs @ self.a_map.T + self.b_map


def _assemble(j: LoopJacobians, plant: dict, sns: dict, operating_point: dict) -> Linearization:
    """Plant, current map and SNS wired with named signals: the closed loop and the loop transfer."""
    model, net = j.model, j.net
    currents = [f"I_{n}" for n in net.input_names]
    plant_sys = control.ss(
        plant["A"],
        plant["B"],
        plant["C"],
        plant["D"],
        inputs=list(model.inputs),
        outputs=list(PLANT_OUTPUTS),
        states=list(model.states),
        name="plant",
    )
    current_map = control.ss(
        np.zeros((0, 0)),
        np.zeros((0, len(PLANT_OUTPUTS))),
        np.zeros((len(currents), 0)),
        j.a_map,
        inputs=list(PLANT_OUTPUTS),
        outputs=currents,
        name="current_map",
    )
    sns_sys = control.ss(
        sns["A_per_s"],
        sns["B_per_s"],
        sns["C"],
        np.zeros((2, len(currents))),
        inputs=currents,
        outputs=list(MOTOR),
        name="sns",
    )
    invert = control.ss(
        np.zeros((0, 0)),
        np.zeros((0, 1)),
        np.zeros((1, 0)),
        [[-1.0]],
        inputs=["ankle_angle"],
        outputs=["loop_return"],
        name="invert",
    )
    common = [
        *[[f"current_map.{n}", f"plant.{n}"] for n in PLANT_OUTPUTS if n != "ankle_angle"],
        *[[f"sns.{c}", f"current_map.{c}"] for c in currents],
        *[[f"plant.{m}", f"sns.{m}"] for m in MOTOR],
        ["invert.ankle_angle", "plant.ankle_angle"],
    ]
    platform_inputs = [f"plant.{n}" for n in PLATFORM]

    def wired(loop_broken: bool):
        sensed = [] if loop_broken else [["current_map.ankle_angle", "plant.ankle_angle"]]
        return control.interconnect(
            [plant_sys, current_map, sns_sys, invert],
            connections=common + sensed,
            inplist=platform_inputs + (["current_map.ankle_angle"] if loop_broken else []),
            inputs=["platform_angle", "platform_velocity"] + (["sensed_ankle_angle"] if loop_broken else []),
            outlist=[f"plant.{n}" for n in OUTPUTS] + ["invert.loop_return"],
            outputs=[*OUTPUTS, "loop_return"],
        )

    closed = wired(False)[list(OUTPUTS), ["platform_angle", "platform_velocity"]]
    # loop broken at the sensed ankle angle (the theta_now current): L = -ankle / sensed, negative feedback
    broken = wired(True)["loop_return", "sensed_ankle_angle"]
    return Linearization(
        closed_loop=control.ss(closed, name="sns_closed_loop"),
        loop_transfer=control.ss(broken, name="sns_loop"),
        operating_point=operating_point,
        plant_matrices={
            **plant,
            "inputs": list(model.inputs),
            "outputs": list(PLANT_OUTPUTS),
            "states": list(model.states),
        },
        sns_matrices={**sns, "neurons": list(net.neuron_names)},
    )


def _motor_selection(j: LoopJacobians, copies: int) -> np.ndarray:
    c = np.zeros((2, j.net.n_neurons))
    for row, k in enumerate(j.motor_index):
        c[row, k] = 1.0
    return np.hstack([c] * copies) / copies


class NoOperatingPoint(RuntimeError):
    """The closed loop has no equilibrium at upright with the platform still (a finding about a design)."""


def linearize(loop: ClosedLoop, free_parameters=None) -> Linearization:
    """Linearize plant and SNS of `loop` (its design and experiment) at upright, platform still."""
    j = LoopJacobians(loop, free_parameters)
    model, net, free = j.model, j.net, j.free
    n_u = model.u.numel()
    motor_cols = [j.input_columns[n] for n in MOTOR]

    def plant_inputs(motor, zeros):
        """The driven plant's input vector: platform still, the given motor voltages."""
        u = zeros(n_u)
        for col, value in zip(motor_cols, motor, strict=True):
            u[col] = value
        return u

    # operating point: plant states and SNS voltages with every derivative zero, platform still
    xs = ca.SX.sym("x", model.x.numel())
    vs = ca.SX.sym("V", net.n_neurons)
    u = plant_inputs([vs[k] for k in j.motor_index], ca.SX.zeros)
    y = j.g_plant(xs, u)
    currents = ca.mtimes(ca.DM(j.a_map), y) + ca.DM(j.b_map)
    residual = ca.Function(
        "r", [ca.vertcat(xs, vs)], [ca.vertcat(j.f_plant(xs, u), j.sns_derivative(vs, currents, free))]
    )
    root = ca.rootfinder("operating_point", "newton", residual, {"abstol": 1e-9, "max_iter": 100})
    # a good start for Newton: alternate plant steady state (muscle tensions) and SNS steady state
    xp = ca.SX.sym("xp", model.x.numel())
    up = ca.SX.sym("up", n_u)
    plant_root = ca.rootfinder(
        "plant_steady",
        "newton",
        ca.Function("rp", [xp, up], [j.f_plant(xp, up)]),
        {"abstol": 1e-9, "max_iter": 100},
    )
    # tensions start positive: at zero the output clip makes the Jacobian singular
    x_guess = np.array([100.0 if "tension" in n else 0.0 for n in model.states])
    v_guess = net.steady_state(np.zeros((1, len(PLANT_OUTPUTS))) @ j.a_map.T + j.b_map, net.parameters(free))[
        0
    ]
    for _ in range(50):
        u_guess = plant_inputs(v_guess[j.motor_index], np.zeros)
        try:
            x_guess = np.array(plant_root(x_guess, u_guess)).ravel()
        except RuntimeError as exc:
            raise NoOperatingPoint(
                f"no plant steady state for motor voltages {u_guess[motor_cols]} mV "
                "(a latched or saturated muscle?); the upright operating point does not exist for this design"
            ) from exc
        y_guess = np.array(j.g_plant(x_guess, u_guess)).ravel()
        v_new = net.steady_state((j.a_map @ y_guess + j.b_map)[None, :], net.parameters(free))[0]
        change, v_guess = float(np.max(np.abs(v_new - v_guess))), v_new
        if change < 1e-10:
            break
    try:
        solution = np.array(root(np.concatenate([x_guess, v_guess]))).ravel()
    except RuntimeError as exc:
        raise RuntimeError("Newton did not converge to the upright operating point of plant and SNS") from exc
    x_op, v_op = solution[: xs.numel()], solution[xs.numel() :]
    res_norm = float(np.max(np.abs(np.array(residual(solution)))))
    if not res_norm < 1e-8:
        raise RuntimeError(f"the upright operating point was not found (residual {res_norm:.3g})")
    u_op = plant_inputs(v_op[j.motor_index], np.zeros)
    y_op = np.array(j.g_plant(x_op, u_op)).ravel()
    ap, bp, cp, dp = (np.array(m) for m in j.plant_jacobians(x_op, u_op))

    # SNS Jacobians for the CCW-active and the CW-active half-cycle (module docstring)
    i_op = j.currents(y_op)
    halves = [[np.array(m) for m in j.sns_jacobians(v, i_op)] for v in half_cycle_points(net, v_op, free)]
    zeros = np.zeros_like(halves[0][0])
    sns = {
        "A_ccw_active_per_s": halves[0][0],
        "A_cw_active_per_s": halves[1][0],
        "B_ccw_active_per_s": halves[0][1],
        "B_cw_active_per_s": halves[1][1],
        # the two half-cycle networks in parallel, outputs averaged
        "A_per_s": np.block([[halves[0][0], zeros], [zeros, halves[1][0]]]),
        "B_per_s": np.vstack([halves[0][1], halves[1][1]]),
        "C": _motor_selection(j, 2),
    }
    operating_point = {
        "condition": "upright, platform still",
        "states": dict(zip(model.states, map(float, x_op), strict=True)),
        "plant_outputs": dict(zip(PLANT_OUTPUTS, map(float, y_op), strict=True)),
        "motor_voltages_mV": dict(zip(MOTOR, map(float, v_op[j.motor_index]), strict=True)),
        "sns_voltages_mV": dict(zip(net.neuron_names, map(float, v_op), strict=True)),
        "residual": res_norm,
        "kink_convention": "half-cycle describing function: the CCW-active and the CW-active linearized "
        "networks in parallel, outputs averaged",
    }
    return _assemble(j, {"A": ap, "B": bp, "C": cp, "D": dp}, sns, operating_point)


#: plant states that are the body's (slow, nearly linear); the others (muscle tensions) and the SNS
#: voltages form the fast neuromuscular part that is frozen sample by sample
BODY_STATES = ("body.angle", "body.angular_velocity")
#: every how many recorded samples the trajectory is linearized (10 ms records: 5 Hz, still about 1500
#: samples over five 60.5 s cycles, and the neuromuscular Jacobian changes on the stimulus's time scale)
ORBIT_SUBSAMPLE = 20
#: samples linearized, and their frozen neuromuscular systems solved, at once
SAMPLE_BLOCK = 128


class OrbitLinearization:
    """The closed loop linearized about the trajectory a co-simulated stimulus response visits.

    The closed-loop vector field (plant, current map and SNS, composed in CasADi) is differentiated at
    every sample of the trajectory. Its states split into the body (angle and rate: slow, nearly linear)
    and the neuromuscular part (muscle tensions and SNS voltages: time constants of 5-100 ms, switching
    with the signals at every rectifying synapse and along the muscles' sigmoids). The neuromuscular part
    is frozen at each sample and its frequency response from [body angle, body rate, platform angle,
    platform velocity] to the body's rates is averaged over the samples (the quasi-static describing
    function: it keeps the products of slopes along each active chain, which an average of the Jacobians
    would factor, see the module docstring); the body then closes the loop around the average.

    Parameters
    ----------
    loop : ClosedLoop
        The loop that produced ``trajectories`` with ``record_states=True``.
    trajectories, run : the co-simulation and the run index
    platform : (n_steps, 2) the run's driven-platform input (angle, velocity per communication step)
    start_s : float
        First time used (the discarded transient before it).
    """

    def __init__(
        self,
        loop: ClosedLoop,
        trajectories: Trajectories,
        run: int,
        platform: np.ndarray,
        start_s: float,
        free_parameters=None,
        subsample: int = ORBIT_SUBSAMPLE,
    ):
        if trajectories.states is None or trajectories.voltages is None:
            raise ValueError(
                "the trajectories carry no plant states or SNS voltages; run with record_states=True"
            )
        if trajectories.failures[run] is not None:
            raise ValueError(f"run {run} failed ({trajectories.failures[run].message}); it visited no orbit")
        j = LoopJacobians(loop, free_parameters)
        model = j.model
        # each sample with the inputs held over the step that follows it
        samples = np.flatnonzero(trajectories.time_s >= start_s - 1e-9)[:-1][::subsample]
        if samples.size < 10:
            raise ValueError(
                f"only {samples.size} samples of the trajectory after {start_s} s; need at least 10"
            )
        record_every = loop.experiment.simulation.record_every
        x = np.column_stack([trajectories.states[name][run, samples] for name in model.states])
        voltages = trajectories.voltages[run, samples]
        r = platform[samples * record_every]
        jacobians = self._closed_loop_jacobians(j)
        n = samples.size
        # a block of samples per evaluation: casadi hands its results to numpy through a list of Python
        # floats, tens of MB for all samples at once (docs/performance.md: peak memory)
        blocks = [
            [np.array(m) for m in jacobians.map(len(x[k]))(x[k].T, voltages[k].T, r[k].T)]
            for k in (slice(start, start + SAMPLE_BLOCK) for start in range(0, n, SAMPLE_BLOCK))
        ]
        a, b = (np.concatenate(parts, axis=1) for parts in zip(*blocks, strict=True))
        n_s = a.shape[0]
        a = a.reshape(n_s, n, n_s).transpose(1, 0, 2)
        b = b.reshape(n_s, n, 2).transpose(1, 0, 2)
        body = [model.states.index(name) for name in BODY_STATES]
        fast = [k for k in range(n_s) if k not in body]
        self._a_bb, self._a_bf = a[:, body][:, :, body], a[:, body][:, :, fast]
        self._a_fb, self._a_ff = a[:, fast][:, :, body], a[:, fast][:, :, fast]
        self._b_b, self._b_f = b[:, body], b[:, fast]
        motor = voltages[:, j.motor_index]
        self.operating_point = {
            "condition": f"the visited trajectory from {start_s:g} s: {n} samples, one every"
            f" {subsample * record_every} communication steps, the neuromuscular part frozen at each",
            "mean_states": dict(zip(model.states, map(float, x.mean(axis=0)), strict=True)),
            "mean_motor_voltages_mV": dict(zip(MOTOR, map(float, motor.mean(axis=0)), strict=True)),
            "samples": int(n),
        }

    @staticmethod
    def _closed_loop_jacobians(j: LoopJacobians) -> ca.Function:
        """d(state rates)/d(states) and d/d(platform) of the closed loop, composed symbolically."""
        model, net = j.model, j.net
        x, v, r = (
            ca.SX.sym("x", model.x.numel()),
            ca.SX.sym("V", net.n_neurons),
            ca.SX.sym("r", len(PLATFORM)),
        )
        u = ca.SX.zeros(model.u.numel())
        for k, name in enumerate(PLATFORM):
            u[j.input_columns[name]] = r[k]
        for k, name in enumerate(MOTOR):
            u[j.input_columns[name]] = v[j.motor_index[k]]
        currents = ca.mtimes(ca.DM(j.a_map), j.g_plant(x, u)) + ca.DM(j.b_map)
        rates = ca.vertcat(j.f_plant(x, u), j.sns_derivative(v, currents, j.free) * MS_PER_S)
        states = ca.vertcat(x, v)
        return ca.Function(
            "closed_loop_jacobians", [x, v, r], [ca.jacobian(rates, states), ca.jacobian(rates, r)]
        )

    def neuromuscular_response(self, freq_hz) -> control.FrequencyResponseData:
        """The averaged frozen neuromuscular response: body-state rates per body state and platform input."""
        omega = 2 * math.pi * np.asarray(freq_hz, dtype=float)
        direct = np.concatenate([self._a_bb, self._b_b], axis=2)  # (samples, 2, 4)
        drive = np.concatenate([self._a_fb, self._b_f], axis=2)
        eye = np.eye(self._a_ff.shape[1])
        response = np.empty((2, 4, omega.size), dtype=complex)
        frozen = np.empty(direct.shape, dtype=complex)
        for k, w in enumerate(omega):
            # a block of samples at a time: the complex systems of all samples at once take tens of MB
            # (docs/performance.md: peak memory); each sample's arithmetic is the same
            for start in range(0, len(frozen), SAMPLE_BLOCK):
                block = slice(start, start + SAMPLE_BLOCK)
                system = 1j * w * eye - self._a_ff[block]
                frozen[block] = self._a_bf[block] @ np.linalg.solve(system, drive[block]) + direct[block]
            response[:, :, k] = frozen.mean(axis=0)
        return control.frd(
            response,
            omega,
            inputs=["body_angle", "body_rate", "platform_angle", "platform_velocity"],
            outputs=["body_angle_rate", "body_acceleration"],
            name="neuromuscular",
        )

    def frequency_response(self, freq_hz) -> control.FrequencyResponseData:
        """Body and ankle angle per platform angle: the body's integrators closed around the average."""
        nm = self.neuromuscular_response(freq_hz)
        omega = nm.omega
        integrators = control.frd(np.eye(2)[:, :, None] / (1j * omega), omega)
        # x = G (K x + K_r r), G = I/s: x = G (I - K G)^-1 K_r r, with feedback's negative convention on -K
        # (FrequencyResponseData.feedback of python-control 0.10.2 ignores its sign argument)
        states = (
            control.feedback(integrators, -nm[:, ["body_angle", "body_rate"]])
            * nm[:, ["platform_angle", "platform_velocity"]]
        )
        body = control.frd(
            states.frdata[:1], omega, inputs=["platform_angle", "platform_velocity"], outputs=["body_angle"]
        )
        angle = angle_response(body).frdata[0, 0]
        return control.frd(
            np.stack([angle, angle - 1.0])[:, None, :],
            omega,
            inputs=["platform_angle"],
            outputs=["body_angle", "ankle_angle"],
            name="orbit_linearization",
        )
