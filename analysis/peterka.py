"""Peterka's independent-channel (IC) model of human stance, proprioception only, in python-control.

The model is the linear feedback loop Peterka used to describe body sway evoked by support-surface
(platform) tilts: an inverted-pendulum body, a PD neural controller with a time delay, low-pass *positive*
torque feedback, and passive ankle stiffness and damping. It is the reference against which the synthetic
nervous system (SNS) closed loop is compared before optimization. ``docs/peterka.md`` derives everything
below; this docstring is the short version.

Signals and sign conventions (all angles in rad, torques in N·m, positive in the same rotational sense)
------------------------------------------------------------------------------------------------------
``theta_ss``  platform (support-surface) angle, the input.
``theta_b``   body angle from the gravitational vertical (absolute).
``theta_a``   ankle angle ``theta_b - theta_ss`` (body relative to the feet; what proprioception senses).
``T_c``       corrective ankle torque, positive when it opposes a positive body lean. The body obeys
              ``J theta_b'' = m g h theta_b - T_c`` (linearized), i.e. ``theta_b = B(s) (-T_c)`` with
              ``B(s) = 1 / (J s^2 - m g h)``.

Blocks (s is the Laplace variable)::

    e      = W_P theta_a + (1 - W_P) theta_b + sigma TF(s) T_fb      sensory orientation error (rad)
    T_act  = NC(s) e^(-s tau_d) [A(s)] e                             active torque; NC = K_P + K_D s
    T_pas  = MT(s) theta_a                                           passive torque; MT = K_pas + B_pas s
    T_c    = T_act + T_pas
    TF(s)  = K_T / (T_T s + 1)                                       torque feedback (rad per N·m)

``T_fb`` is the corrective torque ``T_c`` (default; Peterka's table: "gain factor converting corrective
torque to position error"; Pasma et al.: total ankle torque from force sensors) or, optionally, the active
torque only. ``A(s) = w0^2 / (s^2 + 2 beta w0 s + w0^2)`` is optional muscle activation dynamics (not
part of Peterka's structure; Pasma et al. identified their parameters with it). ``W_P = 1`` is the
vestibular-loss, eyes-closed case studied here.

Torque-feedback sign: ``sigma = +1`` ("positive torque feedback"). With it the local loop
e -> NC -> T -> TF -> e has positive gain ``K_P K_T`` at DC; at ``K_P K_T = 1`` it turns the PD controller
into PD plus integral action and the body follows the platform exactly at DC (gain 1), and for any
``K_P K_T > 0`` it moves the DC gain of ``theta_b / theta_ss`` from ``(K_P + K_pas)/(K_P + K_pas - m g h)``
(> 1 without torque feedback) towards 1. ``sigma = -1`` does the opposite (and destabilizes the default
parameters). ``sigma = -1`` is accepted only so that this can be checked.

Representations
---------------
The blocks are defined once (:func:`_blocks`, each a python-control system with named signals) and wired
once with ``control.interconnect`` (:func:`_open_diagram`); the derivative of NC acts on the error's parts,
which all come with their rates, so every block is proper. Two blocks are cut out of the interconnection
and closed afterwards: the torque feedback by a linear fractional transformation (its Padé form makes an
algebraic loop that ``interconnect`` cannot solve), and the delay

* exactly, in the frequency domain: :func:`closed_loop_frequency_response`, :func:`loop_frequency_response`
  close the delay cut with ``exp(-j omega tau_d)`` on ``control.FrequencyResponseData``;
* as its Padé approximant, in the time domain: :func:`block_diagram`, :func:`closed_loop_system`,
  :func:`loop_transfer_system` (``control.StateSpace``; delay from ``control.pade``).

The torque response ``T_c / theta_ss`` is improper whenever ``B_pas > 0`` (or ``K_D > 0`` without
activation dynamics): a platform *velocity* produces torque instantly through the passive damper. It
therefore exists exactly in the frequency domain and, in the time domain, only in the two-input form of
:func:`closed_loop_system` (``platform_velocity_input=True``).

The body's mass, COM height, inertia and gravity are arguments (:class:`BodyParameters`): they come from
the Modelica plant's metadata and are not retyped here.

Modules: this one holds the block diagram, its LFT and the model's responses; the parameters and the
assembled model are :mod:`analysis.peterka_parameters`; the literature parameter sets are data
(:data:`PASMA_2017`, :data:`PASMA_2017_JNER` in :mod:`analysis.peterka_literature`), scaled to a body by
:func:`analysis.peterka_literature.scaled_peterka_model`.
"""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np
import scipy.linalg

