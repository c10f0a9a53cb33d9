"""The independent-channel (IC) model's parameters: the body, the neural controller with its torque
feedback and passive stiffness, the optional activation dynamics, and the assembled :class:`PeterkaModel`
with its record (``peterka.json``). The literature's values are in :mod:`analysis.peterka_literature`; the
block diagram, its LFT and the model's responses in :mod:`analysis.peterka` (``docs/peterka.md`` derives
them all).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from typing import Literal

#: Output names of the closed loop, in this order everywhere: body angle (rad), ankle angle (rad),
#: corrective ankle torque (N·m).
OUTPUT_NAMES = ("body_angle", "ankle_angle", "ankle_torque")
INPUT_NAME = "platform_angle"
VELOCITY_INPUT_NAME = "platform_velocity"

#: Smallest non-zero feedback delay accepted (s).
MIN_DELAY_S = 1e-6
TorqueFeedbackSource = Literal["corrective", "active"]


def _check_finite(name: str, value, *, positive: bool = False, nonnegative: bool = False) -> float:
    """Return ``value`` as a float after checking it is a finite real number (and its sign)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and not x > 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonnegative and not x >= 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return x


# ---------------------------------------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BodyParameters:
    """Rigid inverted-pendulum body pinned at the ankle.

    Parameters
    ----------
    mass_kg : float
        Body mass above the ankle joint (kg).
    com_height_m : float
        Height of the centre of mass above the ankle axis (m).
    inertia_kg_m2 : float
        Moment of inertia about the ankle axis (kg·m²). Must be at least ``mass_kg * com_height_m**2``
        (parallel-axis theorem for a rigid body whose COM is at that distance from the axis).
    gravity_m_s2 : float
        Magnitude of the gravitational acceleration (m/s², positive).
    """

    mass_kg: float
    com_height_m: float
    inertia_kg_m2: float
    gravity_m_s2: float

    def __post_init__(self):
        for name in ("mass_kg", "com_height_m", "inertia_kg_m2", "gravity_m_s2"):
            object.__setattr__(self, name, _check_finite(name, getattr(self, name), positive=True))
        point_mass = self.mass_kg * self.com_height_m**2
        if self.inertia_kg_m2 < point_mass * (1.0 - 1e-12):
            raise ValueError(
                f"inertia_kg_m2={self.inertia_kg_m2!r} is below m*h^2={point_mass:.6g} kg·m², impossible"
                " for a rigid body whose centre of mass is com_height_m above the ankle axis"
            )

    @property
    def gravitational_stiffness(self) -> float:
        """``m g h`` (N·m/rad): the destabilizing gravity torque per radian of lean."""
        return self.mass_kg * self.gravity_m_s2 * self.com_height_m

    @property
    def falling_time_constant_s(self) -> float:
        """``sqrt(J / (m g h))`` (s): time constant of the unstable pole of the uncontrolled body."""
        return math.sqrt(self.inertia_kg_m2 / self.gravitational_stiffness)


@dataclass(frozen=True)
class ActivationDynamics:
    """Second-order muscle activation dynamics ``A(s) = w0^2 / (s^2 + 2 beta w0 s + w0^2)`` (unit DC gain).

    Parameters
    ----------
    natural_frequency_rad_s : float
        ``w0`` (rad/s), > 0.
    damping_ratio : float
        ``beta`` (dimensionless), > 0.
    """

    natural_frequency_rad_s: float
    damping_ratio: float

    def __post_init__(self):
        for name in ("natural_frequency_rad_s", "damping_ratio"):
            object.__setattr__(self, name, _check_finite(name, getattr(self, name), positive=True))


@dataclass(frozen=True)
class ControllerParameters:
    """Neural-controller, torque-feedback, passive and sensory-weight parameters of the IC model.

    Parameters
    ----------
    kp_nm_per_rad : float
        Proportional gain ``K_P`` (N·m/rad), >= 0.
    kd_nms_per_rad : float
        Derivative gain ``K_D`` (N·m·s/rad), >= 0.
    delay_s : float
        Feedback time delay ``tau_d`` (s): 0, or at least :data:`MIN_DELAY_S` (1 µs).
    kt_rad_per_nm : float
        Torque-feedback gain ``K_T`` (rad/(N·m)), >= 0; 0 removes the torque feedback.
    tt_s : float
        Torque-feedback low-pass time constant ``T_T`` (s), > 0.
    kpas_nm_per_rad : float
        Passive (intrinsic) stiffness ``K_pas`` (N·m/rad), >= 0.
    bpas_nms_per_rad : float
        Passive (intrinsic) damping ``B_pas`` (N·m·s/rad), >= 0.
    proprioceptive_weight : float
        ``W_P`` in [0, 1]; the vestibular weight is ``1 - W_P`` (surface tilt, eyes closed). 1 means
        proprioception only (vestibular loss).
    """

    kp_nm_per_rad: float
    kd_nms_per_rad: float
    delay_s: float
    kt_rad_per_nm: float
    tt_s: float
    kpas_nm_per_rad: float
    bpas_nms_per_rad: float
    proprioceptive_weight: float = 1.0

    def __post_init__(self):
        for name in (
            "kp_nm_per_rad",
            "kd_nms_per_rad",
            "delay_s",
            "kt_rad_per_nm",
            "kpas_nm_per_rad",
            "bpas_nms_per_rad",
        ):
            object.__setattr__(self, name, _check_finite(name, getattr(self, name), nonnegative=True))
        object.__setattr__(self, "tt_s", _check_finite("tt_s", self.tt_s, positive=True))
        if 0.0 < self.delay_s < MIN_DELAY_S:
            raise ValueError(
                f"delay_s must be 0 or at least {MIN_DELAY_S:g} s (a Padé approximant of a shorter delay has"
                f" poles beyond 1e6 rad/s and is useless for simulation), got {self.delay_s!r}"
            )
        w = _check_finite("proprioceptive_weight", self.proprioceptive_weight)
        if not 0.0 <= w <= 1.0:
            raise ValueError(f"proprioceptive_weight must lie in [0, 1], got {self.proprioceptive_weight!r}")
        object.__setattr__(self, "proprioceptive_weight", w)


