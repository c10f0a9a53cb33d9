"""The PD + torque-feedback balance network of McNeal & Hunt (after Hilts 2018), reconstructed.

The study's network figure is not available, so this is a reconstruction from its text, its Tables 1-2
and the FSA rules; docs/sns.md gives the reasoning. Every unknown is a field of :class:`BalanceDesign`.

Conventions
-----------
Ankle angle phi (body relative to foot), degrees, positive = counter-clockwise = forward lean. The CCW
half of the network (top of the study's figure) is active for phi > 0 and drives the muscle that makes a
clockwise, restoring torque: the posterior (calf) muscle. Outputs are named after the muscle they drive:
``motor_cw`` is the CCW half's Sum neuron, ``motor_ccw`` the CW half's. Each half senses the tension of
the muscle it drives.

Neurons (26; all E_r = -60 mV, G_m = 1 uS, C_m = 5 nF unless noted; U = V - E_r)
------------------------------------------------------------------------------------
==================  =======  ==================================================================
neuron              half     role
==================  =======  ==================================================================
theta_now           shared   input: I = theta_center + theta_gain * phi (nA)
theta_ref           shared   reference, tonic theta_center (10 nA -> -50 mV)
err_ccw / err_cw    ccw/cw   (theta_now - theta_ref)+ / (theta_ref - theta_now)+, FSA subtraction
Kp                  shared   P gain neuron, tonic Kp.I_tonic (Table 1)
Kp_inter            shared   multiplication interneuron, tonic R*G_m = 20 nA
KpE_ccw / KpE_cw    ccw/cw   P product err_x * Kp
fast / slow         shared   differentiator neurons fed by theta_now, C_m = tau_fast/slow * G_m
D_ccw / D_cw        ccw/cw   (fast - slow)+ / (slow - fast)+: signed angular velocity, FSA subtraction
Kd, Kd_inter        shared   D gain neuron (Kd.I_tonic) and its interneuron (20 nA)
KdE_ccw / KdE_cw    ccw/cw   D product D_x * Kd
tension_cw          ccw      input: CW (posterior) muscle tension, I = tension_gain * T
tension_ccw         cw       input: CCW (anterior) muscle tension
delay_ccw/delay_cw  ccw/cw   low-pass standing in for the neural delay, C_m = tau_delay * G_m
Kt, Kt_inter        shared   torque-feedback gain neuron (Kt.I_tonic) and its interneuron (20 nA)
KtE_ccw / KtE_cw    ccw/cw   Kt product delay_x * Kt
Sum_ccw / Sum_cw    ccw/cw   motor neurons: KpE_x + KdE_x (FSA addition), tonic sum_bias
==================  =======  ==================================================================

Synapses (35). "FSA" means designed here from the FSA rules and fixed; a group name means the value is
the study's (Table 2) and is a free parameter. ``#`` are the study's synapse numbers.

=============================  ========  ========================  ========
synapse                        group     rule                      study #
=============================  ========  ========================  ========
theta_now -> err_ccw           FSA       subtraction +             -
theta_ref -> err_ccw           FSA       subtraction -             -
theta_ref -> err_cw            FSA       subtraction +             -
theta_now -> err_cw            FSA       subtraction -             -
err_ccw -> KpE_ccw             Kp_exc    multiplication 1->4       5
err_cw -> KpE_cw               Kp_exc    multiplication 1->4       22
Kp -> Kp_inter                 Kp_inh    multiplication 2->3       16
Kp_inter -> KpE_ccw            Kp_inh    multiplication 3->4       17
Kp_inter -> KpE_cw             Kp_inh    multiplication 3->4       32
theta_now -> fast, slow        FSA       transmission 1            -
fast -> D_ccw, slow -> D_cw    FSA       subtraction +             -
slow -> D_ccw, fast -> D_cw    FSA       subtraction -             -
D_ccw -> KdE_ccw               Kd_exc    multiplication 1->4       10, 11
D_cw -> KdE_cw                 Kd_exc    multiplication 1->4       27, 28
Kd -> Kd_inter                 Kd_inh    multiplication 2->3       14
Kd_inter -> KdE_ccw            Kd_inh    multiplication 3->4       15
Kd_inter -> KdE_cw             Kd_inh    multiplication 3->4       31
KpE_x -> Sum_x                 FSA       addition                  -
KdE_x -> Sum_x                 FSA       addition                  -
tension_cw -> delay_ccw        FSA       transmission 1            -
tension_ccw -> delay_cw        FSA       transmission 1            -
delay_x -> KtE_x               FSA       transmission 1 (fixed)    -
Kt -> Kt_inter                 Kt_inh    multiplication 2->3       33
Kt_inter -> KtE_ccw            Kt_inh    multiplication 3->4       34
Kt_inter -> KtE_cw             Kt_inh    multiplication 3->4       38
KtE_ccw -> err_ccw             Kt_exc    positive feedback         35
KtE_cw -> err_cw               Kt_exc    positive feedback         40
KtE_ccw -> err_cw              Kt_hyp    positive feedback         36
KtE_cw -> err_ccw              Kt_hyp    positive feedback         39
=============================  ========  ========================  ========

The study lists two synapse numbers (10-11, 27-28) for the Kd excitatory group of each half; this
reconstruction has one excitatory synapse onto each D product, which carries both numbers.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from pipeline import units
from pipeline.sns import fsa
from pipeline.sns.model import NetworkSpec, ParameterGroup, SpecError

# ------------------------------------------------------------------------------------------------------
# The study's published numbers (McNeal & Hunt, Tables 1-2), in one place. Keys are the free-parameter
# names of the balance network.

#: Table 1 ("Hilts") and Table 2 ("Hilts") values: the FSA design the study started PSO from. The Kd
#: excitatory g_s (40 uS) was hand-tuned by the study before PSO.
STUDY_HILTS: Mapping[str, float] = MappingProxyType(
    {
        "Kp.I_tonic": 13.5,
        "Kd.I_tonic": 12.5,
        "Kt.I_tonic": 0.8,
        "Kp_exc.E_s": 134.0,
        "Kp_exc.g_max": 2.2,
        "Kp_inh.E_s": -60.0,
        "Kp_inh.g_max": 20.0,
        "Kd_exc.E_s": 134.0,
        "Kd_exc.g_max": 40.0,
        "Kd_inh.E_s": -60.0,
        "Kd_inh.g_max": 20.0,
        "Kt_exc.E_s": 134.0,
        "Kt_exc.g_max": 0.558,
        "Kt_inh.E_s": -61.0,
        "Kt_inh.g_max": 20.0,
        "Kt_hyp.E_s": -100.0,
        "Kt_hyp.g_max": 0.558,
    }
)
#: Table 1 and Table 2 "PSO" values: the study's optimized result.
STUDY_PSO: Mapping[str, float] = MappingProxyType(
    {
        "Kp.I_tonic": 1.42,
        "Kd.I_tonic": 4.2,
        "Kt.I_tonic": 0.08,
        "Kp_exc.E_s": 138.92,
        "Kp_exc.g_max": 2.29,
        "Kp_inh.E_s": -59.29,
        "Kp_inh.g_max": 19.64,
        "Kd_exc.E_s": 138.24,
        "Kd_exc.g_max": 43.48,
        "Kd_inh.E_s": -61.37,
        "Kd_inh.g_max": 20.19,
        "Kt_exc.E_s": 132.49,
        "Kt_exc.g_max": 0.585,
        "Kt_inh.E_s": -61.37,
        "Kt_inh.g_max": 21.68,
        "Kt_hyp.E_s": -96.17,
        "Kt_hyp.g_max": 0.560,
    }
)
#: The physiological range of each free parameter (inclusive; nA, mV, uS), wide enough to contain both
#: tables' values with generous margins, so that a search never needs to leave it (a search over
#: [0.05, 2] x the Hilts tonic currents, or +-20 % bands around either table, stays inside):
#:
#: - tonic currents 0..40 nA: a gain neuron is driven between rest and twice the FSA range above it
#:   (R * G_m = 20 nA); the tables' largest is 13.5 nA;
#: - reversal potentials -150..+200 mV: around the span of the ions that set synaptic reversal potentials
#:   (K+ near -100 mV to Ca2+ near +130 mV) with room for the tables' -100..+139 mV and a 20 % band;
#: - maximum conductances 0..500 uS: more than ten times the tables' largest (43.5 uS).
FREE_PARAMETER_RANGES: Mapping[str, tuple[float, float]] = MappingProxyType(
    {
        name: {"I_tonic": (0.0, 40.0), "E_s": (-150.0, 200.0), "g_max": (0.0, 500.0)}[name.split(".")[1]]
        for name in STUDY_HILTS
    }
)


def check_free_parameters(names, values) -> None:
    """Refuse free-parameter values outside :data:`FREE_PARAMETER_RANGES` (or not finite), naming the
    parameter, the value and the range; ``values`` is one vector or a batch (sets x parameters)."""
    X = np.atleast_2d(np.asarray(values, dtype=float))
    for j, name in enumerate(names):
        low, high = FREE_PARAMETER_RANGES[name]
        bad = ~((X[:, j] >= low) & (X[:, j] <= high))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            where = f" (set {k})" if len(X) > 1 else ""
            raise SpecError(
                f"free parameter {name} = {float(X[k, j])!r}{where} is outside its physiological range "
                f"[{low:g}, {high:g}] {_unit(name)}"
            )


def _unit(name: str) -> str:
    return {"I_tonic": units.CURRENT, "E_s": units.VOLTAGE, "g_max": units.CONDUCTANCE}[name.split(".")[1]]


#: Table 2's "diff (%)" column as printed (|PSO - Hilts| / |Hilts|, rounded by the authors).
STUDY_PSO_CHANGE_PERCENT: Mapping[str, float] = MappingProxyType(
    {
        "Kp_exc.E_s": 3.7,
        "Kp_exc.g_max": 4.3,
        "Kp_inh.E_s": 1.2,
        "Kp_inh.g_max": 1.8,
        "Kd_exc.E_s": 3.2,
        "Kd_exc.g_max": 4.3,
        "Kd_inh.E_s": 3.2,
        "Kd_inh.g_max": 0.9,
        "Kt_exc.E_s": 1.1,
        "Kt_exc.g_max": 4.8,
        "Kt_inh.E_s": 1.1,
        "Kt_inh.g_max": 8.4,
        "Kt_hyp.E_s": 3.8,
        "Kt_hyp.g_max": 0.3,
    }
)
#: The study's synapse numbers of each Table 2 group.
STUDY_SYNAPSE_NUMBERS: Mapping[str, tuple[int, ...]] = MappingProxyType(
    {
        "Kp_exc": (5, 22),
        "Kp_inh": (16, 17, 32),
        "Kd_exc": (10, 11, 27, 28),
        "Kd_inh": (14, 15, 31),
        "Kt_exc": (35, 40),
        "Kt_inh": (33, 34, 38),
        "Kt_hyp": (36, 39),
    }
)

#: The network's wiring alternatives (BalanceDesign fields), first = the reconstruction's original choice.
WIRING_CHOICES: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "gain_wiring": ("disinhibition", "shunt"),
        "differentiator_input": ("angle", "error"),
        "torque_feedback_target": ("error", "motor"),
        "torque_feedback_sign": ("positive", "negative"),
    }
)

#: Applied-current inputs of the balance network, in the column order of ``I_app``.
BALANCE_INPUTS = ("theta_now", "tension_cw", "tension_ccw")
#: Outputs (named after the muscle they drive) -> motor (Sum) neuron.
BALANCE_OUTPUTS = MappingProxyType({"motor_cw": "Sum_ccw", "motor_ccw": "Sum_cw"})
#: The graviceptive input neuron of the vestibular channel (BalanceDesign.vestibular_gain > 0).
VESTIBULAR_INPUT = "tilt_now"
#: The options of the structure that human sway data need (BalanceDesign fields; all off in the study's
#: network).
STRUCTURE_OPTIONS = ("transport_delay", "slow_torque_feedback", "vestibular")
#: The options of the fit to people (analysis.humanfit): the structure, and the motor neurons' tonic
#: drive (sum_bias_nA) as a fitted value under the tonic-activation penalty.
HUMAN_FIT_OPTIONS = STRUCTURE_OPTIONS + ("tonic_drive",)
#: The three tonic gain neurons optimized in the study's first PSO stage.
GAIN_NEURONS = ("Kp", "Kd", "Kt")
#: The seven synapse groups optimized in the second stage (E_s and g_s each).
SYNAPSE_GROUPS = tuple(STUDY_SYNAPSE_NUMBERS)


@dataclass(frozen=True, kw_only=True)
class BalanceDesign:
    """Every choice of the balance-network reconstruction, with documented defaults.

    Units: mV, nA, uS, nF, ms, degrees (angle), N (tension).

    Attributes
    ----------
    R : float
        FSA operating range, mV (study: 20).
    E_rest : float
        Resting potential of every neuron, mV (study: -60).
    G_m : float
        Leak conductance of every neuron, uS.
    C_m : float
        Capacitance of every neuron except fast/slow/delay, nF (tau = 5 ms).
    delta_E_excitatory, delta_E_inhibitory : float
        Reversal potentials (relative to rest) of the fixed FSA synapses, mV: +194 (E_s = 134 mV) and
        -40 (E_s = -100 mV), the values of the study's Table 2.
    theta_center_nA : float
        Current for phi = 0, nA; it is also theta_ref's tonic current, so upright is the reference.
        10 nA puts both at -50 mV, the middle of the range, as the study states.
    theta_gain_nA_per_deg : float
        Angle-to-current gain, nA/deg: 1 maps +-8 deg (the study's theta_max) onto 2..18 mV.
    tension_gain_nA_per_N : float or None
        Tension-to-current gain, nA/N. The plant owns the numbers: set it with
        :func:`tension_gain_for` from the plant's T_max (the static tension at theta_max), which then maps
        to R*G_m = 20 nA (U = R). Only :meth:`input_transducers` reads it.
    error_gain : float
        Gain of the error subtractions (theta_now - theta_ref).
    tau_fast_ms, tau_slow_ms : float
        Differentiator time constants, ms. The D gain of the motor neuron relative to its P gain is
        ~ (tau_slow - tau_fast) times the ratio of the two multiplication stages' gains, which at the
        study's values (Kd_exc g = 40 uS vs Kp_exc 2.2 uS) is ~16; tau_slow - tau_fast = 20 ms therefore
        gives K_D/K_P ~ 0.33 s, Peterka's ratio (see :func:`small_signal_gains`).
    tau_delay_ms : float
        Time constant of the torque-feedback low-pass ("delay") neurons, ms.
    tau_product_ms : float
        Time constant of the product neurons KpE_x, KdE_x, KtE_x, ms: the study's "lengthened time constants
        in the feedback gain loop" (5 ms: a standard neuron, no lengthening).
    tension_at_t_max_mV : float
        Sensory voltage U of a tension neuron at T_max, mV (R: T_max fills the operating range); sets the
        tension-to-current gain through :func:`tension_gain_for`.
    torque_transmission_gain : float
        Gain of the fixed FSA transmissions tension_x -> delay_x and delay_x -> KtE_x (not optimized).
    sum_gain_p, sum_gain_d : float
        FSA addition gains KpE_x -> Sum_x and KdE_x -> Sum_x.
    sum_bias_nA : float
        Tonic current of the Sum (motor) neurons, nA: their idle voltage is E_rest + sum_bias/G_m. 0 (idle
        at rest) follows the study; a higher idle raises the muscles' force slope but co-activates them.
    gain_wiring : {"disinhibition", "shunt"}
        How a tonic gain neuron sets its product's gain. "disinhibition" (FSA multiplication): the gain
        neuron silences an interneuron (tonic R*G_m) that shunts the product, so more tonic current raises
        the gain. "shunt": the gain neuron shunts the product itself through the group's "-" synapses, so
        more tonic current lowers the gain ("the parameter it attenuates"); there are no interneurons.
    differentiator_input : {"angle", "error"}
        What the D path differentiates: the signed angle theta_now (one shared fast/slow pair, one rectified
        difference per half) or each half's rectified error err_x (a fast/slow pair per half, rising error
        only).
    torque_feedback_target : {"error", "motor"}
        Where the Kt products project: onto the error neurons (Peterka's TF block turns torque into an
        orientation-error signal) or onto the Sum (motor) neurons.
    torque_feedback_sign : {"positive", "negative"}
        "positive": a half's sensed tension excites its own target neuron (synapses 35/40) and
        hyperpolarizes the other half's (36/39); "negative": the reverse.
    free_parameters : mapping
        Values of the 17 free parameters (3 tonic currents, 7 groups x {E_s, g_max}); default: the
        study's Hilts values :data:`STUDY_HILTS`.

    The structure that human sway data need (docs/analysis.md, "The SNS as a subject"). Each is off by
    default, and the network is then exactly the study's:

    transport_delay_ms : float
        Mean of a sensorimotor transport delay after the motor (Sum) neurons, ms (0: none): a chain of
        ``transport_delay_stages`` low-pass neurons (:func:`pipeline.sns.fsa.delay_chain`); the motor
        outputs are the chain's last neurons. After the motor neurons, as in Peterka's model, where the
        delay follows the PD + torque-feedback sum.
    transport_delay_stages : int
        Number of neurons in the delay chain.
    slow_torque_tau_ms : float
        Time constant of a slow torque-feedback path that no gain neuron shunts, ms (0: none; Peterka
        and Pasma: 10-20 s): per half, a neuron low-passes the signed difference of the two sensed
        tensions (the net torque's share of that half) and excites that half's error neuron (or the
        other half's, with ``torque_feedback_sign = "negative"``).
    slow_torque_gain : float
        Transmission gain of that path onto the error neuron.
    vestibular_gain : float
        Weight of a graviceptive (vestibular) channel relative to the proprioceptive one (0: none): a
        second input neuron senses the body-in-space angle with the ankle angle's transducer, its error
        against theta_ref is added to the proprioceptive error (FSA addition, gains 1 and this).
    reweighting_ratio : float
        Sensory reweighting with the vestibular channel (1: none): the rectified conflict between the
        two channels (|ankle angle - body-in-space angle|, the platform's tilt) is low-passed by a
        neuron of time constant ``reweighting_tau_ms`` that shunts the proprioceptive error
        (:func:`pipeline.sns.fsa.modulation`): at a conflict filling the operating range R, the
        proprioceptive weight is scaled by this ratio, so the weight falls as the stimulus grows.
    reweighting_tau_ms : float
        Time constant of the conflict neuron, ms.
    """

    R: float = fsa.R_MV
    E_rest: float = -60.0
    G_m: float = 1.0
    C_m: float = 5.0
    delta_E_excitatory: float = fsa.DELTA_E_EXCITATORY
    delta_E_inhibitory: float = fsa.DELTA_E_INHIBITORY
    theta_center_nA: float = 10.0
    theta_gain_nA_per_deg: float = 2.3
    tension_gain_nA_per_N: float | None = None
    error_gain: float = 1.0
    tau_fast_ms: float = 5.0
    tau_slow_ms: float = 34.0
    tau_delay_ms: float = 100.0
    tau_product_ms: float = 5.0
    tension_at_t_max_mV: float = fsa.R_MV
    torque_transmission_gain: float = 1.0
    sum_gain_p: float = 1.0
    sum_gain_d: float = 1.0
    sum_bias_nA: float = 6.3
    gain_wiring: str = "disinhibition"
    differentiator_input: str = "angle"
    torque_feedback_target: str = "error"
    torque_feedback_sign: str = "positive"
    free_parameters: Mapping[str, float] = field(default_factory=lambda: dict(STUDY_HILTS))
    transport_delay_ms: float = 0.0
    transport_delay_stages: int = 4
    slow_torque_tau_ms: float = 0.0
    slow_torque_gain: float = 0.5
    vestibular_gain: float = 0.0
    reweighting_ratio: float = 1.0
    reweighting_tau_ms: float = 3000.0

    def __post_init__(self):
        for name, allowed in WIRING_CHOICES.items():
            value = getattr(self, name)
            if value not in allowed:
                raise SpecError(f"BalanceDesign.{name} = {value!r}; expected one of {list(allowed)}")
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in ("free_parameters", "tension_gain_nA_per_N") or f.name in WIRING_CHOICES:
                continue
            if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
                raise SpecError(f"BalanceDesign.{f.name} must be a finite number, got {value!r}")
        for name in (
            "R",
            "G_m",
            "C_m",
            "theta_gain_nA_per_deg",
            "tau_fast_ms",
            "tau_slow_ms",
            "tau_delay_ms",
            "tau_product_ms",
            "tension_at_t_max_mV",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise SpecError(f"BalanceDesign.{name} must be a positive number, got {value!r}")
        if not self.tau_slow_ms > self.tau_fast_ms:
            raise SpecError(
                f"BalanceDesign: tau_slow_ms = {self.tau_slow_ms} must exceed tau_fast_ms = "
                f"{self.tau_fast_ms} (their difference is the differentiator's gain)"
            )
        if self.tension_gain_nA_per_N is not None and not (
            np.isfinite(self.tension_gain_nA_per_N) and self.tension_gain_nA_per_N > 0
        ):
            raise SpecError(
                "BalanceDesign.tension_gain_nA_per_N must be positive (nA/N), got "
                f"{self.tension_gain_nA_per_N!r}"
            )
        missing = sorted(set(STUDY_HILTS) - set(self.free_parameters))
        unknown = sorted(set(self.free_parameters) - set(STUDY_HILTS))
        if missing or unknown:
            raise SpecError(
                f"BalanceDesign.free_parameters must set exactly {list(STUDY_HILTS)}; missing {missing}, "
                f"unknown {unknown}"
            )
        check_free_parameters(list(self.free_parameters), list(self.free_parameters.values()))
        object.__setattr__(self, "free_parameters", dict(self.free_parameters))
        for name in ("transport_delay_ms", "slow_torque_tau_ms", "vestibular_gain"):
            if getattr(self, name) < 0:
                raise SpecError(f"BalanceDesign.{name} must be >= 0 (0: off), got {getattr(self, name)!r}")
        for name in ("slow_torque_gain", "reweighting_tau_ms"):
            if not getattr(self, name) > 0:
                raise SpecError(f"BalanceDesign.{name} must be positive, got {getattr(self, name)!r}")
        if not 0 < self.reweighting_ratio <= 1:
            raise SpecError(
                f"BalanceDesign.reweighting_ratio = {self.reweighting_ratio!r}; expected a ratio in (0, 1] "
                "(1: no reweighting)"
            )
        stages = self.transport_delay_stages
        if not (float(stages).is_integer() and stages >= 1):
            raise SpecError(
                f"BalanceDesign.transport_delay_stages must be a whole number >= 1, got {stages!r}"
            )
        object.__setattr__(self, "transport_delay_stages", int(stages))

    @property
    def structure(self) -> tuple[str, ...]:
        """The options of the human-data structure that are on (:data:`STRUCTURE_OPTIONS` names)."""
        on = {
            "transport_delay": self.transport_delay_ms > 0,
            "slow_torque_feedback": self.slow_torque_tau_ms > 0,
            "vestibular": self.vestibular_gain > 0,
        }
        return tuple(name for name in STRUCTURE_OPTIONS if on.get(name))

    @property
    def input_names(self) -> tuple[str, ...]:
        """The network's applied-current inputs, in column order: :data:`BALANCE_INPUTS`, then the
        vestibular input when that channel is on."""
        return BALANCE_INPUTS + ((VESTIBULAR_INPUT,) if self.vestibular_gain > 0 else ())

    @property
    def outputs(self) -> dict[str, str]:
        """Output -> neuron: the motor neurons, or the delay chain's last neurons."""
        if self.transport_delay_ms <= 0:
            return dict(BALANCE_OUTPUTS)
        last = f"transport{self.transport_delay_stages}"
        return {out: f"{last}_{motor.removeprefix('Sum_')}" for out, motor in BALANCE_OUTPUTS.items()}

    def input_transducers(self) -> dict[str, tuple[float, float, str]]:
        """How each input neuron senses its signal: {input: (gain, offset, unit)}, applied current (nA) =
        gain * signal + offset with the signal in `unit`, in :data:`BALANCE_INPUTS` order. The one place
        these numbers are read (input_currents, and the plant-to-SNS map of pipeline.study.signals)."""
        if self.tension_gain_nA_per_N is None:
            raise SpecError(
                "BalanceDesign.tension_gain_nA_per_N is not set: pass tension_gain_for(T_max) with the "
                "plant's T_max (the static tension at theta_max)"
            )
        angle = (self.theta_gain_nA_per_deg, self.theta_center_nA, "deg")
        transducers = {
            "theta_now": angle,
            "tension_cw": (self.tension_gain_nA_per_N, 0.0, "N"),
            "tension_ccw": (self.tension_gain_nA_per_N, 0.0, "N"),
            VESTIBULAR_INPUT: angle,  # body in space, sensed on the ankle angle's scale
        }
        return {name: transducers[name] for name in self.input_names}

    def input_currents(self, phi_deg, tension_cw_N, tension_ccw_N, body_angle_deg=None) -> np.ndarray:
        """Applied currents (nA) for the inputs, shape (..., n_inputs) in :attr:`input_names` order.

        Parameters
        ----------
        phi_deg : array_like
            Ankle angle, degrees (positive = CCW = forward lean).
        tension_cw_N, tension_ccw_N : array_like
            Tensions of the CW (posterior) and CCW (anterior) muscles, N.
        body_angle_deg : array_like, optional
            Body-in-space angle, degrees: needed (only) with the vestibular channel.
        """
        transducers = self.input_transducers()
        sensed = [phi_deg, tension_cw_N, tension_ccw_N]
        if VESTIBULAR_INPUT in transducers:
            if body_angle_deg is None:
                raise SpecError("the vestibular channel senses the body-in-space angle: pass body_angle_deg")
            sensed.append(body_angle_deg)
        signals = np.broadcast_arrays(*(np.asarray(v, float) for v in sensed))
        return np.stack(
            [
                gain * signal + offset
                for (gain, offset, _), signal in zip(transducers.values(), signals, strict=True)
            ],
            axis=-1,
        )

    def to_dict(self) -> dict:
        return dataclasses.asdict(self) | {"free_parameters": dict(self.free_parameters)}


def tension_gain_for(t_max_N: float, design: BalanceDesign | None = None) -> float:
    """Tension-to-current gain (nA/N) that puts a tension neuron at U = tension_at_t_max_mV for "
    "``t_max_N``."""
    if not (np.isfinite(t_max_N) and t_max_N > 0):
        raise SpecError(f"T_max must be a positive tension in N, got {t_max_N!r}")
    design = BalanceDesign() if design is None else design
    return design.tension_at_t_max_mV * design.G_m / t_max_N


def build_balance_network(design: BalanceDesign | None = None) -> NetworkSpec:
    """The balance network's spec for ``design`` (default: :class:`BalanceDesign` ()).

    Its free parameters are exactly ``Kp.I_tonic, Kd.I_tonic, Kt.I_tonic`` and ``{group}.E_s,
    {group}.g_max`` for the seven :data:`SYNAPSE_GROUPS`, set to ``design.free_parameters``.
    """
    d = BalanceDesign() if design is None else design
    fp = d.free_parameters
    R, E_r, G_m = d.R, d.E_rest, d.G_m
    b = fsa.NetworkBuilder(R=R)

    def neuron(name, *, C_m=d.C_m, I_tonic=0.0):
        return b.neuron(name, C_m=C_m, G_m=G_m, E_r=E_r, I_tonic=I_tonic)

    def study(group: str) -> fsa.SynapseDesign:
        # The groups' E_s are absolute in the study; every postsynaptic neuron rests at E_rest.
        return fsa.SynapseDesign(g_max=fp[f"{group}.g_max"], delta_E=fp[f"{group}.E_s"] - E_r)

    mult = fsa.multiplication(R=R, G_m=G_m)  # only its interneuron bias is used; the rest is the study's
    transmit = fsa.transmission(d.torque_transmission_gain, R=R, G_m_post=G_m, delta_E=d.delta_E_excitatory)
    sub = fsa.subtraction(
        d.error_gain,
        R=R,
        G_m_post=G_m,
        delta_E_excitatory=d.delta_E_excitatory,
        delta_E_inhibitory=d.delta_E_inhibitory,
    )
    diff = fsa.differentiation(
        d.tau_slow_ms - d.tau_fast_ms,
        tau_fast=d.tau_fast_ms,
        R=R,
        G_m=G_m,
        delta_E_excitatory=d.delta_E_excitatory,
        delta_E_inhibitory=d.delta_E_inhibitory,
    )
    add_p, add_d = fsa.addition([d.sum_gain_p, d.sum_gain_d], R=R, G_m_post=G_m, delta_E=d.delta_E_excitatory)
    difference = fsa.subtraction(  # unit-gain differences of the conflict and slow torque paths
        1.0,
        R=R,
        G_m_post=G_m,
        delta_E_excitatory=d.delta_E_excitatory,
        delta_E_inhibitory=d.delta_E_inhibitory,
    )

    disinhibition = d.gain_wiring == "disinhibition"
    per_half_differentiator = d.differentiator_input == "error"
    sensed = {"ccw": "tension_cw", "cw": "tension_ccw"}  # each half senses the muscle it drives
    other = {"ccw": "cw", "cw": "ccw"}
    halves = ("ccw", "cw")

    vestibular = d.vestibular_gain > 0
    reweighting = vestibular and d.reweighting_ratio < 1
    slow_torque = d.slow_torque_tau_ms > 0
    delay = (  # exact at the motor neurons' idle voltage, which the chain then passes unchanged
        fsa.delay_chain(
            d.transport_delay_ms,
            d.transport_delay_stages,
            operating_mV=min(d.sum_bias_nA / G_m, R),
            R=R,
            G_m=G_m,
            delta_E_excitatory=d.delta_E_excitatory,
        )
        if d.transport_delay_ms > 0
        else None
    )

    # Shared neurons.
    neuron("theta_now")
    if vestibular:
        neuron(VESTIBULAR_INPUT)
    neuron("theta_ref", I_tonic=d.theta_center_nA)
    if reweighting:
        neuron("conflict", C_m=d.reweighting_tau_ms * G_m)
    for gain in GAIN_NEURONS:
        neuron(gain, I_tonic=fp[f"{gain}.I_tonic"])
        if disinhibition:
            neuron(f"{gain}_inter", I_tonic=mult.inter_tonic)
    for suffix in [f"_{x}" for x in halves] if per_half_differentiator else [""]:
        neuron(f"fast{suffix}", C_m=diff.C_fast)
        neuron(f"slow{suffix}", C_m=diff.C_slow)
    # Per-half neurons.
    for x in halves:
        for role in ("err", "D"):
            neuron(f"{role}_{x}")
        for role in ("KpE", "KdE", "KtE"):
            neuron(f"{role}_{x}", C_m=d.tau_product_ms * G_m)
        neuron(sensed[x])
        neuron(f"delay_{x}", C_m=d.tau_delay_ms * G_m)
        neuron(f"Sum_{x}", I_tonic=d.sum_bias_nA)
        if vestibular:
            for role in ("prop", "vest"):
                neuron(f"{role}_{x}")
        if reweighting:
            neuron(f"conf_{x}")
        if slow_torque:
            neuron(f"slowT_{x}", C_m=d.slow_torque_tau_ms * G_m)
        for k in range(1, delay.stages + 1) if delay else ():
            neuron(f"transport{k}_{x}", C_m=delay.C_m)

    numbers = {  # study synapse numbers, CCW half / CW half
        "Kp_exc": {"ccw": (5,), "cw": (22,)},
        "Kp_inter": {"ccw": (17,), "cw": (32,)},
        "Kd_exc": {"ccw": (10, 11), "cw": (27, 28)},
        "Kd_inter": {"ccw": (15,), "cw": (31,)},
        "Kt_inter": {"ccw": (34,), "cw": (38,)},
        "Kt_exc": {"ccw": (35,), "cw": (40,)},
        "Kt_hyp": {"ccw": (36,), "cw": (39,)},
    }
    shared_numbers = {"Kp": (16,), "Kd": (14,), "Kt": (33,)}
    members: dict[str, list[str]] = {g: [] for g in SYNAPSE_GROUPS}

    def grouped(group, pre, post, design, nums=()):
        members[group].append(b.synapse(pre, post, design, study_numbers=nums))

    # Errors: err_ccw = (theta_now - theta_ref)+, err_cw = (theta_ref - theta_now)+. With the vestibular
    # channel these are the proprioceptive errors prop_x, added to the graviceptive ones vest_x.
    proprioceptive = "prop" if vestibular else "err"
    b.synapse("theta_now", f"{proprioceptive}_ccw", sub[0])
    b.synapse("theta_ref", f"{proprioceptive}_ccw", sub[1])
    b.synapse("theta_ref", f"{proprioceptive}_cw", sub[0])
    b.synapse("theta_now", f"{proprioceptive}_cw", sub[1])
    if vestibular:
        b.synapse(VESTIBULAR_INPUT, "vest_ccw", sub[0])
        b.synapse("theta_ref", "vest_ccw", sub[1])
        b.synapse("theta_ref", "vest_cw", sub[0])
        b.synapse(VESTIBULAR_INPUT, "vest_cw", sub[1])
        add_prop, add_vest = fsa.addition(
            [1.0, d.vestibular_gain], R=R, G_m_post=G_m, delta_E=d.delta_E_excitatory
        )
        for x in halves:
            b.synapse(f"prop_{x}", f"err_{x}", add_prop)
            b.synapse(f"vest_{x}", f"err_{x}", add_vest)
    if reweighting:
        # The conflict |theta_now - tilt_now| (the platform's tilt), rectified per side, summed and
        # low-passed by the conflict neuron, which shunts (divides) the proprioceptive errors.
        b.synapse("theta_now", "conf_ccw", difference[0])
        b.synapse(VESTIBULAR_INPUT, "conf_ccw", difference[1])
        b.synapse(VESTIBULAR_INPUT, "conf_cw", difference[0])
        b.synapse("theta_now", "conf_cw", difference[1])
        to_conflict = fsa.addition([1.0, 1.0], R=R, G_m_post=G_m, delta_E=d.delta_E_excitatory)
        for x, design in zip(halves, to_conflict, strict=True):
            b.synapse(f"conf_{x}", "conflict", design)
        shunt = fsa.modulation(d.reweighting_ratio, G_m_post=G_m)
        for x in halves:
            b.synapse("conflict", f"prop_{x}", shunt)
    # Differentiator: fast and slow transmissions of the input, then rectified differences.
    if per_half_differentiator:  # each half's error, rising only
        for x in halves:
            b.synapse(f"err_{x}", f"fast_{x}", diff.to_fast)
            b.synapse(f"err_{x}", f"slow_{x}", diff.to_slow)
            b.synapse(f"fast_{x}", f"D_{x}", diff.fast_to_out)
            b.synapse(f"slow_{x}", f"D_{x}", diff.slow_to_out)
    else:  # the signed angle (shared), one rectified difference per half
        b.synapse("theta_now", "fast", diff.to_fast)
        b.synapse("theta_now", "slow", diff.to_slow)
        b.synapse("fast", "D_ccw", diff.fast_to_out)
        b.synapse("slow", "D_ccw", diff.slow_to_out)
        b.synapse("slow", "D_cw", diff.fast_to_out)
        b.synapse("fast", "D_cw", diff.slow_to_out)
    # Gain circuits. Disinhibition: the gain neuron silences its interneuron (shared synapses 16, 14, 33),
    # which shunts the products; shunt: the gain neuron shunts the products itself.
    for gain in GAIN_NEURONS:
        if disinhibition:
            grouped(f"{gain}_inh", gain, f"{gain}_inter", study(f"{gain}_inh"), shared_numbers[gain])
    shunting = {gain: f"{gain}_inter" if disinhibition else gain for gain in GAIN_NEURONS}
    feedback_target = "err" if d.torque_feedback_target == "error" else "Sum"
    positive = d.torque_feedback_sign == "positive"
    for x in halves:
        # P, D and Kt products.
        grouped("Kp_exc", f"err_{x}", f"KpE_{x}", study("Kp_exc"), numbers["Kp_exc"][x])
        grouped("Kp_inh", shunting["Kp"], f"KpE_{x}", study("Kp_inh"), numbers["Kp_inter"][x])
        grouped("Kd_exc", f"D_{x}", f"KdE_{x}", study("Kd_exc"), numbers["Kd_exc"][x])
        grouped("Kd_inh", shunting["Kd"], f"KdE_{x}", study("Kd_inh"), numbers["Kd_inter"][x])
        b.synapse(sensed[x], f"delay_{x}", transmit)
        b.synapse(f"delay_{x}", f"KtE_{x}", transmit)
        grouped("Kt_inh", shunting["Kt"], f"KtE_{x}", study("Kt_inh"), numbers["Kt_inter"][x])
        # Torque feedback: positive = more tension of the driven muscle -> more drive on this side.
        excited, hyperpolarized = (x, other[x]) if positive else (other[x], x)
        grouped("Kt_exc", f"KtE_{x}", f"{feedback_target}_{excited}", study("Kt_exc"), numbers["Kt_exc"][x])
        grouped(
            "Kt_hyp",
            f"KtE_{x}",
            f"{feedback_target}_{hyperpolarized}",
            study("Kt_hyp"),
            numbers["Kt_hyp"][x],
        )
        # Motor (Sum) neuron.
        b.synapse(f"KpE_{x}", f"Sum_{x}", add_p)
        b.synapse(f"KdE_{x}", f"Sum_{x}", add_d)
        if slow_torque:
            # (T_driven - T_other)+ of this half, low-passed; onto the error neuron the Kt path excites
            b.synapse(sensed[x], f"slowT_{x}", difference[0])
            b.synapse(sensed[other[x]], f"slowT_{x}", difference[1])
            slow = fsa.transmission(d.slow_torque_gain, R=R, G_m_post=G_m, delta_E=d.delta_E_excitatory)
            b.synapse(f"slowT_{x}", f"err_{excited}", slow)
        previous = f"Sum_{x}"
        for k in range(1, delay.stages + 1) if delay else ():
            b.synapse(previous, f"transport{k}_{x}", delay.link)
            previous = f"transport{k}_{x}"

    groups = [
        ParameterGroup(g, "neuron", (g,), ("I_tonic",), f"tonic stimulus of the {g} gain neuron (Table 1)")
        for g in GAIN_NEURONS
    ] + [
        ParameterGroup(
            g,
            "synapse",
            tuple(members[g]),
            ("E_s", "g_max"),
            f"Table 2 group, study synapses {', '.join(map(str, STUDY_SYNAPSE_NUMBERS[g]))}",
        )
        for g in SYNAPSE_GROUPS
    ]
    return b.build(
        inputs=d.input_names,
        outputs=d.outputs,
        groups=groups,
        metadata={
            "description": "McNeal & Hunt PD + torque-feedback balance SNS (reconstruction); see docs/sns.md",
            "design": d.to_dict(),
            "halves": _halves(b),
            "layout": _layout(b),
        },
    )


def _halves(b: fsa.NetworkBuilder) -> dict[str, str]:
    """Which half each neuron belongs to: the ``_ccw``/``_cw`` suffix, or the muscle sensed."""
    sensed = {"tension_cw": "ccw", "tension_ccw": "cw"}
    return {
        n: sensed.get(n) or ("ccw" if n.endswith("_ccw") else "cw" if n.endswith("_cw") else "shared")
        for n in b.neuron_names()
    }


def _layout(b: fsa.NetworkBuilder) -> dict[str, list[float]]:
    """Diagram positions of the neurons this wiring has (a delay chain's stages to the right of the motor
    neurons)."""
    positions = {}
    for n in b.neuron_names():
        if n.startswith("transport"):
            stage, half = n.removeprefix("transport").split("_")
            column, row = _LAYOUT[f"Sum_{half}"]
            positions[n] = [column + 0.7 * int(stage), row]
        else:
            positions[n] = _LAYOUT[n]
    return positions


# Diagram positions (column, row): the CCW half on top, shared neurons in the middle, the CW half
# mirrored below, as in the study's figure.
_LAYOUT = {
    "tension_cw": [0, 0],
    "delay_ccw": [1, 0],
    "KtE_ccw": [2, 0],
    "err_ccw": [3, 1],
    "KpE_ccw": [4, 1],
    "Sum_ccw": [6, 1.5],
    "D_ccw": [3.5, 2.2],
    "KdE_ccw": [5, 2.2],
    "Kt": [1, 2.3],
    "Kt_inter": [2, 3],
    "theta_ref": [0, 3.9],
    "Kp": [3, 4],
    "Kp_inter": [4, 4],
    "Kd_inter": [5, 4],
    "Kd": [6, 4],
    "fast": [1.5, 4.3],
    "theta_now": [0, 4.7],
    "slow": [1.5, 5.1],
    "fast_ccw": [2.5, 1.9],
    "slow_ccw": [2.5, 2.5],
    "fast_cw": [2.5, 6.1],
    "slow_cw": [2.5, 6.7],
    "D_cw": [3.5, 5.8],
    "KdE_cw": [5, 5.8],
    "Sum_cw": [6, 6.5],
    "err_cw": [3, 7],
    "KpE_cw": [4, 7],
    "tension_ccw": [0, 8],
    "delay_cw": [1, 8],
    "KtE_cw": [2, 8],
    # the structure options (BalanceDesign.structure)
    "slowT_ccw": [1, 0.8],
    "slowT_cw": [1, 7.2],
    "tilt_now": [0, 5.6],
    "conflict": [0.7, 6.3],
    "conf_ccw": [1.3, 1.6],
    "conf_cw": [1.3, 6.4],
    "prop_ccw": [2.3, 1.2],
    "prop_cw": [2.3, 6.8],
    "vest_ccw": [2.3, 0.4],
    "vest_cw": [2.3, 7.6],
}


@dataclass(frozen=True)
class SmallSignalGains:
    """Small-signal gains of the CCW half's motor neuron at upright (phi -> 0+, no tension, at rest).

    Attributes
    ----------
    K_P : float
        mV of motor-neuron voltage per degree of angle.
    K_D : float
        mV per deg/s of angular velocity (slow ramps).
    K_D_over_K_P : float
        s; compare Peterka's K_D/K_P ~ 0.3 s.
    p_product_gain, d_product_gain : float
        Small-signal gains of the P and D multiplication stages (mV/mV), whose ratio sets how strongly the
        differentiator's time constants are amplified relative to the P path.
    motor_idle : float
        Motor-neuron voltage at upright, mV (absolute).
    """

    K_P: float
    K_D: float
    K_D_over_K_P: float
    p_product_gain: float
    d_product_gain: float
    motor_idle: float


def small_signal_gains(design: BalanceDesign | None = None) -> SmallSignalGains:
    """Closed-form P and D gains of the balance network at upright, derived from the FSA steady states.

    Each neuron settles at ``U = N/D`` with ``N = I + sum g_i u_i dE_i`` and ``D = G_m + sum g_i u_i``;
    a small change of a presynaptic voltage moves it by ``g (dE - U) / (D R)`` per mV while that
    synapse's activation lies inside (0, 1) (one-sided at the threshold, where the network sits at
    upright). A slow ramp of slope r makes a first-order neuron lag by r C_m/D, so the differentiator
    outputs ``r (tau_slow - tau_fast) / D_transmission`` before its subtraction stage. Assumes the
    torque-feedback products are silent at zero tension (checked).
    """
    d = BalanceDesign() if design is None else design
    if d.structure:
        raise SpecError(
            f"small_signal_gains derives the study's network; this design adds {list(d.structure)} "
            "(linearize the closed loop instead: python -m analysis linearize)"
        )
    fp, R, G, E_r = d.free_parameters, d.R, d.G_m, d.E_rest
    exc_sub, inh_sub = fsa.subtraction(
        d.error_gain,
        R=R,
        G_m_post=G,
        delta_E_excitatory=d.delta_E_excitatory,
        delta_E_inhibitory=d.delta_E_inhibitory,
    )
    tr = fsa.transmission(1.0, R=R, G_m_post=G, delta_E=d.delta_E_excitatory)
    add_p, add_d = fsa.addition([d.sum_gain_p, d.sum_gain_d], R=R, G_m_post=G, delta_E=d.delta_E_excitatory)
    inter_tonic = fsa.multiplication(R=R, G_m=G).inter_tonic

    def act(U):
        return min(max(U / R, 0.0), 1.0)

    def passes(U):  # does a synapse from a neuron at U transmit small increases? (one-sided at 0)
        return 1.0 if 0.0 <= U < R else 0.0

    def product(gain_neuron: str, exc_group: str, inh_group: str):
        """Rest voltage, denominator and small-signal gain of a product neuron whose input 1 is at rest."""
        u_gain = act(fp[f"{gain_neuron}.I_tonic"] / G)
        g23, dE23 = fp[f"{inh_group}.g_max"], fp[f"{inh_group}.E_s"] - E_r
        U3 = (inter_tonic + g23 * u_gain * dE23) / (G + g23 * u_gain)
        g34u3 = g23 * act(U3)  # the group ties 2->3 and 3->4
        U4 = g34u3 * dE23 / (G + g34u3)
        D4 = G + g34u3
        g14, dE14 = fp[f"{exc_group}.g_max"], fp[f"{exc_group}.E_s"] - E_r
        return U4, D4, g14 * (dE14 - U4) / (D4 * R)

    # theta_now and theta_ref at upright.
    U_c = d.theta_center_nA / G
    u_c = act(U_c)
    dU_now_per_deg = d.theta_gain_nA_per_deg / G
    # Error neuron (U = 0 at upright when the two inputs match).
    D_err = G + exc_sub.g_max * u_c + inh_sub.g_max * u_c
    U_err = (exc_sub.g_max * u_c * exc_sub.delta_E + inh_sub.g_max * u_c * inh_sub.delta_E) / D_err
    s_err = exc_sub.g_max * (exc_sub.delta_E - U_err) / (D_err * R) * passes(U_err)
    # Torque feedback must be silent at zero tension for the chain below to hold.
    U_KtE, _, _ = product("Kt", "Kt_exc", "Kt_inh")
    if U_KtE > 0:
        raise SpecError(
            f"small_signal_gains assumes silent torque feedback at zero tension; KtE rests at {U_KtE} mV"
        )
    # P and D products.
    U_KpE, _, s_KpE = product("Kp", "Kp_exc", "Kp_inh")
    U_KdE, _, s_KdE = product("Kd", "Kd_exc", "Kd_inh")
    # Differentiator: fast and slow at the transmitted center voltage, D = 0 there.
    D_t = G + tr.g_max * u_c
    U_t = tr.g_max * u_c * tr.delta_E / D_t
    s_t = tr.g_max * (tr.delta_E - U_t) / (D_t * R)
    lag_difference_ms = (d.tau_slow_ms - d.tau_fast_ms) * G / D_t  # C_m = tau G_m, effective tau = C_m/D_t
    D_D = G + (exc_sub.g_max + inh_sub.g_max) * act(U_t)
    s_D = exc_sub.g_max * exc_sub.delta_E / (D_D * R)  # the D neuron sits at U = 0
    # Sum (motor) neuron.
    u_p, u_d = act(U_KpE), act(U_KdE)
    D_sum = G + add_p.g_max * u_p + add_d.g_max * u_d
    U_sum = (d.sum_bias_nA + add_p.g_max * u_p * add_p.delta_E + add_d.g_max * u_d * add_d.delta_E) / D_sum
    s_sum_p = add_p.g_max * (add_p.delta_E - U_sum) / (D_sum * R) * passes(U_KpE)
    s_sum_d = add_d.g_max * (add_d.delta_E - U_sum) / (D_sum * R) * passes(U_KdE)

    K_P = dU_now_per_deg * s_err * s_KpE * s_sum_p
    K_D = dU_now_per_deg / units.MS_PER_S * s_t * lag_difference_ms * s_D * s_KdE * s_sum_d
    return SmallSignalGains(
        K_P=K_P,
        K_D=K_D,
        K_D_over_K_P=K_D / K_P if K_P else float("inf"),
        p_product_gain=s_KpE,
        d_product_gain=s_KdE,
        motor_idle=E_r + U_sum,
    )