from analysis.frf.curve import angle_response
from analysis.peterka_parameters import INPUT_NAME, OUTPUT_NAMES, VELOCITY_INPUT_NAME, PeterkaModel

__all__ = [
    "block_diagram",
    "closed_loop_frequency_response",
    "closed_loop_system",
    "loop_frequency_response",
    "loop_transfer_system",
]

DEFAULT_PADE_ORDER = 6


# ---------------------------------------------------------------------------------------------------------
# The block diagram
# ---------------------------------------------------------------------------------------------------------

#: What the parameterized blocks (neural controller and delay, passive muscle/tendon, torque feedback)
#: read from the fixed part of the diagram and what they feed back into it. The diagram is the fixed part
#: wired by ``control.interconnect`` with these signals left open, closed by the parameterized blocks as a
#: linear fractional transformation: so a fit that varies only those blocks wires the fixed part once,
#: and the LFT resolves the algebraic loop K_D d/dt(TF) -> Padé feedthrough -> torque -> TF exactly.
#: (the passive block reads the ankle angle and rate; as the diagram's outputs they are named for it)
BLOCK_INPUTS = ("error", "error_rate", "passive_angle", "passive_rate", "torque_fed_back")
BLOCK_OUTPUTS = ("delayed_command", "passive_torque", "torque_feedback_angle", "torque_feedback_angle_rate")


def _check_frequencies(freq_hz) -> np.ndarray:
    f = np.asarray(freq_hz, dtype=float)
    if f.ndim != 1 or f.size == 0:
        raise ValueError(f"freq_hz must be a non-empty 1-D array, got shape {f.shape}")
    if not np.all(np.isfinite(f)):
        raise ValueError(f"freq_hz must be finite, got {f[~np.isfinite(f)][:3]} among the values")
    if np.any(f <= 0.0):
        raise ValueError(f"freq_hz must be > 0, got {f[f <= 0.0][:3]}")
    if f.size > 1 and np.any(np.diff(f) <= 0.0):
        i = int(np.argmax(np.diff(f) <= 0.0))
        raise ValueError(f"freq_hz must be strictly increasing, got {f[i]!r} followed by {f[i + 1]!r}")
    return f


def _check_pade_order(pade_order) -> int:
    if isinstance(pade_order, bool) or not isinstance(pade_order, (int, np.integer)) or pade_order < 1:
        raise ValueError(f"pade_order must be an integer >= 1, got {pade_order!r}")
    return int(pade_order)


def _static(name: str, gains, inputs: Sequence[str], outputs: Sequence[str]) -> control.StateSpace:
    """A static block y = D u with named signals."""
    d = np.atleast_2d(np.asarray(gains, dtype=float))
    return control.ss(
        np.zeros((0, 0)),
        np.zeros((0, len(inputs))),
        np.zeros((len(outputs), 0)),
        d,
        inputs=list(inputs),
        outputs=list(outputs),
        name=name,
    )


