"""The IC model's published parameter sets (the papers' tables, with the subjects they were identified
on) and their scaling to another body: :data:`PASMA_2017`, :data:`PASMA_2017_JNER`,
:func:`scaled_peterka_model`."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

from analysis.peterka_parameters import (
    ActivationDynamics,
    BodyParameters,
    ControllerParameters,
    PeterkaModel,
    TorqueFeedbackSource,
)


@dataclass(frozen=True)
class LiteratureParameterSet:
    """One published parameter set of the IC model, with the subject it was identified on.

    ``controller`` holds the values exactly as published (including the published sensory weight);
    ``unused`` lists published parameters that the model here does not represent.
    """

    key: str
    citation: str
    doi: str
    url: str
    table: str
    #: author, year, journal and table, for legends
    short_name: str
    subject: BodyParameters
    controller: ControllerParameters
    activation: ActivationDynamics | None
    unused: Mapping[str, float] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def to_record(self) -> dict:
        """JSON-serializable description of the set (values as published)."""
        return {
            "key": self.key,
            "citation": self.citation,
            "doi": self.doi,
            "url": self.url,
            "table": self.table,
            "short_name": self.short_name,
            "subject": asdict(self.subject),
            "controller": asdict(self.controller),
            "activation": None if self.activation is None else asdict(self.activation),
            "unused": dict(self.unused),
            "notes": list(self.notes),
        }


#: Pasma et al. 2017, Front Comput Neurosci 11:99, Table 1 ("default value" column).
PASMA_2017 = LiteratureParameterSet(
    key="pasma2017",
    citation=(
        "Pasma JH, Boonstra TA, van Kordelaar J, Spyropoulou VV, Schouten AC (2017). A sensitivity analysis"
        " of an inverted pendulum balance control model. Front Comput Neurosci 11:99."
    ),
    doi="10.3389/fncom.2017.00099",
    url="https://pmc.ncbi.nlm.nih.gov/articles/PMC5664365/table/T1",
    table="Table 1 (default values)",
    short_name="Pasma et al. 2017, Front Comput Neurosci, Table 1",
    subject=BodyParameters(mass_kg=75.0, com_height_m=0.83, inertia_kg_m2=66.0, gravity_m_s2=9.81),
    controller=ControllerParameters(
        kp_nm_per_rad=943.9,
        kd_nms_per_rad=313.5,
        delay_s=0.097,
        kt_rad_per_nm=0.0018,
        tt_s=17.4,
        kpas_nm_per_rad=40.5,
        bpas_nms_per_rad=68.8,
        proprioceptive_weight=0.8,
    ),
    activation=ActivationDynamics(natural_frequency_rad_s=16.8, damping_ratio=0.99),
    unused={"visual_weight": 0.8},
    notes=(
        "Healthy-subject defaults identified with activation dynamics and W_P = 0.8 (support-surface"
        " rotation); the force feedback is taken from the total corrective ankle torque (the paper's"
        " Fig. 1).",
    ),
)

#: Pasma et al. 2017, J NeuroEng Rehabil, Table 3 (parameters used for simulated data).
PASMA_2017_JNER = LiteratureParameterSet(
    key="pasma2017jner",
    citation=(
        "Pasma JH, van Kordelaar J, de Kam D, Weerdesteyn V, Schouten AC, van der Kooij H (2017). Assessment"
        " of the underlying systems involved in standing balance: the additional value of electromyography"
        " in system identification and parameter estimation. J NeuroEng Rehabil."
    ),
    doi="10.1186/s12984-017-0299-x",
    url="https://jneuroengrehab.biomedcentral.com/articles/10.1186/s12984-017-0299-x/tables/3",
    table="Table 3 (model parameters used in data simulation)",
    short_name="Pasma et al. 2017, J NeuroEng Rehabil, Table 3",
    subject=BodyParameters(mass_kg=70.1, com_height_m=0.99, inertia_kg_m2=80.8, gravity_m_s2=9.81),
    controller=ControllerParameters(
        kp_nm_per_rad=908.2,
        kd_nms_per_rad=591.7,
        delay_s=0.104,
        kt_rad_per_nm=0.0018,
        tt_s=17.4,
        kpas_nm_per_rad=94.4,
        bpas_nms_per_rad=10.9,
        proprioceptive_weight=0.145,
    ),
    activation=ActivationDynamics(natural_frequency_rad_s=2.0 * math.pi * 1.48, damping_ratio=1.30),
    unused={"acceleration_feedback_nms2_per_rad": 89.1},
    notes=(
        "The table gives the activation eigenfrequency as f0 = 1.48 Hz; stored here as 2*pi*1.48 rad/s.",
        "The table does not list g; 9.81 m/s^2 is assumed.",
        "The acceleration feedback (Ka) is not part of the model implemented here and is ignored.",
    ),
)

#: All literature sets by key.
LITERATURE_SETS: Mapping[str, LiteratureParameterSet] = {s.key: s for s in (PASMA_2017, PASMA_2017_JNER)}


def scaled_peterka_model(
    body: BodyParameters,
    source: LiteratureParameterSet | str = PASMA_2017,
    *,
    proprioceptive_weight: float = 1.0,
    include_activation: bool = False,
    torque_feedback_source: TorqueFeedbackSource = "corrective",
) -> PeterkaModel:
    """IC model with a literature parameter set scaled to ``body``.

    ``K_P``, ``K_D``, ``K_pas`` and ``B_pas`` are divided by the source subject's ``m g h`` and multiplied
    by the body's ``m g h``; ``K_T`` is scaled by the inverse factor (so ``K_P K_T`` is unchanged); the delay,
    the torque-feedback time constant and the activation dynamics are kept.

    Parameters
    ----------
    body : BodyParameters
        The target body (from the plant's metadata).
    source : LiteratureParameterSet or str
        A set from :data:`LITERATURE_SETS` or its key. Default: Pasma et al. 2017 (Front Comput Neurosci).
    proprioceptive_weight : float
        ``W_P`` of the model (default 1: proprioception only, vestibular loss). The published weight is
        kept in the provenance but not used.
    include_activation : bool
        Include the source's activation dynamics (default False: Peterka's structure).
    torque_feedback_source : {"corrective", "active"}
        See :class:`PeterkaModel`.

    Returns
    -------
    PeterkaModel
    """
    if isinstance(source, str):
        if source not in LITERATURE_SETS:
            raise ValueError(f"unknown literature set {source!r}; expected one of {sorted(LITERATURE_SETS)}")
        source = LITERATURE_SETS[source]
    if not isinstance(source, LiteratureParameterSet):
        raise ValueError(f"source must be a LiteratureParameterSet or its key, got {type(source).__name__}")
    if not isinstance(body, BodyParameters):
        raise ValueError(f"body must be a BodyParameters, got {type(body).__name__}")
    if include_activation and source.activation is None:
        raise ValueError(f"literature set {source.key!r} has no activation dynamics to include")
    src = source.controller
    factor = body.gravitational_stiffness / source.subject.gravitational_stiffness
    controller = ControllerParameters(
        kp_nm_per_rad=src.kp_nm_per_rad * factor,
        kd_nms_per_rad=src.kd_nms_per_rad * factor,
        delay_s=src.delay_s,
        kt_rad_per_nm=src.kt_rad_per_nm / factor,
        tt_s=src.tt_s,
        kpas_nm_per_rad=src.kpas_nm_per_rad * factor,
        bpas_nms_per_rad=src.bpas_nms_per_rad * factor,
        proprioceptive_weight=proprioceptive_weight,
    )
    provenance = {
        "source": source.to_record(),
        "scaling": {
            "rule": (
                "K_P, K_D, K_pas, B_pas multiplied by (m g h)_body / (m g h)_source; K_T divided by it;"
                " tau_d, T_T and activation dynamics unchanged"
            ),
            "mgh_source_nm_per_rad": source.subject.gravitational_stiffness,
            "mgh_body_nm_per_rad": body.gravitational_stiffness,
            "factor": factor,
            "inertia_over_mgh_source_s2": source.subject.inertia_kg_m2
            / source.subject.gravitational_stiffness,
            "inertia_over_mgh_body_s2": body.inertia_kg_m2 / body.gravitational_stiffness,
        },
        "proprioceptive_weight": {
            "used": controller.proprioceptive_weight,
            "published": src.proprioceptive_weight,
        },
        "activation_dynamics_included": bool(include_activation),
    }
    return PeterkaModel(
        body=body,
        controller=controller,
        activation=source.activation if include_activation else None,
        torque_feedback_source=torque_feedback_source,
        torque_feedback_sign=1,
        provenance=provenance,
    )
