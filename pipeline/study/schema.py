"""The keys of the study's TOML files as typed models: each key's type, default, bound and unit once.

A file is a model whose fields are its sections, each section a model of its keys (:class:`ExperimentFile`
here, the profile's ``ProfileFile`` in pipeline.study.profile_schema, apart so that reading an experiment
imports no optimizer); :func:`pipeline.run.tomlfile.read_model` validates a parsed document against one
and turns a refusal into the loader's error, naming the file and the key. Where a key only passes a
value on to an owner that checks it for every caller (the PSO's and CMA-ES's settings, Peterka's protocol,
the experiment's dataclasses), the model takes the owner's default and leaves the bound to the owner, so
that neither is written twice.

Why pydantic (v2) rather than attrs with cattrs: a bound is a declarative argument of the field
(``Field(gt=0, le=100)``) that the validator checks and reports with the key's location and the bound
violated, which is what a message naming the file and the key needs; ``extra="forbid"`` refuses unknown
sections and keys; strict mode refuses a bool for a number and a string for either, as the files' checks
did. attrs has validators for bounds, but their errors carry no location, and cattrs reports a nested group
of exceptions that would need its own walk to name the key; pydantic's errors are flat records of the
key's location, the input and the bound. This module is imported only when a file is read: importing
pydantic takes about 0.2 s, which ``python -m pipeline --help`` does not pay.
"""

from __future__ import annotations

import dataclasses
import typing

from pydantic import BaseModel, ConfigDict, Field, create_model

from pipeline.study.balance import WIRING_CHOICES
from pipeline.study.experiment import (
    DESIGN_FIELDS,
    MAX_ANGLE_DEG,
    MAX_DURATION_S,
    Cost,
    Experiment,
    Platform,
    Simulation,
)
from pipeline.study.readings import PLANT_UNKNOWNS