def _fixed_blocks(model: PeterkaModel) -> list[control.StateSpace]:
    """The blocks that do not carry the controller parameters: body, sensing, torque sums, activation.

    The derivative in NC(s) = K_P + K_D s acts on the sensory error, whose parts all come with their rates:
    the body's angular velocity from the body block, the platform velocity as an input, and dz/dt from the
    torque-feedback block; so every block is proper.
    """
    body = model.body
    w_p = model.controller.proprioceptive_weight
    sigma = float(model.torque_feedback_sign)
    blocks = [
        control.ss(
            [[0.0, 1.0], [body.gravitational_stiffness / body.inertia_kg_m2, 0.0]],
            [[0.0], [-1.0 / body.inertia_kg_m2]],
            np.eye(2),
            np.zeros((2, 1)),
            inputs=["opposing_torque"],
            outputs=["body_angle", "body_rate"],
            states=["angle", "rate"],
            name="body",
        ),
        # proprioception senses the ankle angle (body relative to the feet)
        _static(
            "proprioception",
            [[1, 0, -1, 0], [0, 1, 0, -1]],
            ["body_angle", "body_rate", "platform_angle", "platform_velocity"],
            ["ankle_angle", "ankle_rate"],
        ),
        # e = W_P theta_a + (1 - W_P) theta_b + sigma z, and its rate
        _static(
            "sensory_error",
            [[w_p, 0, 1 - w_p, 0, sigma, 0], [0, w_p, 0, 1 - w_p, 0, sigma]],
            [
                "ankle_angle",
                "ankle_rate",
                "body_angle",
                "body_rate",
                "torque_feedback_angle",
                "torque_feedback_angle_rate",
            ],
            ["error", "error_rate"],
        ),
        _static("corrective", [[1.0, 1.0]], ["active_torque", "passive_torque"], ["corrective_torque"]),
        _static(
            "torque_sensor",
            [[1.0, 1.0 if model.torque_feedback_source == "corrective" else 0.0]],
            ["active_torque", "passive_torque"],
            ["torque_fed_back"],
        ),
        _static("loop_return", [[-1.0]], ["corrective_torque"], ["loop_return"]),
    ]
    if model.activation is None:
        blocks.append(_static("activation", [[1.0]], ["delayed_command"], ["active_torque"]))
    else:
        w0, beta = model.activation.natural_frequency_rad_s, model.activation.damping_ratio
        blocks.append(
            control.ss(
                [[0.0, 1.0], [-(w0**2), -2.0 * beta * w0]],
                [[0.0], [w0**2]],
                [[1.0, 0.0]],
                [[0.0]],
                inputs=["delayed_command"],
                outputs=["active_torque"],
                states=["torque", "torque_rate"],
                name="activation",
            )
        )
    return blocks


def _parameter_blocks(model: PeterkaModel) -> list[control.StateSpace]:
    """The blocks carrying the controller parameters (the delay separately, :func:`_pade_block`)."""
    c = model.controller
    return [
        _static(
            "neural_controller", [[c.kp_nm_per_rad, c.kd_nms_per_rad]], ["error", "error_rate"], ["command"]
        ),
        _static(
            "passive",
            [[c.kpas_nm_per_rad, c.bpas_nms_per_rad]],
            ["ankle_angle", "ankle_rate"],
            ["passive_torque"],
        ),
        # TF(s) = K_T / (T_T s + 1): its output z (rad) and the rate dz/dt = (K_T T_fb - z) / T_T
        control.ss(
            [[-1.0 / c.tt_s]],
            [[c.kt_rad_per_nm / c.tt_s]],
            [[1.0], [-1.0 / c.tt_s]],
            [[0.0], [c.kt_rad_per_nm / c.tt_s]],
            inputs=["torque_fed_back"],
            outputs=["torque_feedback_angle", "torque_feedback_angle_rate"],
            states=["z"],
            name="torque_feedback",
        ),
    ]


def _pade_block(delay_s: float, order: int) -> control.StateSpace:
    """Balanced realization of the (order, order) Padé approximant of the delay (identity for no delay).

    The approximant is built for a unit delay with ``control.pade`` (no under- or overflow of the
    coefficients, which scale as powers of the delay), equilibrated by a diagonal similarity, and then
    time-scaled: for ``R(s) = R_1(s tau)``, ``A = A_1 / tau``, ``B = B_1 / tau``, ``C = C_1``, ``D = D_1``.
    """
    names = {"inputs": ["command"], "outputs": ["delayed_command"], "name": "delay"}
    if delay_s == 0.0:
        return _static("delay", [[1.0]], names["inputs"], names["outputs"])
    num, den = control.pade(1.0, order)
    unit = control.ss(control.tf(num, den))
    a, b, c, d = (np.asarray(m, dtype=float) for m in (unit.A, unit.B, unit.C, unit.D))
    # Diagonal similarity (powers of two, no permutation) to equilibrate the companion form.
    _, (scale, _) = scipy.linalg.matrix_balance(a, permute=False, separate=True)
    a = a * scale[np.newaxis, :] / scale[:, np.newaxis]
    b = b / scale[:, np.newaxis]
    c = c * scale[np.newaxis, :]
    return control.ss(a / delay_s, b / delay_s, c, d, states=[f"pade_{k}" for k in range(order)], **names)


