"""Experiments as TOML files, validated on load.

An experiment file has the sections below; every key is optional and defaults to the study's settings (the
dataclasses' defaults here). Unknown sections or keys, wrong types and out-of-range values are refused
before anything runs, with the file, the key and what was expected in the message: each key's type, bounds
and unit are pipeline.study.schema's (ExperimentFile), what relates keys to each other is :func:`validate`'s.

    [experiment]   description, controller ("sns" | "passive"), duration_s, reading (pipeline.study.readings)
    [platform]     amplitude_deg, angular_frequency_rad_s, phase_rad
    [initial]      body_angle_deg
    [simulation]   communication_step_ms, sns_step_ms, fmu_tolerance, record_interval_ms
    [cost]         window_start_s, window_end_s, theta_max_deg, weight_angles, weight_tensions,
                   weight_rough, weight_coactivation, roughness_offset ("required" or newtons)
    [design]       overrides of pipeline.study.balance.BalanceDesign fields (numbers; the wiring choices as
                   strings), on top of the reading's
    [plant]        plant unknowns of pipeline.study.readings (muscle_steepness_per_mV, moment_arm_m,
                   muscle_damping_N_s_per_m), on top of the reading's
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.run.tomlfile import read_model, read_toml
from pipeline.study.balance import BalanceDesign
from pipeline.study.readings import (
    DEFAULT_READING,
    ReadingError,
    check_values,
    get_reading,
    plant_start_values,
)
from pipeline.units import ms_to_seconds, seconds_to_ms

BUILTIN_DIR = Path(__file__).resolve().parent / "experiments"


#: the longest experiment (a day): beyond it the recorded trajectories would not fit in memory
MAX_DURATION_S = 86400.0


#: the largest platform amplitude and initial lean of any experiment: beyond a right angle there is no
#: stance to speak of (a plant's joint limit is the tighter bound, checked when the plant is loaded)
MAX_ANGLE_DEG = 90.0


#: the shortest cost window: the cost terms are means over the window's samples, and over less than a
#: second (ten times the network's slowest time constant, the 100 ms torque-feedback delay) or a few
#: samples they say nothing about balance (a window of one sample gave a perfect score of 0)
MIN_COST_WINDOW_S = 1.0
MIN_COST_WINDOW_SAMPLES = 20


class ExperimentError(ValueError):
    """A malformed experiment file or value."""


@dataclass(frozen=True)
class Platform:
    """The sinusoidal platform of the study: amplitude*sin(angular_frequency*t + phase)."""

    amplitude_deg: float = 1.0
    angular_frequency_rad_s: float = 1.0
    phase_rad: float = 0.0


@dataclass(frozen=True)
class Simulation:
    """Time steps of the co-simulation.

    communication_step_ms: the master exchanges signals with the FMU this often (Jacobi scheme: plant and
    SNS both advance from the other's values at the start of the step); sns_step_ms: the SNS sub-steps
    inside a communication step (it must divide it); fmu_tolerance: relative tolerance of the FMU's
    integrator; record_interval_ms: trajectory sampling (a multiple of the communication step), also the
    sampling on which the roughness term of the cost is computed.
    """

    communication_step_ms: float = 1.0
    sns_step_ms: float = 0.2
    fmu_tolerance: float = 1e-6
    record_interval_ms: float = 10.0

    @property
    def communication_step_s(self) -> float:
        return ms_to_seconds(self.communication_step_ms)

    @property
    def sns_substeps(self) -> int:
        return round(self.communication_step_ms / self.sns_step_ms)

    @property
    def record_every(self) -> int:
        return round(self.record_interval_ms / self.communication_step_ms)


@dataclass(frozen=True)
class Cost:
    """The study's cost (eqs. 10-13) and how its open parts are defined (docs/cosim.md)."""

    window_start_s: float = math.pi
    window_end_s: float = 60.0
    theta_max_deg: float = 8.0
    weight_angles: float = 1.0
    weight_tensions: float = 1.0
    weight_rough: float = 1.0
    weight_coactivation: float = 0.0
    roughness_offset: str | float = "required"


@dataclass(frozen=True)
class Experiment:
    """Everything one closed-loop run needs besides the controller parameters."""

    name: str
    description: str = ""
    controller: str = "sns"
    duration_s: float = 60.0
    platform: Platform = field(default_factory=Platform)
    body_angle_deg: float = 0.0
    simulation: Simulation = field(default_factory=Simulation)
    cost: Cost = field(default_factory=Cost)
    design: dict[str, float | str] = field(default_factory=dict)
    reading: str = DEFAULT_READING
    plant: dict[str, float] = field(default_factory=dict)
    source: str = "<defaults>"

    def balance_design(self, **fixed) -> BalanceDesign:
        """The BalanceDesign of the reading with this experiment's overrides (and `fixed`, e.g. the tension
        gain)."""
        return BalanceDesign(**{**get_reading(self.reading).design, **self.design, **fixed})

    def plant_values(self) -> dict[str, float]:
        """The plant unknowns this experiment sets: the reading's, with the experiment's overrides."""
        return {**get_reading(self.reading).plant, **self.plant}

    def plant_start_values(self) -> dict[str, float]:
        """FMU start values of the plant unknowns (empty: the FMU's own values)."""
        return plant_start_values(self.plant_values())

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


#: the BalanceDesign fields an experiment's [design] may override (the free parameters are the search's, the
#: tension gain the controller's)
DESIGN_FIELDS = frozenset(
    f.name
    for f in dataclasses.fields(BalanceDesign)
    if f.name not in ("free_parameters", "tension_gain_nA_per_N")
)
CONTROLLERS = ("sns", "passive")


def _check(source: str, ok: bool, key: str, value, expected: str) -> None:
    if not ok:
        raise ExperimentError(f"{source}: {key} = {value!r} is out of range; expected {expected}")


def experiment_from_dict(data: dict, name: str, source: str) -> Experiment:
    """Validate a parsed TOML document and build the Experiment."""
    from pipeline.study.schema import ExperimentFile, experiment_of  # pydantic: only when a file is read

    experiment = experiment_of(read_model(source, data, ExperimentFile, ExperimentError), data, name, source)
    validate(experiment)
    try:
        get_reading(experiment.reading)
    except ReadingError as exc:
        raise ExperimentError(f"{source}: experiment.reading: {exc}") from exc
    try:
        check_values(experiment.plant, f"{source}: [plant]")
    except ReadingError as exc:
        raise ExperimentError(str(exc)) from exc
    try:
        experiment.balance_design()
    except ValueError as exc:
        raise ExperimentError(f"{source}: [design]: {exc}") from exc
    return experiment


def validate(x: Experiment) -> None:
    """Each key's type and bounds (pipeline.study.schema), then what relates the keys to each other."""
    from pipeline.study.schema import ExperimentFile, experiment_document

    read_model(x.source, experiment_document(x), ExperimentFile, ExperimentError)
    s, c, src = x.simulation, x.cost, x.source
    _check(
        src,
        x.controller in CONTROLLERS,
        "experiment.controller",
        x.controller,
        " or ".join(f'"{name}"' for name in CONTROLLERS),
    )
    _check(
        src,
        s.sns_step_ms <= s.communication_step_ms,
        "simulation.sns_step_ms",
        s.sns_step_ms,
        "value <= communication_step_ms",
    )
    _check(
        src,
        abs(s.sns_substeps * s.sns_step_ms - s.communication_step_ms) < 1e-9 * s.communication_step_ms,
        "simulation.sns_step_ms",
        s.sns_step_ms,
        "a divisor of communication_step_ms",
    )
    _check(
        src,
        s.record_every >= 1
        and abs(s.record_every * s.communication_step_ms - s.record_interval_ms)
        < 1e-9 * s.record_interval_ms,
        "simulation.record_interval_ms",
        s.record_interval_ms,
        "a positive multiple of communication_step_ms",
    )
    steps = seconds_to_ms(x.duration_s) / s.communication_step_ms
    _check(
        src,
        abs(steps - round(steps)) < 1e-6,
        "experiment.duration_s",
        x.duration_s,
        "a multiple of the communication step",
    )
    _check(
        src,
        c.window_start_s < c.window_end_s,
        "cost.window_start_s",
        c.window_start_s,
        "value < window_end_s",
    )
    _check(
        src,
        c.window_end_s <= x.duration_s + 1e-9,
        "cost.window_end_s",
        c.window_end_s,
        "<= experiment.duration_s",
    )
    window = c.window_end_s - c.window_start_s
    _check(
        src,
        window >= MIN_COST_WINDOW_S - 1e-9
        and seconds_to_ms(window) / s.record_interval_ms >= MIN_COST_WINDOW_SAMPLES - 1e-9,
        "cost window (window_end_s - window_start_s)",
        round(window, 9),
        f">= {MIN_COST_WINDOW_S:g} s and >= {MIN_COST_WINDOW_SAMPLES} recorded samples "
        f"(record_interval_ms = {s.record_interval_ms:g})",
    )
    weights = {
        key: getattr(c, key)
        for key in ("weight_angles", "weight_tensions", "weight_rough", "weight_coactivation")
    }
    if not any(w > 0 for w in weights.values()):
        raise ExperimentError(
            f"{src}: the cost weights are all 0 ({', '.join(f'{k} = {v:g}' for k, v in weights.items())}): "
            "every run would cost 0, a perfect score for any controller; expected at least one weight > 0"
        )
    offset = c.roughness_offset
    _check(
        src,
        offset == "required" or (isinstance(offset, float) and offset >= 0),
        "cost.roughness_offset",
        offset,
        '"required" or a number of newtons >= 0',
    )


def with_reading(experiment: Experiment, reading: str) -> Experiment:
    """The experiment under another reading of the open choices (its own overrides kept)."""
    try:
        get_reading(reading)
    except ReadingError as exc:
        raise ExperimentError(str(exc)) from exc
    return dataclasses.replace(experiment, reading=reading)


def shortened(experiment: Experiment, duration_s: float, **simulation) -> Experiment:
    """The experiment run for duration_s, its cost window clipped into it, optionally with other steps."""
    cost = dataclasses.replace(
        experiment.cost,
        window_start_s=min(experiment.cost.window_start_s, duration_s / 2),
        window_end_s=duration_s,
    )
    sim = dataclasses.replace(experiment.simulation, **simulation)
    shorter = dataclasses.replace(experiment, duration_s=duration_s, cost=cost, simulation=sim)
    validate(shorter)
    return shorter


def load_experiment(name_or_path: str | Path) -> Experiment:
    """A built-in experiment by name (passive, fsa, ...) or an experiment file."""
    path, data = read_toml(name_or_path, BUILTIN_DIR, "experiment", ExperimentError)
    return experiment_from_dict(data, path.stem, str(path))
