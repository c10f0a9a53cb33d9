"""The SNS fitted to people: CMA-ES over the network's free parameters and the reading's continuous network
unknowns, minimizing the distance of its PRTS sway responses from the human group's (docs/analysis.md).

The subject is run the way the human data were taken (analysis/data/README.md): the 80-state PRTS, eyes
closed (the SNS has no vision), at the data's amplitudes (0.5 and 1 deg p-p), through the driven-platform
plant on the compiled path, with one more run on a still platform for its tonic tension. Its FRF is
Peterka's estimate (analysis.frequency). The cost of a candidate is

    mean over conditions and bands of  c * (z_gain^2 + z_phase^2) + (1 - c) * 2 * Z_INCOHERENT^2
    + sum over muscles of  max(0, tonic tension % of F_max - TONIC_LIMIT_PERCENT)^2 / TONIC_SCALE^2

with z the band's log-gain and circular-phase z-scores against the group (analysis.human.z_scores: the
human SD is the unit) and c its coherence: a band whose response does not follow the tilt counts as far
outside, so an erratic subject is not rewarded for its noise. A run that fails costs the optimizer's
penalty. The fit never reads the 242-state protocol, the other amplitudes or the study's sinusoid: those
are its out-of-sample checks (``python -m analysis frequency`` on the fitted subject).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from analysis.frequency import estimate_band_frequency_response
from analysis.human import compare_with_human, load_human_frfs, matching_condition
from analysis.protocol import stimulus_of
from pipeline.cosim.compiled import CompiledClosedLoop
from pipeline.cosim.master import held_platform
from pipeline.optim.pso import Problem
from pipeline.run.rundir import OutputFolder, add_force_option, check_output_path
from pipeline.study.balance import FREE_PARAMETER_RANGES, HUMAN_FIT_OPTIONS, build_balance_network
from pipeline.study.experiment import Experiment, shortened
from pipeline.study.profile import DEFAULT_TONIC_RANGE
from pipeline.study.protocol import HUMAN_AMPLITUDES_DEG, HUMAN_PRTS_STATES, Condition
from pipeline.study.readings import STRUCTURE_VALUES, UNKNOWN_BY_NAME, UNKNOWNS, Unknown

#: the z of a band whose coherence is 0: four SD from people, in gain and in phase
Z_INCOHERENT = 4.0
#: tonic tension allowed in quiet stance, % of F_max per muscle, and the excess that costs as much as one
#: band 1 SD off. No stored source gives people's quiet-stance activation in % of maximal force; 10 % is a
#: project choice, low enough that the controller cannot stand by co-contraction (docs/analysis.md)
TONIC_LIMIT_PERCENT = 10.0
TONIC_SCALE = 2.0
#: the cost of a subject that rests on the ankle stop for a whole run: as much again as following nothing
#: (every band incoherent). A subject that leans on the stop moves with the platform (gain 1, phase 0 at low
#: frequencies), closer to people's low-frequency response than one that sways and falls: without this term
#: the fit prefers a fallen subject (measured: the first structured fit ended on the stop, cost 20.6)
ON_STOP_COST = 2.0 * Z_INCOHERENT**2
#: an ankle within this of its stop's limit counts as resting on it: the stop's softplus already carries a
#: leaning body there (one without angle feedback rests at 7.9 deg of the 8 deg limit), and a subject that
#: sways as people do under a 1 deg p-p tilt comes nowhere near
ON_STOP_MARGIN_DEG = 1.0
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


def fit_conditions(cycles: int) -> list[Condition]:
    """The human data's conditions: 80-state PRTS at each of its amplitudes."""
    return [Condition(HUMAN_PRTS_STATES, a, cycles) for a in HUMAN_AMPLITUDES_DEG]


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


def subject_of(experiment: Experiment, design_values: dict[str, float]) -> Experiment:
    """The experiment with a candidate's design values in its [design] section."""
    return dataclasses.replace(experiment, design={**experiment.design, **design_values})