def _fixed_diagram(model: PeterkaModel, *, loop_broken: bool) -> control.StateSpace:
    """The fixed part wired, the parameterized blocks left out.

    Inputs: platform angle and velocity, and, with ``loop_broken``, a ``torque_injection`` that replaces
    the corrective torque on the body (positive opposing a positive lean); then :data:`BLOCK_OUTPUTS`.
    Outputs: :data:`OUTPUT_NAMES`, ``loop_return`` (minus the corrective torque, the return ratio's output),
    then :data:`BLOCK_INPUTS`.
    """
    connections = [
        ["proprioception.body_angle", "body.body_angle"],
        ["proprioception.body_rate", "body.body_rate"],
        ["sensory_error.ankle_angle", "proprioception.ankle_angle"],
        ["sensory_error.ankle_rate", "proprioception.ankle_rate"],
        ["sensory_error.body_angle", "body.body_angle"],
        ["sensory_error.body_rate", "body.body_rate"],
        ["corrective.active_torque", "activation.active_torque"],
        ["torque_sensor.active_torque", "activation.active_torque"],
        ["loop_return.corrective_torque", "corrective.corrective_torque"],
    ]
    inplist = ["proprioception.platform_angle", "proprioception.platform_velocity"]
    inputs = [INPUT_NAME, VELOCITY_INPUT_NAME]
    if loop_broken:
        inplist.append("body.opposing_torque")
        inputs.append("torque_injection")
    else:
        connections.append(["body.opposing_torque", "corrective.corrective_torque"])
    inplist += [
        "activation.delayed_command",
        ["corrective.passive_torque", "torque_sensor.passive_torque"],
        "sensory_error.torque_feedback_angle",
        "sensory_error.torque_feedback_angle_rate",
    ]
    return control.interconnect(
        _fixed_blocks(model),
        connections=connections,
        inplist=inplist,
        inputs=[*inputs, *BLOCK_OUTPUTS],
        outlist=[
            "body.body_angle",
            "proprioception.ankle_angle",
            "corrective.corrective_torque",
            "loop_return.loop_return",
            "sensory_error.error",
            "sensory_error.error_rate",
            "proprioception.ankle_angle",
            "proprioception.ankle_rate",
            "torque_sensor.torque_fed_back",
        ],
        outputs=[*OUTPUT_NAMES, "loop_return", *BLOCK_INPUTS],
        name="peterka_fixed",
    )


#: How the parameterized blocks connect to the fixed part: per block, its inputs and outputs by the names
#: of BLOCK_INPUTS and BLOCK_OUTPUTS (the neural controller's command passes through the delay first).
PARAMETER_WIRING = {
    "neural_controller": ({"error": "error", "error_rate": "error_rate"}, {"command": "delayed_command"}),
    "passive": (
        {"ankle_angle": "passive_angle", "ankle_rate": "passive_rate"},
        {"passive_torque": "passive_torque"},
    ),
    "torque_feedback": (
        {"torque_fed_back": "torque_fed_back"},
        {
            "torque_feedback_angle": "torque_feedback_angle",
            "torque_feedback_angle_rate": "torque_feedback_angle_rate",
        },
    ),
}


def _parameter_diagram(model: PeterkaModel, delay: control.StateSpace) -> control.StateSpace:
    """The parameterized blocks side by side, NC followed by ``delay``: :data:`BLOCK_INPUTS` to
    :data:`BLOCK_OUTPUTS` (:data:`PARAMETER_WIRING`)."""
    blocks = _parameter_blocks(model)
    inputs = {
        name: f"{b.name}.{signal}" for b in blocks for signal, name in PARAMETER_WIRING[b.name][0].items()
    }
    outputs = {
        name: f"{b.name}.{signal}" for b in blocks for signal, name in PARAMETER_WIRING[b.name][1].items()
    }
    outputs["delayed_command"] = "delay.delayed_command"
    return control.interconnect(
        [*blocks, delay],
        connections=[["delay.command", "neural_controller.command"]],
        inplist=[inputs[n] for n in BLOCK_INPUTS],
        inputs=list(BLOCK_INPUTS),
        outlist=[outputs[n] for n in BLOCK_OUTPUTS],
        outputs=list(BLOCK_OUTPUTS),
        name="peterka_parameters",
    )


