"""The SNS fitted to people: CMA-ES over the network's free parameters and the reading's continuous network
unknowns, minimizing the distance of its PRTS sway responses from the human group's (docs/analysis.md).

A candidate is a subject (analysis.subject): its cost is analysis.subject's distance from people under the
human data's conditions, with its penalties on tonic tension and on resting on the ankle stop. A run that
fails costs the optimizer's penalty. The candidates of a generation run in lockstep, one chunk per worker
(analysis.subject.run_subjects: each candidate's cost is the one it gets alone). The fit never reads the
242-state protocol, the other amplitudes or the study's sinusoid: those are its out-of-sample checks
(``python -m analysis frequency`` and ``score-subject`` on the fitted subject).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from analysis.subject import TONIC_LIMIT_PERCENT, Z_INCOHERENT, run_subjects, subject_of
from pipeline.optim.problem import Problem
from pipeline.run.executors import add_cluster_option, check_executor_options, opened_executor
from pipeline.run.rundir import OutputFolder, add_force_option, check_output_path
from pipeline.study.balance import FREE_PARAMETER_RANGES, HUMAN_FIT_OPTIONS, build_balance_network
from pipeline.study.experiment import Experiment
from pipeline.study.profile import DEFAULT_TONIC_RANGE
from pipeline.study.readings import STRUCTURE_VALUES, UNKNOWN_BY_NAME, UNKNOWNS, Unknown

#: the motor neurons' tonic drive, an unknown of the readings that is also an option of the fit
TONIC_DRIVE = UNKNOWN_BY_NAME["sum_bias_nA"]
#: the network unknowns of the readings that the fit always moves (continuous, target "design")
FITTED_UNKNOWNS = tuple(
    u for u in UNKNOWNS if u.target == "design" and not u.is_choice and u.name != TONIC_DRIVE.name
)
#: each option of the fit (HUMAN_FIT_OPTIONS): the BalanceDesign values it moves, over these ranges (the
#: structure options' own, pipeline.study.readings.STRUCTURE_VALUES, and the tonic drive). An option that is
#: off leaves its values at the design's (the structure off, the reading's tonic drive).
OPTION_PARAMETERS: dict[str, tuple[Unknown, ...]] = {**STRUCTURE_VALUES, "tonic_drive": (TONIC_DRIVE,)}
assert tuple(OPTION_PARAMETERS) == HUMAN_FIT_OPTIONS
#: the synapse parameters' search half-band around the seed (fraction)
SYNAPSE_BAND = 0.5


def fitted_values(options=HUMAN_FIT_OPTIONS) -> tuple[Unknown, ...]:
    """The design values a fit with these options moves: the always-fitted unknowns, then the options'."""
    unknown = sorted(set(options) - set(HUMAN_FIT_OPTIONS))
    if unknown:
        raise ValueError(f"unknown fit option(s) {unknown}; expected some of {list(HUMAN_FIT_OPTIONS)}")
    return FITTED_UNKNOWNS + tuple(p for o in HUMAN_FIT_OPTIONS if o in options for p in OPTION_PARAMETERS[o])


def fit_problem(
    experiment: Experiment,
    seed_free: dict[str, float],
    tonic_range: tuple[float, float] = DEFAULT_TONIC_RANGE,
    options=HUMAN_FIT_OPTIONS,
) -> Problem:
    """The search box: every free parameter (tonic currents over `tonic_range` times their start, the
    profile's tonic range; synapse parameters within SYNAPSE_BAND of it; both inside their physiological
    ranges), then each fitted design value over its declared range, starting at the design's value (the
    middle of the range for a structure option that the design has off)."""
    names, seed, lower, upper = [], [], [], []
    for name, value in seed_free.items():
        low, high = FREE_PARAMETER_RANGES[name]
        if name.endswith(".I_tonic"):
            a, b = value * tonic_range[0], value * tonic_range[1]
        else:
            a, b = sorted((value * (1 - SYNAPSE_BAND), value * (1 + SYNAPSE_BAND)))
        names.append(name)
        seed.append(value)
        lower.append(max(a, low))
        upper.append(min(b, high))
    design = experiment.balance_design()
    for unknown in fitted_values(options):
        value = float(getattr(design, unknown.name))
        names.append(unknown.name)
        seed.append(value if unknown.low <= value <= unknown.high else unknown.from_unit(0.5))
        lower.append(unknown.low)
        upper.append(unknown.high)
    return Problem(
        seed=seed,
        lower=lower,
        upper=upper,
        names=names,
        context={
            "fit": "human-frf",
            "experiment": experiment.to_dict(),
            "options": [o for o in HUMAN_FIT_OPTIONS if o in options],
        },
    )


