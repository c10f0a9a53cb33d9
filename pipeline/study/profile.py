"""The study's definition: a profile (TOML) names the experiment, the cost, the evaluation backend and the
search steps, the PSO settings, the frequency analysis's protocol and the replication's sizes. Every command
that runs part of the study takes one (``--profile``); the built-in ones live in ``pipeline/study/profiles/``.

    [optimize]  experiment (built-in name or .toml path), reading (of the open choices; default: the
                experiment's), cost ("study" | "coactivation"), optimizer ("pso", the study's, or "cmaes"),
                backend ("compiled" | "fmu"), and optionally communication_step_ms, sns_step_ms and
                fmu_tolerance, which replace the experiment's steps and the FMU's tolerance during the search
                (larger steps, a looser tolerance, verified: docs/performance.md)
    [pso]       variant ("study" | "standard"), particles, epochs, w, c1, c2, band (the synapse stage's
                +/- fraction), tonic_range ([lo, hi]: the tonic stage's log-scale range, in multiples of the
                seeds), seed
    [cmaes]     the CMA-ES settings when optimizer = "cmaes" (pipeline.optim.cmaes): population (default
                pycma's 4 + 3 ln n), sigma (initial step, a fraction of the bound widths), evaluations (per
                stage; default the PSO's particles x (epochs + 1)); bounds, seed and seeding are the PSO's
    [comparison]  PSO against CMA-ES (python -m pipeline compare-optimizers): seeds (per optimizer and
                budget), budgets (fractions of the [pso] epochs, e.g. [1.0, 0.25])
    [analysis]  Peterka's protocol of the pipeline's frequency analysis (pipeline.study.protocol.Protocol,
                which checks the ranges): states (242 or 80, the PRTS length), amplitudes_deg (list, peak to
                peak), cycles (including the discarded first), human_amplitudes_deg (list: the 80-state
                conditions of the human reference data), human_cycles
    [replication]  sizes of the replication's work (docs/replication.md): seeds (PSO seeds of our run),
                morris_trajectories, sobol_samples (a power of two), sobol_factors, and the readings search's
                search_samples, search_combinations, search_particles, search_epochs, landscape_combinations;
                compare_readings (readings scored beside the profile's)
    [human_fit]  the SNS fitted to the human sway data (python -m analysis fit-human): population,
                generations (CMA-ES), cycles (of the 80-state PRTS per condition, the first discarded), seed

Every key is optional; its type, default, bounds and unit are pipeline.study.schema's (ProfileFile), or, for
a key passed on to the PSO's or CMA-ES's settings or to the protocol, those of its owner.

Built-in profiles: paper (the study's settings) and quick (a few minutes on two cores).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from pipeline.optim.settings import CMAESConfig, PSOConfig, budget_epochs
from pipeline.run.tomlfile import read_model, read_toml
from pipeline.study.experiment import Experiment, ExperimentError, load_experiment, validate, with_reading
from pipeline.study.protocol import Protocol

PROFILE_DIR = Path(__file__).resolve().parent / "profiles"
#: "fmu": the Python master stepping the FMU through fmpy; "compiled": the same FMU instances stepped by the
#: master's loop in C with the SNS generated from the same equations (pipeline.cosim.compiled)
BACKENDS = ("compiled", "fmu")
#: weight of e_coactivation in the co-activation-aware cost (the study's cost has 0): at the FSA design
#: e_coactivation is about a tenth of e_angles, so 5 makes avoiding co-activation worth as much as tracking
COACTIVATION_WEIGHT = 5.0
COSTS = ("study", "coactivation")
#: "pso": the study's particle swarm (the default); "cmaes": CMA-ES on the same search (pipeline.optim.cmaes)
OPTIMIZERS = ("pso", "cmaes")
#: the tonic stage's default log-scale range in multiples of the Hilts seeds: it contains the study's PSO
#: values (0.105x, 0.336x and 0.1x of the seeds, Table 1) with room on both sides
DEFAULT_TONIC_RANGE = (0.05, 2.0)


class ProfileError(ValueError):
    """A malformed optimization profile."""


@dataclass(frozen=True)
class CMAESSettings:
    """A profile's [cmaes] section (pipeline.optim.cmaes.CMAESConfig without what comes from the PSO's);
    its defaults and their owners: pipeline.study.profile_schema.CMAESSection."""

    population: int | None
    sigma: float
    evaluations: int | None


@dataclass(frozen=True)
class Profile:
    """An optimization profile. `experiment` is what the search evaluates (with the search steps);
    `base_experiment` is the same experiment at its own steps, on which results are re-simulated. Built by
    :func:`load_profile`; the keys' defaults and bounds are pipeline.study.schema's."""

    name: str
    experiment: Experiment
    base_experiment: Experiment
    cost: str
    backend: str
    pso: PSOConfig
    band: float
    source: str
    protocol: Protocol
    tonic_range: tuple[float, float]
    replication: dict
    optimizer: str
    cmaes: CMAESSettings
    comparison: dict
    human_fit: dict

    def stage_config(self, n_dims: int) -> PSOConfig | CMAESConfig:
        """The settings of the profile's optimizer for a stage of n_dims parameters: the PSO's, or CMA-ES
        with the PSO's seed and, unless the profile says otherwise, its evaluation budget."""
        if self.optimizer == "pso":
            return self.pso
        population = self.cmaes.population or CMAESConfig().population_for(n_dims)
        evaluations = self.cmaes.evaluations or self.pso.n_particles * (self.pso.n_epochs + 1)
        return CMAESConfig(
            population=self.cmaes.population,
            n_epochs=budget_epochs(evaluations, population),
            sigma=self.cmaes.sigma,
            rng_seed=self.pso.rng_seed,
            penalty=self.pso.penalty,
        )

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "experiment": self.experiment.to_dict(),
            "base_experiment": self.base_experiment.to_dict(),
            "protocol": dataclasses.asdict(self.protocol),
            "cost": self.cost,
            "backend": self.backend,
            "pso": dataclasses.asdict(self.pso),
            "band": self.band,
            "tonic_range": list(self.tonic_range),
            "replication": dict(self.replication),
            "optimizer": self.optimizer,
            "cmaes": dataclasses.asdict(self.cmaes),
            "comparison": dict(self.comparison),
            "human_fit": dict(self.human_fit),
            "source": self.source,
        }


