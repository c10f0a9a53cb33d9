"""Functional Subnetwork Approach design rules (Szczecinski, Hunt & Quinn 2017).

Each rule turns an intended operation into synapse (and neuron) parameters and refuses requests the
neuron model cannot meet. Synapse designs are returned as (g_max, delta_E) with ``delta_E = E_s -
E_r(post)``; :class:`NetworkBuilder` turns them into :class:`~pipeline.sns.model.Synapse` objects with
the FSA thresholds ``E_lo = E_r(pre)`` and ``E_hi = E_r(pre) + R``, so that a synapse's activation is
``clip(U_pre/R, 0, 1)`` with ``U = V - E_r``.

All rules rest on the steady state of a postsynaptic neuron with applied current I and graded inputs
of activations u_i = clip(U_pre,i/R, 0, 1)::

    U* = (I + sum_i g_i u_i delta_E_i) / (G_m + sum_i g_i u_i)

Units: mV, nA, uS, nF, ms. The rules are exact at the ends of the operating range (u = 0 and u = 1) and
approximate in between (the curves are hyperbolic); tests/sns/test_fsa.py simulates every subnetwork
and states its error over the range R.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from pipeline.sns.model import NetworkSpec, Neuron, ParameterGroup, SpecError, Synapse

#: Operating range of every FSA subnetwork, mV (McNeal & Hunt; SNS-Toolbox and AARL default).
R_MV = 20.0
#: Largest excitatory reversal potential relative to rest, mV (AARL dE_SYN_MAXIMUM; E_s = 134 mV at
#: E_r = -60 mV, as in the study's Table 2).
DELTA_E_EXCITATORY = 194.0
#: Hyperpolarizing reversal potential relative to rest, mV (AARL dE_SYN_MINIMUM; E_s = -100 mV).
DELTA_E_INHIBITORY = -40.0
#: "Small negative" reversal potential for multiplication interneurons, mV (AARL; E_s = -61 mV).
DELTA_E_SMALL_NEGATIVE = -1.0
#: Purely shunting (modulatory) synapse, mV.
DELTA_E_MODULATORY = 0.0


class DesignError(SpecError):
    """An FSA rule was asked for something the neuron model cannot do."""


@dataclass(frozen=True)
class SynapseDesign:
    """A synapse as the FSA designs it.

    Attributes
    ----------
    g_max : float
        Maximum conductance, uS.
    delta_E : float
        Reversal potential relative to the postsynaptic resting potential, mV.
    """

    g_max: float
    delta_E: float


def _finite(what: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise DesignError(f"{what} must be a finite number, got {value!r}")
    return float(value)


def _positive(what: str, value: float, unit: str) -> float:
    value = _finite(what, value)
    if value <= 0:
        raise DesignError(f"{what} must be positive, got {value!r} {unit}")
    return value


def transmission(
    gain: float,
    *,
    R: float = R_MV,
    G_m_post: float = 1.0,
    delta_E: float = DELTA_E_EXCITATORY,
    I_app_post: float = 0.0,
) -> SynapseDesign:
    """Signal transmission: ``U_post = gain * U_pre`` (exact at U_pre = 0 and U_pre = R).

    ``g = (gain G_m R - I_app) / (delta_E - gain R)``, from requiring ``U_post = gain R`` when the synapse
    is fully active. With ``I_app_post = 0`` the post neuron rests at 0 when U_pre = 0. A positive gain
    needs ``delta_E > gain R``; a negative gain (inverting transmission) needs ``delta_E < gain R``.

    Parameters
    ----------
    gain : float
        Intended gain (dimensionless, non-zero).
    R : float
        Operating range, mV.
    G_m_post : float
        Leak conductance of the postsynaptic neuron, uS.
    delta_E : float
        Synaptic reversal potential relative to the postsynaptic rest, mV.
    I_app_post : float
        Constant current into the postsynaptic neuron, nA.
    """
    gain = _finite("transmission gain", gain)
    R = _positive("operating range R", R, "mV")
    G_m_post = _positive("postsynaptic G_m", G_m_post, "uS")
    delta_E = _finite("delta_E", delta_E)
    I_app_post = _finite("postsynaptic applied current", I_app_post)
    if gain == 0:
        raise DesignError("transmission gain 0 needs no synapse")
    denominator = delta_E - gain * R
    g = (gain * G_m_post * R - I_app_post) / denominator if denominator != 0 else math.inf
    if not (math.isfinite(g) and g > 0):
        if I_app_post == 0 and gain > 0:
            raise DesignError(
                f"transmission gain {gain} is impossible with delta_E = {delta_E} mV over R = {R} mV: it "
                f"needs delta_E > gain*R = {gain * R} mV (the gain must stay below delta_E/R = "
                f"{delta_E / R:.4g})"
            )
        if I_app_post == 0 and gain < 0:
            raise DesignError(
                f"inverting transmission gain {gain} is impossible with delta_E = {delta_E} mV over R = {R} "
                f"mV: it needs delta_E < gain*R = {gain * R} mV"
            )
        raise DesignError(
            f"transmission gain {gain} (U_post = {gain * R} mV at full input) cannot be reached with "
            f"delta_E = {delta_E} mV and a postsynaptic applied current of {I_app_post} nA "
            f"(g would be {g:.4g} uS)"
        )
    return SynapseDesign(g_max=g, delta_E=delta_E)


def modulation(ratio: float, *, G_m_post: float = 1.0) -> SynapseDesign:
    """Signal modulation (shunting): full presynaptic activity scales the postsynaptic response by ``ratio``.

    ``delta_E = 0`` and ``g = G_m (1/ratio - 1)``. Because the synapse carries no current of its own at
    rest, it divides whatever drives the postsynaptic neuron: ``U_post = U_0 / (1 + g u_pre / G_m)``.
    A shunt can only reduce the response, so ``0 < ratio < 1``.
    """
    ratio = _finite("modulation ratio", ratio)
    G_m_post = _positive("postsynaptic G_m", G_m_post, "uS")
    if not 0 < ratio < 1:
        raise DesignError(
            f"modulation ratio {ratio} is impossible: a shunting synapse scales the response by a factor in "
            "(0, 1) (0 would need an infinite conductance, 1 no synapse)"
        )
    return SynapseDesign(g_max=G_m_post * (1.0 / ratio - 1.0), delta_E=DELTA_E_MODULATORY)


def addition(
    gains: Sequence[float],
    *,
    R: float = R_MV,
    G_m_post: float = 1.0,
    delta_E: float = DELTA_E_EXCITATORY,
) -> tuple[SynapseDesign, ...]:
    """Weighted addition ``U_out = sum_i gain_i U_i``: one excitatory transmission synapse per input.

    Each synapse is exact when its input alone is at 0 or R; together they add sub-linearly because
    their conductances share one membrane. Gains must be positive: a difference needs the balanced
    synapses of :func:`subtraction` (an inverting synapse added to an excitatory one does not cancel it).
    """
    gains = [_finite("addition gain", k) for k in gains]
    if not gains:
        raise DesignError("addition needs at least one gain")
    for k in gains:
        if k <= 0:
            raise DesignError(f"addition gain {k} must be positive; use subtraction() for differences")
    return tuple(transmission(k, R=R, G_m_post=G_m_post, delta_E=delta_E) for k in gains)


def subtraction(
    gain: float = 1.0,
    *,
    R: float = R_MV,
    G_m_post: float = 1.0,
    delta_E_excitatory: float = DELTA_E_EXCITATORY,
    delta_E_inhibitory: float = DELTA_E_INHIBITORY,
    I_app_post: float = 0.0,
) -> tuple[SynapseDesign, SynapseDesign]:
    """Subtraction ``U_out = gain (U_1 - U_2)`` for ``U_1 >= U_2`` (the output hyperpolarizes otherwise).

    Returns ``(excitatory from input 1, inhibitory from input 2)``: the excitatory synapse is the
    transmission rule; the inhibitory one, ``g_2 = -(delta_E_1 g_1 + I_app) / delta_E_2``, cancels it so
    that the numerator of the steady state, and with it U_out, is zero whenever ``U_1 = U_2``.
    """
    gain = _finite("subtraction gain", gain)
    if gain <= 0:
        raise DesignError(f"subtraction gain must be positive (swap the inputs instead), got {gain}")
    delta_E_inhibitory = _finite("inhibitory delta_E", delta_E_inhibitory)
    if delta_E_inhibitory >= 0:
        raise DesignError(f"subtraction needs a negative inhibitory delta_E, got {delta_E_inhibitory} mV")
    exc = transmission(gain, R=R, G_m_post=G_m_post, delta_E=delta_E_excitatory, I_app_post=I_app_post)
    # Positive whenever the excitatory design exists, because then
    # delta_E g + I = gain R (delta_E G_m - I) / (delta_E - gain R) > 0.
    g_inh = -(exc.delta_E * exc.g_max + I_app_post) / delta_E_inhibitory
    return exc, SynapseDesign(g_max=g_inh, delta_E=delta_E_inhibitory)


@dataclass(frozen=True)
class MultiplicationDesign:
    """Four-neuron multiplication ``U_4 ~ gain U_1 U_2 / R``.

    Input 1 excites the output 4 (transmission); input 2 silences an interneuron 3 that is tonically
    driven to U_3 = R; the interneuron shunts/inhibits the output. So the output passes input 1 when
    input 2 is at R and is held near rest when input 2 is at 0.

    Attributes
    ----------
    input_to_output : SynapseDesign
        1 -> 4, transmission with the intended gain.
    gain_to_inter : SynapseDesign
        2 -> 3, ``g = I_inter / (-delta_E)`` so that U_3 = 0 when U_2 = R.
    inter_to_output : SynapseDesign
        3 -> 4, ``g = R G_m / (-delta_E)``.
    inter_tonic : float
        Tonic current of the interneuron, nA: ``R G_m`` so that it rests at U_3 = R. SNS-Toolbox 1.5.2's
        ``MultiplicationNetwork`` leaves this bias out, so there the interneuron sits at rest and the
        subnetwork just transmits input 1; it must not be omitted.
    """

    input_to_output: SynapseDesign
    gain_to_inter: SynapseDesign
    inter_to_output: SynapseDesign
    inter_tonic: float


def multiplication(
    gain: float = 1.0,
    *,
    R: float = R_MV,
    G_m: float = 1.0,
    delta_E_excitatory: float = DELTA_E_EXCITATORY,
    delta_E_inhibitory: float = DELTA_E_SMALL_NEGATIVE,
) -> MultiplicationDesign:
    """Multiplication ``U_4 ~ gain U_1 U_2 / R`` (exact at U_2 = R; ~0 at U_2 = 0).

    ``delta_E_inhibitory`` must be negative: with a purely shunting synapse (0 mV) the interneuron can
    only be pushed towards rest, never to it. All neurons are assumed to have leak conductance ``G_m``.
    """
    R = _positive("operating range R", R, "mV")
    G_m = _positive("G_m", G_m, "uS")
    delta_E_inhibitory = _finite("inhibitory delta_E", delta_E_inhibitory)
    if delta_E_inhibitory >= 0:
        raise DesignError(
            f"multiplication needs a negative delta_E for its interneuron synapses (e.g. "
            f"{DELTA_E_SMALL_NEGATIVE} mV), got {delta_E_inhibitory} mV: with delta_E >= 0 the interneuron "
            "cannot be silenced"
        )
    inter_tonic = R * G_m
    return MultiplicationDesign(
        input_to_output=transmission(gain, R=R, G_m_post=G_m, delta_E=delta_E_excitatory),
        gain_to_inter=SynapseDesign(g_max=inter_tonic / -delta_E_inhibitory, delta_E=delta_E_inhibitory),
        inter_to_output=SynapseDesign(g_max=R * G_m / -delta_E_inhibitory, delta_E=delta_E_inhibitory),
        inter_tonic=inter_tonic,
    )


def division(
    gain: float,
    ratio: float,
    *,
    R: float = R_MV,
    G_m_post: float = 1.0,
    delta_E_excitatory: float = DELTA_E_EXCITATORY,
) -> tuple[SynapseDesign, SynapseDesign]:
    """Division ``U_3 = gain U_1 / (1 + (1/ratio - 1) U_2/R)`` roughly: ``(numerator, denominator)``.

    Input 1 transmits with ``gain``; input 2 shunts the output (modulation) so that U_2 = R divides the
    response by ``1/ratio`` when input 1 is small.
    """
    return (
        transmission(gain, R=R, G_m_post=G_m_post, delta_E=delta_E_excitatory),
        modulation(ratio, G_m_post=G_m_post),
    )


@dataclass(frozen=True)
class DifferentiatorDesign:
    """Fast/slow differentiator ``U_out ~ gain dU_in/dt`` for a rising input.

    The input transmits (unit gain) to a fast and a slow neuron; the output subtracts slow from fast
    (unit gain). For a ramp of slope r the fast and slow neurons lag by r tau_fast and r tau_slow, so the
    output settles at ``r (tau_slow - tau_fast)``: ``gain = tau_slow - tau_fast`` (ms).

    Attributes
    ----------
    C_fast, C_slow : float
        Capacitances, nF (time constants tau = C/G_m).
    G_m : float
        Leak conductance of fast and slow neurons, uS.
    to_fast, to_slow : SynapseDesign
        Input -> fast, input -> slow (transmission, gain 1).
    fast_to_out, slow_to_out : SynapseDesign
        Subtraction (excitatory, inhibitory), gain 1. Swap the roles to get the falling half.
    """

    C_fast: float
    C_slow: float
    G_m: float
    to_fast: SynapseDesign
    to_slow: SynapseDesign
    fast_to_out: SynapseDesign
    slow_to_out: SynapseDesign

    @property
    def gain(self) -> float:
        """``tau_slow - tau_fast``, ms (mV of output per mV/ms of input slope)."""
        return (self.C_slow - self.C_fast) / self.G_m


def differentiation(
    gain: float,
    *,
    tau_fast: float = 5.0,
    R: float = R_MV,
    G_m: float = 1.0,
    delta_E_excitatory: float = DELTA_E_EXCITATORY,
    delta_E_inhibitory: float = DELTA_E_INHIBITORY,
) -> DifferentiatorDesign:
    """Differentiator with derivative gain ``gain = tau_slow - tau_fast`` (ms).

    The approximation ``U_out ~ gain dU_in/dt`` holds for input changes slower than ``tau_slow``; only a
    rising input is passed (use the mirrored subtraction for the falling half).
    """
    gain = _positive("differentiator gain (tau_slow - tau_fast)", gain, "ms")
    tau_fast = _positive("tau_fast", tau_fast, "ms")
    G_m = _positive("G_m", G_m, "uS")
    to = transmission(1.0, R=R, G_m_post=G_m, delta_E=delta_E_excitatory)
    exc, inh = subtraction(
        1.0, R=R, G_m_post=G_m, delta_E_excitatory=delta_E_excitatory, delta_E_inhibitory=delta_E_inhibitory
    )
    return DifferentiatorDesign(
        C_fast=tau_fast * G_m,
        C_slow=(tau_fast + gain) * G_m,
        G_m=G_m,
        to_fast=to,
        to_slow=to,
        fast_to_out=exc,
        slow_to_out=inh,
    )


@dataclass(frozen=True)
class DelayChainDesign:
    """A transport delay approximated by ``stages`` equal first-order neurons in series.

    A network of non-spiking neurons has no element that holds a signal for a fixed time; a chain of N
    low-pass stages of time constant T/N (unit transmissions between them) has the gamma (Erlang) impulse
    response of mean T, whose phase ``-N atan(w T/N)`` approaches the pure delay's ``-w T`` from above as
    N grows (4 stages of 30 ms: -42.7 deg at 1 Hz and -82.6 deg at 2 Hz against a 120 ms delay's -43.2 and
    -86.4 deg; :meth:`phase_lag_deg`), with a gain that falls as ``(1 + (w T/N)^2)^(-N/2)``. Each stage's
    time constant is ``C_m / D`` with D its total conductance, ``G_m + g u``: at a presynaptic activation u
    it is shorter than T/N by the factor ``G_m / (G_m + g u)`` (about 10 % at u = 1 for a unit gain).

    Attributes
    ----------
    C_m : float
        Capacitance of every stage, nF (``tau = T/N``, times G_m).
    G_m : float
        Leak conductance of every stage, uS.
    link : SynapseDesign
        The unit transmission from each stage (and from the chain's input) to the next.
    stages : int
        Number of stages N.
    """

    C_m: float
    G_m: float
    link: SynapseDesign
    stages: int

    def phase_lag_deg(self, f_hz: float, u: float = 0.0) -> float:
        """Phase of the chain's small-signal response at ``f_hz``, degrees (negative), every stage's
        presynaptic activation at ``u`` (its time constant C_m / (G_m + g u))."""
        tau_s = self.C_m / (self.G_m + self.link.g_max * u) / 1000.0
        return -math.degrees(self.stages * math.atan(2 * math.pi * f_hz * tau_s))


def delay_chain(
    delay_ms: float,
    stages: int,
    *,
    operating_mV: float | None = None,
    R: float = R_MV,
    G_m: float = 1.0,
    delta_E_excitatory: float = DELTA_E_EXCITATORY,
) -> DelayChainDesign:
    """A transport delay of mean ``delay_ms`` as ``stages`` first-order neurons (``C_m = delay/stages G_m``).

    Each link is a unit transmission exact at ``U_pre = operating_mV`` (default R, the FSA convention):
    ``g = G_m R / (delta_E - operating_mV)``. A chain passes its operating point unchanged through every
    stage, where a link exact only at 0 and R would move it (its hyperbola lies above the unit line
    inside the range: 4 such stages raise 6.3 mV to 8.4 mV)."""
    delay_ms = _positive("delay", delay_ms, "ms")
    G_m = _positive("G_m", G_m, "uS")
    R = _positive("operating range R", R, "mV")
    if isinstance(stages, bool) or not isinstance(stages, int) or stages < 1:
        raise DesignError(f"a delay chain needs a whole number of stages >= 1, got {stages!r}")
    operating_mV = R if operating_mV is None else _finite("operating point", operating_mV)
    if not 0 <= operating_mV <= R:
        raise DesignError(
            f"a delay chain's operating point must lie in [0, R = {R}] mV, got {operating_mV!r}"
        )
    return DelayChainDesign(
        C_m=delay_ms / stages * G_m,
        G_m=G_m,
        link=SynapseDesign(g_max=G_m * R / (delta_E_excitatory - operating_mV), delta_E=delta_E_excitatory),
        stages=stages,
    )


@dataclass(frozen=True)
class IntegratorDesign:
    """Two mutually inhibiting neurons that integrate an applied current.

    Both neurons get the tonic current ``R G_m`` and inhibit each other with ``g = -G_m R / delta_E``;
    then, while both stay within [0, R], ``C_m d(U_A - U_B)/dt = I_in`` exactly and U_A rises at about
    ``I_in / (2 C_m)``: ``gain = 1/(2 C_m)`` (mV per ms per nA).

    Attributes
    ----------
    C_m : float
        Capacitance of both neurons, nF.
    G_m : float
        Leak conductance, uS.
    tonic : float
        Tonic current of both neurons, nA.
    mutual : SynapseDesign
        Each neuron -> the other.
    """

    C_m: float
    G_m: float
    tonic: float
    mutual: SynapseDesign


def integration(
    gain: float, *, R: float = R_MV, G_m: float = 1.0, delta_E: float = DELTA_E_INHIBITORY
) -> IntegratorDesign:
    """Integrator with ``dU_A/dt ~ gain I_in`` (gain in mV/(ms nA)): ``C_m = 1/(2 gain)``."""
    gain = _positive("integration gain", gain, "mV/(ms nA)")
    R = _positive("operating range R", R, "mV")
    G_m = _positive("G_m", G_m, "uS")
    delta_E = _finite("delta_E", delta_E)
    if delta_E >= 0:
        raise DesignError(f"an integrator needs mutually inhibitory synapses (delta_E < 0), got {delta_E} mV")
    return IntegratorDesign(
        C_m=1.0 / (2.0 * gain),
        G_m=G_m,
        tonic=R * G_m,
        mutual=SynapseDesign(g_max=-G_m * R / delta_E, delta_E=delta_E),
    )


class NetworkBuilder:
    """Accumulates neurons and FSA-designed synapses and builds a :class:`NetworkSpec`.

    Synapses get ``E_s = E_r(post) + delta_E``, ``E_lo = E_r(pre)``, ``E_hi = E_r(pre) + R``.
    """

    def __init__(self, R: float = R_MV):
        self.R = _positive("operating range R", R, "mV")
        self._neurons: dict[str, Neuron] = {}
        self._synapses: list[Synapse] = []

    def neuron(self, name: str, *, C_m: float, G_m: float, E_r: float, I_tonic: float = 0.0) -> str:
        """Add a neuron; returns its name."""
        if name in self._neurons:
            raise SpecError(f"duplicate neuron name {name!r}")
        self._neurons[name] = Neuron(name=name, C_m=C_m, G_m=G_m, E_r=E_r, I_tonic=I_tonic)
        return name

    def neuron_names(self) -> list[str]:
        """The names of the neurons added so far, in order."""
        return list(self._neurons)

    def get(self, name: str) -> Neuron:
        try:
            return self._neurons[name]
        except KeyError:
            raise SpecError(f"unknown neuron {name!r}; known neurons: {', '.join(self._neurons)}") from None

    def synapse(
        self,
        pre: str,
        post: str,
        design: SynapseDesign,
        *,
        name: str | None = None,
        study_numbers: Sequence[int] = (),
    ) -> str:
        """Add the synapse ``pre -> post`` from an FSA design; returns its name (default ``"pre->post"``)."""
        E_pre, E_post = self.get(pre).E_r, self.get(post).E_r
        syn = Synapse(
            name=name or f"{pre}->{post}",
            pre=pre,
            post=post,
            g_max=design.g_max,
            E_s=E_post + design.delta_E,
            E_lo=E_pre,
            E_hi=E_pre + self.R,
            study_numbers=tuple(study_numbers),
        )
        self._synapses.append(syn)
        return syn.name

    def build(
        self,
        *,
        inputs: Sequence[str] = (),
        outputs: Mapping[str, str] | None = None,
        groups: Sequence[ParameterGroup] = (),
        metadata: Mapping[str, Any] | None = None,
    ) -> NetworkSpec:
        return NetworkSpec(
            neurons=tuple(self._neurons.values()),
            synapses=tuple(self._synapses),
            inputs=tuple(inputs),
            outputs=dict(outputs or {}),
            groups=tuple(groups),
            metadata=dict(metadata or {}),
        )