def _parameter_response(model: PeterkaModel, omega: np.ndarray) -> control.FrequencyResponseData:
    """The parameterized blocks' response at s = j omega (:data:`PARAMETER_WIRING`), the delay exact."""
    response = np.zeros((len(BLOCK_OUTPUTS), len(BLOCK_INPUTS), omega.size), dtype=complex)
    delay = np.exp(-1j * omega * model.controller.delay_s)
    for block in _parameter_blocks(model):
        ins, outs = PARAMETER_WIRING[block.name]
        values = control.frd(block, omega)
        for j, signal_in in enumerate(block.input_labels):
            for i, signal_out in enumerate(block.output_labels):
                value = values.frdata[i, j] * (delay if block.name == "neural_controller" else 1.0)
                response[BLOCK_OUTPUTS.index(outs[signal_out]), BLOCK_INPUTS.index(ins[signal_in])] = value
    return control.frd(response, omega, inputs=list(BLOCK_INPUTS), outputs=list(BLOCK_OUTPUTS))


def block_diagram(
    model: PeterkaModel, pade_order: int = DEFAULT_PADE_ORDER, *, loop_broken: bool = False
) -> control.StateSpace:
    """Peterka's whole diagram as one state-space system, the delay as its (n, n) Padé approximant.

    Inputs ``platform_angle`` (rad) and ``platform_velocity`` (rad/s; the caller feeds the angle's exact
    derivative) and, with ``loop_broken``, ``torque_injection`` (N·m, acting on the body in place of the
    corrective torque). Outputs :data:`OUTPUT_NAMES` and ``loop_return`` (minus the corrective torque). The
    states are the blocks' own (body angle and rate, activation, torque feedback, Padé).
    """
    fixed = _fixed_diagram(model, loop_broken=loop_broken)
    parameters = _parameter_diagram(
        model, _pade_block(model.controller.delay_s, _check_pade_order(pade_order))
    )
    closed = fixed.lft(parameters, nu=len(BLOCK_OUTPUTS), ny=len(BLOCK_INPUTS))
    return control.ss(
        closed.A,
        closed.B,
        closed.C,
        closed.D,
        inputs=fixed.input_labels[: -len(BLOCK_OUTPUTS)],
        outputs=fixed.output_labels[: -len(BLOCK_INPUTS)],
        states=[*fixed.state_labels, *parameters.state_labels],
        name="peterka",
    )


class ExactResponse:
    """The diagram's frequency response with the delay exp(-s tau_d) exact, for models of one structure.

    The fixed part is wired and evaluated once, at ``freq_hz``, from ``structure`` (its body, W_P, torque-
    feedback sign and source, and activation); calling the object with a model of that structure closes
    it through that model's parameterized blocks, evaluated at s = j omega with the delay exact:
    ``Y = P_yr + P_yb Delta (I - P_vb Delta)^-1 P_vr``.
    """

    def __init__(self, structure: PeterkaModel, freq_hz, *, loop_broken: bool = False):
        self.structure = structure
        self.omega = 2.0 * np.pi * _check_frequencies(freq_hz)
        fixed = control.frd(_fixed_diagram(structure, loop_broken=loop_broken), self.omega)
        outputs = fixed.output_labels[: -len(BLOCK_INPUTS)]
        self.inputs = fixed.input_labels[: -len(BLOCK_OUTPUTS)]
        self.outputs = outputs
        self._p_yr = fixed[outputs, self.inputs]
        self._p_yb = fixed[outputs, list(BLOCK_OUTPUTS)]
        self._p_vr = fixed[list(BLOCK_INPUTS), self.inputs]
        self._p_vb = fixed[list(BLOCK_INPUTS), list(BLOCK_OUTPUTS)]

    def __call__(self, model: PeterkaModel) -> control.FrequencyResponseData:
        same = ("body", "activation", "torque_feedback_source", "torque_feedback_sign")
        if any(getattr(model, k) != getattr(self.structure, k) for k in same) or (
            model.controller.proprioceptive_weight != self.structure.controller.proprioceptive_weight
        ):
            raise ValueError(
                "the model's body, sensory weight, torque feedback or activation differ from the structure's"
            )
        blocks = _parameter_response(model, self.omega)
        # Delta (I - P_vb Delta)^-1 as negative feedback through -P_vb: FrequencyResponseData.feedback of
        # python-control 0.10.2 ignores its `sign` argument (always negative feedback).
        closed = self._p_yr + self._p_yb * control.feedback(blocks, -self._p_vb) * self._p_vr
        return control.frd(closed.frdata, self.omega, inputs=self.inputs, outputs=self.outputs)


