"""The profile file's keys as typed models (pipeline.study.schema holds the shared rules and the
experiment's): each key's type, default, bound and unit once. Apart from the experiment's because the
optimizers' settings own some of its defaults, and an experiment (the controller FMU, a simulation) must
not depend on optimizer code."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AfterValidator, Field

from pipeline.optim.settings import DEFAULT_BAND, CMAESConfig, PSOConfig, check_band, check_log_range
from pipeline.run.tomlfile import read_model
from pipeline.study.profile import BACKENDS, COSTS, DEFAULT_TONIC_RANGE, OPTIMIZERS
from pipeline.study.protocol import Protocol
from pipeline.study.readings import READINGS
from pipeline.study.schema import Section, passed_on, setting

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