def split(names, x) -> tuple[dict[str, float], dict[str, float]]:
    """A candidate as (free parameters, design values)."""
    values = dict(zip(names, map(float, x), strict=True))
    free = {k: v for k, v in values.items() if k in FREE_PARAMETER_RANGES}
    return free, {k: v for k, v in values.items() if k not in free}


def candidates(experiment: Experiment, names: tuple, X) -> list[tuple[dict[str, float], np.ndarray]]:
    """Candidates of the search as subjects (design values, free parameters in the network's order)."""
    subjects = []
    for x in X:
        free, design_values = split(names, x)
        spec = build_balance_network(subject_of(experiment, design_values).balance_design())
        subjects.append((design_values, np.array([free[n] for n in spec.free_parameter_names()])))
    return subjects


def run_candidate(driven_fmu, experiment: Experiment, names: tuple, x, cycles: int) -> dict:
    """analysis.subject.run_subject for a candidate of the search."""
    return run_subjects(Path(driven_fmu), experiment, candidates(experiment, names, [x]), cycles)[0]


def evaluate_candidates(driven_fmu, experiment: Experiment, names: tuple, X, cycles: int) -> list[float]:
    """The costs of a chunk of candidates, run in lockstep (a worker's job: experiment and names travel
    with it)."""
    records = run_subjects(Path(driven_fmu), experiment, candidates(experiment, names, X), cycles)
    return [r["cost"] for r in records]


def seed_values(experiment: Experiment, table: dict[str, float] | None) -> dict[str, float]:
    """The fit's start: a table of free parameters (the study's), or the design's defaults."""
    spec = build_balance_network(experiment.balance_design())
    names = spec.free_parameter_names()
    if table is None:
        return dict(zip(names, map(float, spec.free_parameter_defaults()), strict=True))
    return {n: float(table[n]) for n in names}


def fit(
    driven_fmu,
    experiment: Experiment,
    start: dict[str, float],
    config,
    executor,
    cycles: int,
    out: Path,
    resume: bool,
    tonic_range: tuple[float, float] = DEFAULT_TONIC_RANGE,
    options=HUMAN_FIT_OPTIONS,
):
    """Run the fit with these options on `executor`, checkpointed in `out`: (the CMA-ES result, the best
    subject's run_subject record, its free parameters, its fitted design values)."""
    from pipeline.optim import cmaes
    from pipeline.optim.progress import EpochProgress

    problem = fit_problem(experiment, start, tonic_range, options)

    def evaluate(X):
        chunks = [c for c in np.array_split(np.asarray(X), executor.slots()) if len(c)]
        costs = executor.map(evaluate_candidates, [(experiment, problem.names, c, cycles) for c in chunks])
        return np.concatenate(costs)

    result = cmaes.minimize(
        evaluate,
        problem,
        config,
        checkpoint=out / "checkpoint.json",
        resume=resume,
        progress=EpochProgress("fit-human"),
    )
    free, design_values = split(problem.names, result.best_position)
    best = run_candidate(driven_fmu, experiment, problem.names, result.best_position, cycles)
    return result, best, free, design_values


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(float(value))


