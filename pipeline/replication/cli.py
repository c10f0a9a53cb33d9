"""``python -m pipeline replicate``: score the study's claims under a reading of its open choices.

Examples
--------
::

    python -m pipeline replicate --out build/replication
    python -m pipeline replicate --reading reconstruction_v1 --profile quick --out build/replication_v1
    python -m pipeline replicate --profile paper --opt build/pipeline/paper/opt build/opt_seed2 --out DIR

Runs the passive body, the study's Hilts values and its PSO values through the FMU at the experiment's
own steps, reads our PSO from the optimization folders given with --opt (one per PSO seed, made with
``python -m pipeline optimize`` under the same reading), and judges each claim of the scorecard
(docs/replication.md). Writes DIR/scorecard.json (claims, measures, the reading, the seeds' spread,
identifiability), DIR/scorecard.md, DIR/runs/<controller>/trajectory.csv and the figures
DIR/fig3_replication.{png,svg} and DIR/fig4_study_pso.{png,svg}. The exit status is 0 whether or not the
claims pass: the scorecard reports, it does not gate.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from fmu.freshness import default_plant_fmu, plant_fmu_help, require_current_fmu
from pipeline.cosim.runfiles import write_json
from pipeline.run.executors import add_cluster_option, check_executor_options
from pipeline.run.files import atomic_write_text
from pipeline.run.progress import Progress
from pipeline.run.provenance import record
from pipeline.run.rundir import OutputFolder, add_force_option, check_output_path
from pipeline.study.experiment import Experiment, load_experiment, with_reading

SCREEN_DOC = """Global sensitivity of the scorecard to the study's open choices (SALib Morris, then Sobol').

    python -m pipeline screen --profile paper --out build/screening

Morris elementary effects of every declared unknown on each scorecard measure (the study's Hilts and PSO
values as the controllers, at the profile's search steps), then Sobol' first-order and total indices of the
profile's `sobol_factors` continuous unknowns that matter most to the scorecard margin, the others (and
every named alternative) at the reading's values. Sizes come from the profile's [replication] section.
Writes DIR/sensitivity.json and DIR/sensitivity.md.
"""


SEARCH_DOC = """Search the declared space of readings for those under which the study's own values pass.

    python -m pipeline search --profile paper --out build/search