def load_profile(
    name_or_path: str | Path,
    seed: int | None = None,
    cost: str | None = None,
    reading: str | None = None,
    optimizer: str | None = None,
) -> Profile:
    """A built-in profile by name or a profile file; `seed`, `cost`, `reading` (of the study's open
    choices, pipeline.study.readings) and `optimizer` override the file's values (and are checked as
    they are)."""
    from pipeline.study.profile_schema import ProfileFile  # pydantic: only when a profile is read

    path, data = read_toml(name_or_path, PROFILE_DIR, "profile", ProfileError)
    overrides = {
        ("optimize", "cost"): cost,
        ("optimize", "reading"): reading,
        ("optimize", "optimizer"): optimizer,
        ("pso", "seed"): seed,
    }
    for (section, key), value in overrides.items():
        if value is not None and isinstance(data.setdefault(section, {}), dict):
            data[section][key] = value
    f = read_model(str(path), data, ProfileFile, ProfileError)
    try:
        experiment = load_experiment(f.optimize.experiment)
    except ExperimentError as exc:
        raise ProfileError(f"{path}: optimize.experiment: {exc}") from exc
    if f.optimize.reading is not None:
        try:
            experiment = with_reading(experiment, f.optimize.reading)
        except ExperimentError as exc:
            raise ProfileError(f"{path}: optimize.reading: {exc}") from exc
    if experiment.controller != "sns":
        raise ProfileError(
            f"{path}: optimize.experiment must run the SNS controller, not {experiment.controller!r}"
        )
    if f.optimize.cost == "coactivation":
        weighted = dataclasses.replace(experiment.cost, weight_coactivation=COACTIVATION_WEIGHT)
        experiment = dataclasses.replace(experiment, cost=weighted)
    base_experiment = experiment
    steps = {
        k: getattr(f.optimize, k)
        for k in ("communication_step_ms", "sns_step_ms", "fmu_tolerance")
        if getattr(f.optimize, k) is not None
    }
    if steps:
        simulation = dataclasses.replace(experiment.simulation, **steps)
        experiment = dataclasses.replace(experiment, simulation=simulation)
        try:
            validate(experiment)
        except ExperimentError as exc:
            raise ProfileError(f"{path}: [optimize] steps: {exc}") from exc
    try:
        pso = PSOConfig(
            variant=f.pso.variant,
            n_particles=f.pso.particles,
            n_epochs=f.pso.epochs,
            w=f.pso.w,
            c1=f.pso.c1,
            c2=f.pso.c2,
            rng_seed=f.pso.seed,
        )
    except ValueError as exc:
        raise ProfileError(f"{path}: [pso]: {exc}") from exc
    cmaes = CMAESSettings(**f.cmaes.model_dump())
    try:
        CMAESConfig(population=cmaes.population, sigma=cmaes.sigma)
        if cmaes.evaluations is not None:
            budget_epochs(cmaes.evaluations, cmaes.population or 2)
    except ValueError as exc:
        raise ProfileError(f"{path}: [cmaes]: {exc}") from exc
    try:
        protocol = Protocol.from_settings(f.analysis.model_dump())
    except ValueError as exc:  # the message starts with the field's name
        raise ProfileError(f"{path}: analysis.{exc}") from exc
    replication = f.replication.model_dump()
    replication["compare_readings"] = tuple(replication["compare_readings"])
    return Profile(
        path.stem,
        experiment,
        base_experiment,
        f.optimize.cost,
        f.optimize.backend,
        pso,
        f.pso.band,
        str(path),
        protocol,
        tuple(f.pso.tonic_range),
        replication,
        f.optimize.optimizer,
        cmaes,
        f.comparison.model_dump(),
        f.human_fit.model_dump(),
    )