def subject_toml(experiment: Experiment, design_values: dict[str, float]) -> str:
    """The fitted subject as an experiment file: the base experiment with the fitted design values in
    [design], so that every command runs it (``python -m analysis frequency --experiment FILE``)."""
    sections = {
        "experiment": {
            "description": f"{experiment.description}, fitted to human sway responses (analysis.humanfit)",
            "controller": experiment.controller,
            "duration_s": experiment.duration_s,
            "reading": experiment.reading,
        },
        "platform": dataclasses.asdict(experiment.platform),
        "initial": {"body_angle_deg": experiment.body_angle_deg},
        "simulation": dataclasses.asdict(experiment.simulation),
        "cost": dataclasses.asdict(experiment.cost),
        "design": subject_of(experiment, design_values).design,
        "plant": dict(experiment.plant),
    }
    lines = ["# written by python -m analysis fit-human"]
    for name, values in sections.items():
        if values:
            lines += ["", f"[{name}]", *(f"{k} = {_toml_value(v)}" for k, v in values.items())]
    return "\n".join(lines) + "\n"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "fit-human",
        help="fit the SNS to people's PRTS sway responses (CMA-ES; the SNS as a human subject)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--profile", default="paper", help="the profile whose experiment and reading are fitted")
    p.add_argument(
        "--start",
        choices=("study-pso", "design"),
        default="study-pso",
        help="the free parameters to start from",
    )
    for name, what in (
        ("population", "CMA-ES candidates per generation"),
        ("generations", "CMA-ES generations after the first"),
        ("cycles", "80-state PRTS cycles per condition, the first discarded"),
        ("seed", "CMA-ES seed"),
    ):
        p.add_argument(f"--{name}", type=int, help=f"{what} (default: the profile's [human_fit])")
    p.add_argument(
        "--without",
        action="append",
        default=[],
        choices=HUMAN_FIT_OPTIONS,
        help="fit without this option of the structure (repeatable; the ablation: docs/analysis.md)",
    )
    p.add_argument("--workers", type=int, help="worker processes (default: all cores)")
    add_cluster_option(p, "the candidates' evaluations")
    p.add_argument("--fmu", type=Path, help="the driven-platform plant FMU (default: the project's)")
    p.add_argument("--resume", action="store_true", help="continue the fit in --out from its checkpoint")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    add_force_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from fmu.freshness import DEFAULT_DRIVEN_FMU, require_current_fmu
    from pipeline.cosim.runfiles import write_json
    from pipeline.optim.cmaes import CMAESConfig
    from pipeline.run.files import atomic_write_text
    from pipeline.run.provenance import record
    from pipeline.study.balance import STUDY_PSO
    from pipeline.study.profile import load_profile
    from pipeline.study.profile_schema import check_profile_keys

    check_output_path(args.out)
    check_executor_options(args.workers, args.cluster)
    fmu = args.fmu or DEFAULT_DRIVEN_FMU
    require_current_fmu(fmu)
    profile = load_profile(args.profile)
    # the options stand for the profile's [human_fit] keys, and are held to their bounds
    check_profile_keys("the command line", "human_fit", **{k: getattr(args, k) for k in profile.human_fit})
    sizes = {k: v if getattr(args, k) is None else getattr(args, k) for k, v in profile.human_fit.items()}
    experiment = profile.base_experiment
    options = tuple(o for o in HUMAN_FIT_OPTIONS if o not in args.without)
    start = seed_values(experiment, dict(STUDY_PSO) if args.start == "study-pso" else None)
    config = CMAESConfig(
        population=sizes["population"], n_epochs=sizes["generations"], rng_seed=sizes["seed"]
    )
    started = time.perf_counter()
    with OutputFolder(
        args.out,
        "fit-human",
        force=args.force,
        resume=args.resume,
        resumable=True,
        keep_on_failure=("checkpoint.json",),
    ) as folder:
        with opened_executor(fmu, args.workers, args.cluster) as executor:
            evaluation = executor.describe()
            result, best, free, design_values = fit(
                fmu,
                experiment,
                start,
                config,
                executor,
                sizes["cycles"],
                folder.path,
                args.resume,
                profile.tonic_range,
                options,
            )
        summary = {
            "profile": args.profile,
            "reading": experiment.reading,
            "start": args.start,
            "cost": result.best_cost,
            "evaluations": result.n_evaluations,
            "generations": len(result.history),
            "free_parameters": free,
            "options": list(options),
            "design_values": design_values,
            "subject": best,
            "conditions": {
                label: {
                    k: c[k]
                    for k in ("both_inside", "both_inside_1sd", "n_bands", "rms_log_gain_db", "rms_phase_deg")
                }
                for label, c in best.get("comparisons", {}).items()
            },
            "settings": sizes
            | {
                "z_incoherent": Z_INCOHERENT,
                "tonic_limit_percent_fmax": TONIC_LIMIT_PERCENT,
            },
            "wall_time_s": time.perf_counter() - started,
            "provenance": record({"fmu": fmu}, evaluation=evaluation),
        }
        write_json(folder.path / "fit.json", summary)
        write_json(folder.path / "best_params.json", free)
        atomic_write_text(folder.path / "fitted_subject.toml", subject_toml(experiment, design_values))
        result.write_history_csv(folder.path / "history.csv")
    for label, c in summary["conditions"].items():
        print(
            f"{label}: inside people's +-1 SD in {c['both_inside_1sd']} of {c['n_bands']} bands, +-2 SD in "
            f"{c['both_inside']}; RMS {c['rms_log_gain_db']:.1f} dB, {c['rms_phase_deg']:.0f} deg"
        )
    print(f"cost {result.best_cost:.4g} after {result.n_evaluations} evaluations ({args.out / 'fit.json'})")
    return 0