@dataclass(frozen=True)
class PeterkaModel:
    """A fully specified IC model: body, controller parameters and structural choices.

    Build it with :func:`scaled_peterka_model` (literature values scaled to a body) or directly.

    Parameters
    ----------
    body : BodyParameters
    controller : ControllerParameters
    activation : ActivationDynamics or None
        Optional activation dynamics after the delay; ``None`` (Peterka's structure) omits them.
    torque_feedback_source : {"corrective", "active"}
        Torque fed to TF: the corrective torque ``T_act + T_pas`` (default) or the active torque only.
    torque_feedback_sign : {+1, -1}
        ``+1`` is Peterka's positive torque feedback; ``-1`` exists only to check that convention.
    provenance : mapping
        JSON-serializable description of where the numbers came from (set by :func:`scaled_peterka_model`).
    """

    body: BodyParameters
    controller: ControllerParameters
    activation: ActivationDynamics | None = None
    torque_feedback_source: TorqueFeedbackSource = "corrective"
    torque_feedback_sign: int = 1
    provenance: Mapping = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.body, BodyParameters):
            raise ValueError(f"body must be a BodyParameters, got {type(self.body).__name__}")
        if not isinstance(self.controller, ControllerParameters):
            raise ValueError(
                f"controller must be a ControllerParameters, got {type(self.controller).__name__}"
            )
        if self.activation is not None and not isinstance(self.activation, ActivationDynamics):
            raise ValueError(
                f"activation must be an ActivationDynamics or None, got {type(self.activation).__name__}"
            )
        if self.torque_feedback_source not in ("corrective", "active"):
            raise ValueError(
                "torque_feedback_source must be 'corrective' or 'active',"
                f" got {self.torque_feedback_source!r}"
            )
        if self.torque_feedback_sign not in (1, -1) or isinstance(self.torque_feedback_sign, bool):
            raise ValueError(f"torque_feedback_sign must be +1 or -1, got {self.torque_feedback_sign!r}")

    def with_controller(self, **changes) -> PeterkaModel:
        """Copy of the model with some controller parameters replaced (e.g. ``delay_s=0``).

        The changes are appended to ``provenance["modifications"]`` so the record says the parameters no
        longer are the scaled literature values.
        """
        provenance = dict(self.provenance)
        provenance["modifications"] = [*provenance.get("modifications", []), dict(changes)]
        return replace(self, controller=replace(self.controller, **changes), provenance=provenance)

    def to_record(self) -> dict:
        """JSON-serializable record of the model: structure, conventions, parameters and their sources.

        This is the content of ``peterka.json``.
        """
        c = self.controller
        mgh = self.body.gravitational_stiffness
        return {
            "model": "Peterka independent-channel model, support-surface tilt input",
            "structure": {
                "body": "B(s) = 1/(J s^2 - m g h); theta_b = B(s) * (-T_c)",
                "sensory_error": "e = W_P*(theta_b - theta_ss) + (1 - W_P)*theta_b + sigma*TF(s)*T_fb",
                "neural_controller": "NC(s) = K_P + K_D s",
                "time_delay": "TD(s) = exp(-s tau_d)",
                "activation_dynamics": (
                    None if self.activation is None else "A(s) = w0^2/(s^2 + 2 beta w0 s + w0^2)"
                ),
                "active_torque": "T_act = NC(s) TD(s) A(s) e" if self.activation else "T_act = NC(s) TD(s) e",
                "torque_feedback": "TF(s) = K_T/(T_T s + 1)",
                "torque_feedback_input": (
                    "T_fb = T_c = T_act + T_pas"
                    if self.torque_feedback_source == "corrective"
                    else "T_fb = T_act"
                ),
                "torque_feedback_sign": self.torque_feedback_sign,
                "passive": "T_pas = (K_pas + B_pas s)(theta_b - theta_ss)",
                "corrective_torque": "T_c = T_act + T_pas",
                "input": INPUT_NAME,
                "outputs": list(OUTPUT_NAMES),
            },
            "sign_conventions": {
                "angles": "rad, one rotational sense for theta_b, theta_ss and theta_a = theta_b - theta_ss",
                "ankle_torque": "corrective torque T_c (N·m), positive when it opposes a positive body lean",
                "torque_feedback": (
                    "positive (sigma=+1): the local loop e -> NC -> T -> TF -> e has gain +K_P K_T at DC,"
                    " which moves the DC gain theta_b/theta_ss towards 1"
                ),
            },
            "body": {**asdict(self.body), "mgh_nm_per_rad": mgh},
            "parameters": asdict(c),
            "activation": None if self.activation is None else asdict(self.activation),
            "normalized": {
                "kp_over_mgh": c.kp_nm_per_rad / mgh,
                "kd_over_mgh_s": c.kd_nms_per_rad / mgh,
                "kpas_over_mgh": c.kpas_nm_per_rad / mgh,
                "bpas_over_mgh_s": c.bpas_nms_per_rad / mgh,
                "kt_times_mgh": c.kt_rad_per_nm * mgh,
                "kp_times_kt": c.kp_nm_per_rad * c.kt_rad_per_nm,
            },
            "provenance": dict(self.provenance),
        }