def band_cost(comparison: dict) -> float:
    """Mean over the bands of c (z_gain^2 + z_phase^2) + (1 - c) 2 Z_INCOHERENT^2."""
    terms = []
    for b in comparison["bands"]:
        c = (
            0.0
            if b["coherence"] is None or not math.isfinite(b["coherence"])
            else min(max(b["coherence"], 0.0), 1.0)
        )
        terms.append(c * (b["gain_z"] ** 2 + b["phase_z"] ** 2) + (1.0 - c) * 2.0 * Z_INCOHERENT**2)
    return float(np.mean(terms))


def tonic_penalty(tonic_percent: dict[str, float]) -> float:
    return float(sum(max(0.0, p - TONIC_LIMIT_PERCENT) ** 2 for p in tonic_percent.values()) / TONIC_SCALE**2)


def on_stop_penalty(on_stop_fraction: dict[str, float]) -> float:
    """ON_STOP_COST times the mean over the runs of the share of time the ankle rests on its stop."""
    return ON_STOP_COST * float(np.mean(list(on_stop_fraction.values())))


def run_subject(driven_fmu, experiment: Experiment, free: np.ndarray, cycles: int) -> dict:
    """One subject through the human conditions and a still platform: each condition's comparison with
    people, the quiet-stance tonic tension, the cost; None entries where a run failed."""
    conditions = fit_conditions(cycles)
    stimuli = [stimulus_of(c) for c in conditions]
    period = stimuli[0].period_s
    x = shortened(experiment, cycles * period)
    human = load_human_frfs()
    n_runs = len(conditions) + 1
    with CompiledClosedLoop(driven_fmu, x, n_runs) as loop:
        platform = np.zeros((n_runs, loop.n_steps, 2))
        for i, st in enumerate(stimuli):
            platform[i] = held_platform(
                st.position, st.velocity, loop.n_steps, x.simulation.communication_step_s
            )
        trajectories = loop.run(np.tile(free, (n_runs, 1)), platform=platform)
        f_max = loop.plant_constants.max_tension_N  # F_max, the muscles' cap (not the cost's T_max)
        on_stop_deg = math.degrees(loop.plant_constants.joint_limit_rad) - ON_STOP_MARGIN_DEG
    failed = [f.message for f in trajectories.failures if f is not None]
    if failed:
        return {"cost": math.inf, "failure": failed[0]}
    t = trajectories.time_s[:-1]
    comparisons = {}
    for i, (condition, st) in enumerate(zip(conditions, stimuli, strict=True)):
        body = np.radians(trajectories.data["body_angle_deg"][i, :-1])
        frf = estimate_band_frequency_response(t, st.position(t), body, st, label=condition.label)
        comparisons[condition.label] = compare_with_human(
            frf, matching_condition(human, condition.amplitude_deg)
        )
    settled = trajectories.time_s >= period
    quiet = len(conditions)
    tonic = {
        m: 100.0 * float(np.mean(trajectories.data[f"tension_{m}_N"][quiet, settled])) / f_max
        for m in ("cw", "ccw")
    }
    runs = [c.label for c in conditions] + ["quiet_stance"]
    on_stop = {
        run: float(np.mean(np.abs(trajectories.data["ankle_angle_deg"][i]) >= on_stop_deg))
        for i, run in enumerate(runs)
    }
    cost = float(np.mean([band_cost(c) for c in comparisons.values()]))
    cost += tonic_penalty(tonic) + on_stop_penalty(on_stop)
    return {
        "cost": cost,
        "comparisons": comparisons,
        "quiet_tonic_percent_fmax": tonic,
        "on_stop_fraction": on_stop,
    }


def run_candidate(driven_fmu, experiment: Experiment, names: tuple, x, cycles: int) -> dict:
    """run_subject for a candidate of the search: its network unknowns set, its free parameters in the
    network's order."""
    free, design_values = split(names, x)
    subject = subject_of(experiment, design_values)
    spec = build_balance_network(subject.balance_design())
    return run_subject(
        Path(driven_fmu), subject, np.array([free[n] for n in spec.free_parameter_names()]), cycles
    )


def evaluate_candidate(driven_fmu, experiment: Experiment, names: tuple, x, cycles: int) -> float:
    """The cost of one candidate (a worker's job: experiment and names travel with it)."""
    return run_candidate(driven_fmu, experiment, names, x, cycles)["cost"]