def closed_loop_frequency_response(model: PeterkaModel, freq_hz) -> control.FrequencyResponseData:
    """Closed-loop frequency response from platform angle, with the delay exact.

    Parameters
    ----------
    model : PeterkaModel
    freq_hz : array_like
        Strictly increasing frequencies (Hz), > 0.

    Returns
    -------
    control.FrequencyResponseData
        Outputs :data:`OUTPUT_NAMES` (body angle / platform angle and ankle angle / platform angle in
        rad/rad; corrective ankle torque / platform angle in N·m/rad), input ``platform_angle``, frequencies
        ``omega`` in rad/s. The complex values are in ``.frdata`` with shape ``(3, 1, len(freq_hz))``.
    """
    return closed_loop_response(ExactResponse(model, freq_hz)(model))


def closed_loop_response(diagram: control.FrequencyResponseData) -> control.FrequencyResponseData:
    """The closed loop's :data:`OUTPUT_NAMES` per platform angle, from the diagram's exact response."""
    response = angle_response(diagram, INPUT_NAME, VELOCITY_INPUT_NAME)
    return control.frd(
        response.frdata[: len(OUTPUT_NAMES)],
        response.omega,
        inputs=[INPUT_NAME],
        outputs=list(OUTPUT_NAMES),
        name="peterka_exact",
    )


def loop_frequency_response(model: PeterkaModel, freq_hz) -> control.FrequencyResponseData:
    """Loop transfer (return ratio) at the ankle-torque actuator, with the delay exact.

    The loop is broken where the corrective torque acts on the body: ``L = -T_c / w`` for a torque ``w``
    acting in its place, platform still. The closed loop is stable iff ``1 + L(s)`` has no zeros in the
    right half plane (negative-feedback convention, as in ``control.stability_margins``). ``L`` has the
    body's unstable pole ``+sqrt(m g h / J)`` and, when the torque-feedback loop alone is unstable
    (``K_P K_T > 1``), more: count them before reading margins.

    Returns
    -------
    control.FrequencyResponseData
        SISO, input ``torque_injection``, output ``loop_return`` (N·m/N·m), ``omega`` in rad/s.
    """
    response = ExactResponse(model, freq_hz, loop_broken=True)(model)["loop_return", "torque_injection"]
    return control.frd(
        response.frdata,
        response.omega,
        inputs=["torque_injection"],
        outputs=["loop_return"],
        name="peterka_loop",
    )