class Section(BaseModel):
    """A section of keys: unknown keys refused, no conversions but an int given for a float, finite."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True, allow_inf_nan=False)


def setting(default, description: str, unit: str | None = None, **bounds):
    """A key: its default, what it means, its unit (shown in the messages) and its bounds (ge, gt, le, lt)."""
    return Field(
        default,
        description=f"{description} [{unit}]" if unit else description,
        json_schema_extra={"unit": unit} if unit else None,
        **bounds,
    )


def default_of(owner, name: str):
    """The default of field ``name`` of the dataclass ``owner``, which owns it."""
    field = next(f for f in dataclasses.fields(owner) if f.name == name)
    return field.default_factory() if field.default is dataclasses.MISSING else field.default


def passed_on(owner, name: str, description: str, unit: str | None = None):
    """A key whose value goes to field ``name`` of ``owner`` (a dataclass that checks its fields for every
    caller): its default is the owner's, its range the owner's check."""
    default = default_of(owner, name)
    # a file's arrays are lists (strict mode refuses one for a tuple); the owner makes its tuple again
    default = list(default) if isinstance(default, tuple) else default
    return setting(default, f"{description} (range: {owner.__name__}.{name})", unit)


# ------------------------------------------------------------------------------------------- experiments


def section_of(owner, title: str, complete: bool = True, **keys) -> type[Section]:
    """A section model of fields of the dataclass ``owner``: each key's type and default are the owner's,
    its meaning, unit and bounds given here (``keys``: name -> :func:`about`). ``complete``: the section
    is the whole dataclass, and a field without a key is a mistake here."""
    missing = {f.name for f in dataclasses.fields(owner)} - set(keys)
    if complete and missing:
        raise TypeError(f"{title}: no key for {owner.__name__}'s field(s) {sorted(missing)}")
    hints = typing.get_type_hints(owner)
    fields = {
        name: (hints[name], setting(default_of(owner, name), *spec["args"], **spec["bounds"]))
        for name, spec in keys.items()
    }
    return create_model(title, __base__=Section, **fields)


def about(description: str, unit: str | None = None, **bounds) -> dict:
    """What a key of :func:`section_of` means, its unit and its bounds (ge, gt, le, lt)."""
    return {"args": (description, unit), "bounds": bounds}


ExperimentSection = section_of(
    Experiment,
    "ExperimentSection",
    complete=False,
    description=about("what the experiment is"),
    controller=about('"sns" or "passive" (checked by pipeline.study.experiment.validate)'),
    duration_s=about("simulated time", "s", gt=0, le=MAX_DURATION_S),
    reading=about("the reading of the open choices (pipeline.study.readings)"),
)
InitialSection = section_of(
    Experiment,
    "InitialSection",
    complete=False,
    body_angle_deg=about("the body's lean at the start", "deg", gt=-MAX_ANGLE_DEG, lt=MAX_ANGLE_DEG),
)
PlatformSection = section_of(
    Platform,
    "PlatformSection",
    # the plant's joint limit bounds it further (pipeline.cosim.master.PlantConstants.check_experiment)
    amplitude_deg=about("the sinusoid's amplitude", "deg", gt=-MAX_ANGLE_DEG, lt=MAX_ANGLE_DEG),
    angular_frequency_rad_s=about("the sinusoid's angular frequency", "rad/s", ge=0),
    phase_rad=about("the sinusoid's phase", "rad"),
)
SimulationSection = section_of(
    Simulation,
    "SimulationSection",
    communication_step_ms=about("the master's exchange of signals with the FMU", "ms", gt=0, le=100),
    sns_step_ms=about("the SNS's sub-step, a divisor of communication_step_ms", "ms", gt=0),
    fmu_tolerance=about("relative tolerance of the FMU's integrator", gt=0, lt=1e-2),
    record_interval_ms=about("trajectory sampling, a multiple of communication_step_ms", "ms", gt=0),
)
CostSection = section_of(
    Cost,
    "CostSection",
    window_start_s=about("start of the cost window", "s", ge=0),
    window_end_s=about("end of the cost window, within the run", "s"),
    theta_max_deg=about("the angle that normalises the tracking error", "deg", gt=0),
    weight_angles=about("weight of e_angles", ge=0),
    weight_tensions=about("weight of e_tensions", ge=0),
    weight_rough=about("weight of e_rough", ge=0),
    weight_coactivation=about("weight of e_coactivation", ge=0),
    roughness_offset=about('"required" or newtons >= 0 (checked by pipeline.study.experiment.validate)'),
)
#: the plant unknowns an experiment may set; pipeline.study.readings checks their values
PlantSection = create_model(
    "PlantSection",
    __base__=Section,
    **{name: (float | None, setting(None, "none: the reading's")) for name in PLANT_UNKNOWNS},
)
#: overrides of BalanceDesign's fields, which it checks; the wiring choices are names
DesignSection = create_model(
    "DesignSection",
    __base__=Section,
    **{
        name: ((str if name in WIRING_CHOICES else float) | None, setting(None, "none: the reading's"))
        for name in sorted(DESIGN_FIELDS)
    },
)


class ExperimentFile(Section):
    """An experiment file (pipeline.study.experiment): every section optional."""

    experiment: ExperimentSection = ExperimentSection()
    platform: PlatformSection = PlatformSection()
    initial: InitialSection = InitialSection()
    simulation: SimulationSection = SimulationSection()
    plant: PlantSection = PlantSection()
    cost: CostSection = CostSection()
    design: DesignSection = DesignSection()


def experiment_document(x: Experiment) -> dict:
    """The sections of the file an experiment's values would come from ([plant] and [design], checked by
    their owners, left out)."""
    return {
        "experiment": {k: getattr(x, k) for k in ExperimentSection.model_fields},
        "initial": {k: getattr(x, k) for k in InitialSection.model_fields},
        "platform": dataclasses.asdict(x.platform),
        "simulation": dataclasses.asdict(x.simulation),
        "cost": dataclasses.asdict(x.cost),
    }


def experiment_of(f: ExperimentFile, data: dict, name: str, source: str) -> Experiment:
    """The experiment a validated file describes; [design] and [plant] keep the file's keys, in its order."""
    return Experiment(
        name=name,
        **f.experiment.model_dump(),
        **f.initial.model_dump(),
        platform=Platform(**f.platform.model_dump()),
        simulation=Simulation(**f.simulation.model_dump()),
        cost=Cost(**f.cost.model_dump()),
        design={k: getattr(f.design, k) for k in data.get("design", {})},
        plant={k: getattr(f.plant, k) for k in data.get("plant", {})},
        source=source,
    )