def load_subject(fit_dir: Path, experiment: Experiment) -> tuple[Experiment, Path]:
    """A fitted subject (a folder of fit-human) on `experiment`: the experiment with its fitted design
    values, and its free-parameter file. Refuses a subject fitted under another reading."""
    from pipeline.run.files import read_json

    fitted = read_json(fit_dir / "fit.json", ValueError, "run python -m analysis fit-human first")
    if fitted["reading"] != experiment.reading:
        raise ValueError(
            f"--subject {fit_dir} was fitted under the reading {fitted['reading']!r}, this analysis runs "
            f"{experiment.reading!r}"
        )
    return subject_of(experiment, fitted["design_values"]), fit_dir / "best_params.json"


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
    from pipeline.optim.pso.progress import EpochProgress

    problem = fit_problem(experiment, start, tonic_range, options)

    def evaluate(X):
        return np.array(executor.map(evaluate_candidate, [(experiment, problem.names, x, cycles) for x in X]))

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


def score_subject(fit_dir: Path, plant_fmu: Path, experiment: Experiment) -> dict:
    """The fitted subject at the study's own task, never fitted to it: the experiment's sinusoidal
    platform through the plant FMU, scored by the scorecard's rows for a tuned design (tracking and
    co-activation, pipeline.replication.scorecard)."""
    from pipeline.replication.run import score_design
    from pipeline.study.params import load_params

    subject, params = load_subject(fit_dir, experiment)
    free = load_params(params, build_balance_network(subject.balance_design()))
    claims = score_design(subject, plant_fmu, free)
    return {
        "experiment": subject.to_dict(),
        "claims": [c.to_dict() for c in claims],
        "passed": sum(c.passed for c in claims),
        "total": len(claims),
    }


def register(subparsers) -> None:
    s = subparsers.add_parser(
        "score-subject",
        help="the fitted subject on the study's sinusoid, scored by the scorecard (out of sample)",
        description=score_subject.__doc__,
    )
    s.add_argument("--profile", default="paper", help="the profile whose experiment (sinusoid) is run")
    s.add_argument("--subject", type=Path, required=True, metavar="FIT_DIR", help="a folder of fit-human")
    s.add_argument("--fmu", type=Path, help="the plant FMU with its own platform (default: the project's)")
    s.add_argument("--out", type=Path, required=True, help="output folder")
    add_force_option(s)
    s.set_defaults(func=run_score_subject)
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
    p.add_argument("--cluster", help='a Dask cluster: "local" or a scheduler address')
    p.add_argument("--fmu", type=Path, help="the driven-platform plant FMU (default: the project's)")
    p.add_argument("--resume", action="store_true", help="continue the fit in --out from its checkpoint")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    add_force_option(p)
    p.set_defaults(func=run)


def run_score_subject(args) -> int:
    from fmu.freshness import DEFAULT_PLANT_FMU, require_current_fmu
    from pipeline.cosim.runfiles import write_json
    from pipeline.run.provenance import record
    from pipeline.study.profile import load_profile

    check_output_path(args.out)
    fmu = args.fmu or DEFAULT_PLANT_FMU
    require_current_fmu(fmu)
    scored = score_subject(args.subject, fmu, load_profile(args.profile).base_experiment)
    with OutputFolder(args.out, "score-subject", force=args.force) as folder:
        write_json(folder.path / "sinusoid.json", scored | {"provenance": record({"fmu": fmu})})
    for c in scored["claims"]:
        print(f"{c['id']}: {'PASS' if c['passed'] else 'FAIL'} ({c['value']})")
    return 0


def run(args) -> int:
    from fmu.freshness import DEFAULT_DRIVEN_FMU, require_current_fmu
    from pipeline.cosim.runfiles import write_json
    from pipeline.optim.cmaes import CMAESConfig
    from pipeline.run.executors import open_executor
    from pipeline.run.files import atomic_write_text
    from pipeline.run.provenance import record
    from pipeline.study.balance import STUDY_PSO
    from pipeline.study.profile import load_profile
    from pipeline.study.profile_schema import check_profile_keys

    check_output_path(args.out)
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
        executor = open_executor(fmu, args.workers, args.cluster)
        try:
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
        finally:
            executor.close()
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
            "provenance": record({"fmu": fmu}),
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