def closed_loop_system(
    model: PeterkaModel,
    pade_order: int = DEFAULT_PADE_ORDER,
    *,
    outputs: Sequence[str] = ("body_angle", "ankle_angle"),
    platform_velocity_input: bool = False,
) -> control.StateSpace:
    """Closed loop with the delay replaced by its (n, n) Padé approximant (``control.pade``).

    Parameters
    ----------
    model : PeterkaModel
    pade_order : int
        Order ``n`` >= 1 of the Padé approximant (ignored when the delay is 0). The phase error of the
        delay alone is about ``(n!)^2 / ((2n)! (2n+1)!) (omega tau_d)^(2n+1)`` rad; the default 6 keeps it
        below 1e-9 rad over Peterka's band for tau_d = 0.1 s.
    outputs : sequence of str
        Subset of :data:`OUTPUT_NAMES`, in the order wanted. ``"ankle_torque"`` is available with the
        platform angle as the only input only if the torque response is proper (no passive damping and
        either activation dynamics or K_D = 0); otherwise ask for ``platform_velocity_input=True``.
    platform_velocity_input : bool
        If True, return the two-input system with inputs ``platform_angle`` (rad) and
        ``platform_velocity`` (rad/s), physical states, and all outputs available. The caller must feed a
        velocity consistent with the angle (its exact derivative). If False (default), the velocity is
        eliminated by the change of state ``xi = x - b_v theta_ss`` (``b_v`` = the velocity column of B):
        states with a non-zero ``b_v`` entry are then named ``*_shifted`` and are not physical.

    Returns
    -------
    control.StateSpace
        Continuous-time system; input ``platform_angle`` (and ``platform_velocity``); outputs as requested
        (rad, rad, N·m).
    """
    outputs = tuple(outputs)
    unknown = [o for o in outputs if o not in OUTPUT_NAMES]
    if not outputs or unknown or len(set(outputs)) != len(outputs):
        raise ValueError(
            f"outputs must be distinct names from {OUTPUT_NAMES}, got {outputs!r}"
            + (f" (unknown: {unknown})" if unknown else "")
        )
    whole = block_diagram(model, pade_order)
    part = whole[list(outputs), [INPUT_NAME, VELOCITY_INPUT_NAME]]
    diagram = control.ss(
        part.A,
        part.B,
        part.C,
        part.D,
        inputs=[INPUT_NAME, VELOCITY_INPUT_NAME],
        outputs=list(outputs),
        states=whole.state_labels,
        name="peterka_pade",
    )
    if platform_velocity_input:
        return diagram
    return _eliminate_velocity_input(diagram)


def _eliminate_velocity_input(sys: control.StateSpace) -> control.StateSpace:
    """The one-input form of a system driven by an angle and its exact derivative.

    With ``x' = A x + b_a u + b_v u'`` and ``y = C x + d_a u + d_v u'``, the state ``xi = x - b_v u``
    gives ``xi' = A xi + (b_a + A b_v) u`` and ``y = C xi + (d_a + C b_v) u + d_v u'``: proper in ``u``
    alone iff ``d_v = 0``.
    """
    a, b, c, d = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    b_a, b_v, d_a, d_v = b[:, 0], b[:, 1], d[:, 0], d[:, 1]
    scale = np.max(np.abs(d_a)) + np.max(np.abs(c)) + 1.0
    improper = [o for o, dv in zip(sys.output_labels, d_v, strict=True) if abs(dv) > 1e-12 * scale]
    if improper:
        raise ValueError(
            f"output(s) {improper} respond directly to the platform velocity (passive damping B_pas and the"
            " K_D path through the Padé feedthrough), so their response to the platform angle is improper;"
            " use platform_velocity_input=True or closed_loop_frequency_response"
        )
    states = [s if bv == 0.0 else f"{s}_shifted" for s, bv in zip(sys.state_labels, b_v, strict=True)]
    return control.ss(
        a,
        (b_a + a @ b_v)[:, np.newaxis],
        c,
        (d_a + c @ b_v)[:, np.newaxis],
        inputs=[sys.input_labels[0]],
        outputs=sys.output_labels,
        states=states,
        name=sys.name,
    )


def loop_transfer_system(model: PeterkaModel, pade_order: int = DEFAULT_PADE_ORDER) -> control.StateSpace:
    """Loop transfer ``L(s)`` with the delay as a Padé approximant (see :func:`loop_frequency_response`).

    Closing it with ``control.feedback(L, 1)`` gives the closed-loop poles.

    Returns
    -------
    control.StateSpace
        SISO, strictly proper, input ``torque_injection`` (N·m), output ``loop_return`` (N·m).
    """
    diagram = block_diagram(model, pade_order, loop_broken=True)
    return control.ss(diagram["loop_return", "torque_injection"], name="peterka_loop_pade")