A Latin-hypercube sample over every unknown, then, for the combinations of named alternatives that came
closest, a particle swarm over the continuous unknowns maximizing the scorecard margin and the tonic
landscape's prediction of row 5 (pipeline.replication.search). Sizes come from the profile's [replication]
section. Writes DIR/search.json (every point and its measures, the combinations, the refined points) and
DIR/search.md. Row 5 itself needs the PSO: run `replicate` with `optimize` folders under a candidate.
"""


def _sampling_command(subparsers, name: str, help: str, doc: str, func) -> argparse.ArgumentParser:
    """A command that samples reading points of a profile's experiment on worker processes."""
    p = subparsers.add_parser(
        name, help=help, description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--profile", default="paper", help="paper, quick, or a profile .toml file")
    p.add_argument("--workers", type=int, help="worker processes (default: all cores)")
    add_cluster_option(p, "the reading points' evaluations")
    p.add_argument("--seed", type=int, default=1, help="sampling seed")
    p.add_argument("--fmu", type=Path, help=plant_fmu_help())
    p.add_argument("--out", type=Path, required=True, help="output folder")
    add_force_option(p)
    p.set_defaults(func=func)
    return p


def register(subparsers) -> None:
    r = _sampling_command(
        subparsers,
        "search",
        "search the study's open choices for readings under which its own values pass the scorecard",
        SEARCH_DOC,
        search,
    )
    r.add_argument("--resume", action="store_true", help="continue an interrupted search in --out")
    q = _sampling_command(
        subparsers,
        "screen",
        "global sensitivity of the replication scorecard to the study's open choices (Morris, Sobol')",
        SCREEN_DOC,
        screen,
    )
    q.add_argument(
        "--reading", help="the reading whose values the Sobol' step holds (default: the profile's)"
    )
    p = subparsers.add_parser(
        "replicate",
        help="score the study's claims (the replication scorecard) under a reading of its open choices",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    source = p.add_mutually_exclusive_group()
    source.add_argument(
        "--profile", help="use the experiment of an optimization profile (paper, quick, FILE)"
    )
    source.add_argument("--experiment", help="an experiment (default fsa)")
    p.add_argument("--reading", help="a reading of the open choices (default: the experiment's)")
    p.add_argument(
        "--also-reading",
        action="append",
        default=[],
        metavar="NAME",
        help="score this reading too, beside the first (repeatable; default with --more-seeds: the "
        "profile's [replication] compare_readings): OUT/readings/NAME/, its PSO seeds in "
        "DIR/NAME/seed_<k> of --more-seeds; OUT/readings.{json,md} put them side by side",
    )
    p.add_argument(
        "--opt",
        type=Path,
        nargs="*",
        default=[],
        help="finished optimization folders (one per seed) of the first reading",
    )
    p.add_argument(
        "--more-seeds",
        type=Path,
        metavar="DIR",
        help="with --profile: run the profile's further PSO seeds (up to its [replication] seeds) into "
        "DIR/seed_<k> (resumed where they stopped) and score them too",
    )
    p.add_argument("--workers", type=int, help="worker processes for --more-seeds (default: all cores)")
    add_cluster_option(p, "the further seeds' optimizations (--more-seeds)")
    p.add_argument(
        "--seeds", type=int, help="with --more-seeds: how many seeds in all (default: the profile's)"
    )
    p.add_argument("--fmu", type=Path, help=plant_fmu_help())
    p.add_argument("--out", type=Path, required=True, help="output folder")
    add_force_option(p)
    p.set_defaults(func=run)


def run_more_seeds(
    profile_name,
    reading,
    fmu_path,
    out: Path,
    given: list[Path],
    workers,
    seeds: int | None = None,
    cluster: str | None = None,
) -> list[Path]:
    """Run the profile's PSO for the seeds from its own on until `given` and these make `seeds` (default:
    the profile's [replication] seeds), each in out/seed_<k> under the optimize command's folder rules
    (resumed where it stopped), on `workers` local processes or on the Dask `cluster`."""
    import json

    from pipeline.optimize.cli import RESUMABLE
    from pipeline.optimize.resources import prepare_run
    from pipeline.optimize.run import run_optimization
    from pipeline.study.profile import load_profile
    from pipeline.study.profile_schema import check_profile_keys

    base = load_profile(profile_name, reading=reading)
    # --seeds stands for the profile's key, and is held to its bounds
    check_profile_keys("the command line", "replication", seeds=seeds)
    total = base.replication["seeds"] if seeds is None else seeds
    taken = {json.loads((Path(f) / "result.json").read_text())["seed"] for f in given}
    candidates = range(base.pso.rng_seed, base.pso.rng_seed + total + len(taken))
    wanted = [s for s in candidates if s not in taken][: max(total - len(taken), 0)]
    folders = []
    for seed in wanted:
        folder = out / f"seed_{seed}"
        if not (folder / "result.json").is_file():
            profile = load_profile(profile_name, seed=seed, reading=reading)
            n_workers = prepare_run(profile, workers, 2, cluster)
            with OutputFolder(folder, "optimize", resume=True, keep_on_failure=RESUMABLE) as held:
                run_optimization(
                    profile, fmu_path, held.path, workers=n_workers, resume=True, cluster=cluster
                )
        folders.append(folder)
    return folders


def _experiment(args) -> Experiment:
    if args.profile:
        from pipeline.study.profile import load_profile

        return load_profile(args.profile, reading=args.reading).base_experiment
    experiment = load_experiment(args.experiment or "fsa")
    return with_reading(experiment, args.reading) if args.reading else experiment


def run(args: argparse.Namespace) -> int:
    from pipeline.optimize.run import evaluations
    from pipeline.replication.run import replicate, side_by_side, side_by_side_markdown, write
    from pipeline.study.readings import get_reading

    started = time.perf_counter()
    check_output_path(args.out)
    if (args.more_seeds or args.also_reading) and not args.profile:
        raise ValueError("--more-seeds and --also-reading need --profile (the optimization of each seed)")
    if args.more_seeds:
        check_output_path(args.more_seeds)
    elif args.cluster is not None:
        raise ValueError("--cluster runs the further seeds' optimizations: it needs --more-seeds DIR")
    check_executor_options(args.workers, args.cluster)
    experiment = _experiment(args)
    others = list(dict.fromkeys(args.also_reading))
    for name in others:
        get_reading(name)  # an unknown name is refused before any work
    if experiment.reading in others:
        raise ValueError(f"--also-reading {experiment.reading}: that is the first reading already")
    if others and not args.more_seeds:
        raise ValueError("--also-reading needs --more-seeds DIR: each reading's PSO seeds run there")
    if not others and args.more_seeds:  # the profile's readings to compare, but the first
        from pipeline.study.profile import load_profile

        compare = load_profile(args.profile, reading=args.reading).replication["compare_readings"]
        others = [name for name in compare if name != experiment.reading]
    fmu = default_plant_fmu(args.fmu)
    require_current_fmu(fmu)
    with OutputFolder(args.out, "replicate", force=args.force) as folder:
        folders = list(args.opt)
        if args.more_seeds:
            folders += run_more_seeds(
                args.profile,
                args.reading,
                fmu,
                args.more_seeds,
                folders,
                args.workers,
                args.seeds,
                args.cluster,
            )
        result = replicate(experiment, fmu, folders)
        result["record"]["provenance"] = record({"fmu": fmu}, evaluation=evaluations(folders))
        result["record"]["wall_time_s"] = time.perf_counter() - started
        write(result, folder.path)
        cards = {experiment.reading: result["record"]}
        for name in others:
            seeds = run_more_seeds(
                args.profile, name, fmu, args.more_seeds / name, [], args.workers, args.seeds, args.cluster
            )
            also = replicate(_experiment(argparse.Namespace(**{**vars(args), "reading": name})), fmu, seeds)
            also["record"]["provenance"] = record({"fmu": fmu}, evaluation=evaluations(seeds))
            write(also, folder.path / "readings" / name)
            cards[name] = also["record"]
        table = side_by_side(cards)
        write_json(folder.path / "readings.json", table)
        atomic_write_text(folder.path / "readings.md", side_by_side_markdown(table))
    for name, card in cards.items():
        print(
            f"{name}: {card['passed']} of {card['total']} claims, {card['held_out_passed']} of "
            f"{card['held_out_total']} held-out rows pass"
        )
        for claim in [*card["claims"], *card["held_out"]]:
            print(f"  {'pass' if claim['passed'] else 'FAIL'}  {claim['id']}: {claim['value']}")
    print(f"scorecards: {args.out / 'readings.md'}")
    return 0


def screen(args: argparse.Namespace) -> int:
    from pipeline.replication import screening
    from pipeline.replication.evaluate import PointEvaluator
    from pipeline.study.profile import load_profile
    from pipeline.study.readings import UNKNOWNS

    started = time.perf_counter()
    check_output_path(args.out)
    check_executor_options(args.workers, args.cluster)
    profile = load_profile(args.profile, reading=args.reading)
    sizes = profile.replication
    fmu = default_plant_fmu(args.fmu)
    require_current_fmu(fmu)
    base = screening.reading_point(profile.experiment, fmu)
    total = sizes["morris_trajectories"] * (len(UNKNOWNS) + 1) + sizes["sobol_samples"] * (
        sizes["sobol_factors"] + 2
    )
    with (
        OutputFolder(args.out, "screen", force=args.force) as folder,
        Progress("screen (Morris, Sobol')", total, "reading points") as progress,
        PointEvaluator(
            fmu, profile.experiment, args.workers, progress=progress, cluster=args.cluster
        ) as evaluate,
    ):
        morris = screening.morris(evaluate, sizes["morris_trajectories"], args.seed)
        factors = screening.continuous(screening.ranked(morris))[: sizes["sobol_factors"]]
        sobol = screening.sobol(evaluate, factors, base, sizes["sobol_samples"], args.seed)
        result = {
            "profile": profile.name,
            "reading": profile.experiment.reading,
            "base": base,
            "morris": morris,
            "sobol": sobol,
            "evaluations": evaluate.evaluations,
            "provenance": record({"fmu": fmu}, evaluation=evaluate.describe()),
            "wall_time_s": time.perf_counter() - started,
        }
        write_json(folder.path / "sensitivity.json", result)
        atomic_write_text(folder.path / "sensitivity.md", screening.markdown(result, SENSITIVITY_COLUMNS))
    print(
        f"{result['evaluations']} reading points in {result['wall_time_s']:.0f} s; "
        f"most influential: {', '.join(factors)}"
    )
    return 0


#: the measures the sensitivity table shows (all are in sensitivity.json)
SENSITIVITY_COLUMNS = (
    "margin",
    "hilts_non_harmonic_share",
    "tracking_ratio",
    "pso_rms_deg",
    "pso_lag_deg",
    "pso_floor_min",
)


def search(args: argparse.Namespace) -> int:
    from pipeline.replication import search as readings_search
    from pipeline.replication.evaluate import PointEvaluator
    from pipeline.study.profile import load_profile

    started = time.perf_counter()
    check_output_path(args.out)
    check_executor_options(args.workers, args.cluster)
    profile = load_profile(args.profile)
    fmu = default_plant_fmu(args.fmu)
    require_current_fmu(fmu)
    # the search keeps its sample and each refinement in the folder, so a rerun continues (--resume)
    with (
        OutputFolder(
            args.out,
            "search",
            force=args.force,
            resume=args.resume,
            resumable=True,
            keep_on_failure=("samples.json", "refined.json"),
        ) as folder,
        PointEvaluator(fmu, profile.experiment, args.workers, cluster=args.cluster) as evaluate,
    ):
        result = readings_search.run_search(evaluate, profile, args.seed, folder.path)
        provenance = record({"fmu": fmu}, evaluation=evaluate.describe())
        result |= {"provenance": provenance, "wall_time_s": time.perf_counter() - started}
        write_json(folder.path / "search.json", result)
        atomic_write_text(folder.path / "search.md", readings_search.markdown(result))
    best = result["refined"][0] if result["refined"] else None
    if best:
        print(f"best refined objective {best['objective']:.3f}: {best['point']}")
    return 0
