"""The keys of the study's TOML files as typed models: each key's type, default, bound and unit once.

A file is a model whose fields are its sections, each section a model of its keys (:class:`ProfileFile`,
:class:`ExperimentFile`); :func:`pipeline.run.tomlfile.read_model` validates a parsed document against one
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
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, create_model

from pipeline.optim.cmaes import CMAESConfig
from pipeline.optim.problem import DEFAULT_BAND, check_band, check_log_range
from pipeline.optim.pso import PSOConfig
from pipeline.run.tomlfile import read_model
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
from pipeline.study.profile import BACKENDS, COSTS, DEFAULT_TONIC_RANGE, OPTIMIZERS
from pipeline.study.protocol import Protocol
from pipeline.study.readings import PLANT_UNKNOWNS, READINGS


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


# ---------------------------------------------------------------------------------------------- profiles

#: the largest upper factor of the tonic stage's log-scale range: beyond a thousand times the seeds the
#: neurons' currents are far outside anything the network was designed for
MAX_TONIC_FACTOR = 1e3


def _tonic_range(value: list[float]) -> list[float]:
    check_log_range(value)  # the optimizer's own range: 0 < lower < 1 < upper
    if not value[1] < MAX_TONIC_FACTOR:
        raise ValueError(f"expected an upper factor < {MAX_TONIC_FACTOR:g}")
    return value


def _power_of_two(value: int) -> int:
    if value & (value - 1):
        raise ValueError("expected a power of two")
    return value


def _known_readings(names: list[str]) -> list[str]:
    for name in names:
        if name not in READINGS:
            raise ValueError(
                f"expected readings of pipeline/study/readings.toml ({', '.join(READINGS)}), not {name!r}"
            )
    return names


class OptimizeSection(Section):
    experiment: str = setting("fsa", "the experiment searched: a built-in name or a .toml path")
    reading: str | None = setting(
        None, "the reading of the open choices (pipeline.study.readings); none: the experiment's"
    )
    cost: Literal[COSTS] = setting("study", "the cost: the study's, or with co-activation weighted")
    optimizer: Literal[OPTIMIZERS] = setting("pso", "the optimizer: the study's PSO, or CMA-ES")
    backend: Literal[BACKENDS] = setting("compiled", "how a candidate is simulated")
    # none: the experiment's own; the experiment's [simulation] bounds apply
    communication_step_ms: float | None = setting(None, "the search's communication step", "ms")
    sns_step_ms: float | None = setting(None, "the search's SNS step", "ms")
    fmu_tolerance: float | None = setting(None, "the search's relative tolerance of the FMU")


class PSOSection(Section):
    variant: str = passed_on(PSOConfig, "variant", "the PSO's update rules")
    particles: int = passed_on(PSOConfig, "n_particles", "swarm size")
    epochs: int = passed_on(PSOConfig, "n_epochs", "epochs after the first")
    w: float = passed_on(PSOConfig, "w", "inertia weight")
    c1: float = passed_on(PSOConfig, "c1", "personal acceleration")
    c2: float = passed_on(PSOConfig, "c2", "social acceleration")
    band: Annotated[float, AfterValidator(check_band)] = setting(
        DEFAULT_BAND, "the synapse stage's half-width around each seed", "fraction of the seed"
    )
    tonic_range: Annotated[list[float], AfterValidator(_tonic_range)] = setting(
        list(DEFAULT_TONIC_RANGE),
        "the tonic stage's log-scale range [lower, upper]",
        "multiples of the seeds",
    )
    # the profiles' seed when a file gives none (PSOConfig's own default, for other callers, is 0)
    seed: int = setting(1, "the optimizer's random seed, CMA-ES's too (range: PSOConfig.rng_seed)")


class CMAESSection(Section):
    population: int | None = passed_on(
        CMAESConfig, "population", "candidates per generation; none: pycma's 4 + 3 ln n"
    )
    sigma: float = passed_on(CMAESConfig, "sigma", "initial step", "fraction of the bound widths")
    evaluations: int | None = setting(
        None, "evaluations per stage; none: the PSO's particles x (epochs + 1) (range: budget_epochs)"
    )


class ComparisonSection(Section):
    # five seeds for a spread of each optimizer's results; the profile's budget and a quarter of it
    seeds: int = setting(5, "seeds per optimizer and budget", ge=1, le=50)
    budgets: Annotated[list[Annotated[float, Field(gt=0, le=1)]], Field(min_length=1)] = setting(
        [1.0, 0.25], "budgets compared", "fractions of the [pso] epochs"
    )


class AnalysisSection(Section):
    states: int = passed_on(Protocol, "states", "PRTS length")
    amplitudes_deg: list[float] = passed_on(Protocol, "amplitudes_deg", "the amplitude series", "deg p-p")
    cycles: int = passed_on(Protocol, "cycles", "PRTS cycles, the first discarded")
    human_amplitudes_deg: list[float] = passed_on(
        Protocol, "human_amplitudes_deg", "the human reference data's conditions", "deg p-p"
    )
    human_cycles: int = passed_on(Protocol, "human_cycles", "cycles of the human conditions")


class ReplicationSection(Section):
    """The replication's sizes (docs/replication.md)."""

    seeds: int = setting(5, "PSO seeds of our run", ge=1, le=50)
    morris_trajectories: int = setting(20, "Morris screening's trajectories", ge=2, le=1000)
    sobol_samples: Annotated[int, AfterValidator(_power_of_two)] = setting(
        128, "Sobol' base samples (a power of two)", ge=2, le=2**16
    )
    # there are 8 continuous unknowns
    sobol_factors: int = setting(5, "factors of the Sobol' analysis", ge=2, le=8)
    search_samples: int = setting(800, "the readings search's space-filling samples", ge=1, le=100000)
    search_combinations: int = setting(8, "combinations of alternatives searched", ge=1, le=32)
    search_particles: int = setting(12, "the readings search's swarm", ge=2, le=200)
    search_epochs: int = setting(10, "the readings search's epochs", ge=0, le=1000)
    landscape_combinations: int = setting(2, "combinations whose landscape is drawn", ge=0, le=32)
    # the literal reading of the paper beside the searched default, each with its own PSO seeds
    compare_readings: Annotated[list[str], AfterValidator(_known_readings)] = setting(
        ["reconstruction_v1"], "readings scored beside the profile's"
    )


class HumanFitSection(Section):
    """The SNS fitted to the human sway data (python -m analysis fit-human)."""

    population: int = setting(12, "CMA-ES population", ge=2, le=1000)
    generations: int = setting(40, "CMA-ES generations", ge=0, le=10000)
    cycles: int = setting(6, "80-state PRTS cycles per condition, the first discarded", ge=2, le=50)
    seed: int = setting(1, "random seed", ge=0)


class ProfileFile(Section):
    """A profile file (pipeline.study.profile): every section optional."""

    optimize: OptimizeSection = OptimizeSection()
    pso: PSOSection = PSOSection()
    cmaes: CMAESSection = CMAESSection()
    comparison: ComparisonSection = ComparisonSection()
    analysis: AnalysisSection = AnalysisSection()
    replication: ReplicationSection = ReplicationSection()
    human_fit: HumanFitSection = HumanFitSection()


def check_profile_keys(source: str, section: str, error: type[ValueError] = ValueError, **values) -> None:
    """Values given elsewhere than in a file (a command's options) for keys of a profile's ``section``,
    checked against the same types and bounds; ``error`` naming ``source`` and the key. None: not given."""
    given = {key: value for key, value in values.items() if value is not None}
    read_model(source, {section: given}, ProfileFile, error)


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
