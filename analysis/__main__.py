"""``python -m analysis``: pre-/post-optimization analysis of the SNS closed loop.

    python -m analysis frequency [--params FILE.json | --study-values pso] [--reading NAME]
                                 [--experiment fsa | --profile quick] [--amplitudes-deg 0.5 1 2]
                                 [--cycles 6] [--fmu DRIVEN.fmu] [--workers N] [--cluster ADDR]
                                 --out DIR
    python -m analysis bench [--full] [--out build/bench/results.json]
    python -m analysis fit-human --profile paper [--without OPTION] --out DIR
    python -m analysis score-subject --profile paper --subject FIT_DIR --out DIR
    python -m analysis report --run-dir build/pipeline/quick --out build/pipeline/quick/report
                              --results build/pipeline/quick/results.json

`frequency` runs Peterka's protocol (PRTS tilts through the driven-platform FMU; the profile's [analysis]
section or the default: 242 states at 0.5, 1, 2, 4, 8 deg p-p, 6 cycles, and the 80-state PRTS at the
human data's 0.5 and 1 deg) on the experiment's design with the given parameters, and writes into DIR
frf.csv, protocol.json, icfit.json, human_comparison.json, peterka.json, linearization.json,
comparison.json and the Bode figures bode_human and bode_amplitudes (.png, .svg); see
analysis/frequency_step.py and docs/analysis.md. DIR must be a new or empty folder, or --force replaces
the results of an earlier run in it; a failed or interrupted run leaves nothing.

`bench` times the evaluation paths of every layer, and `report` reads every step's results: with them
(report*.py, bench.py) this package's command line is the top layer (docs/architecture.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from analysis import bench, humanfit, subject_sinusoid
from analysis.frequency_step import STUDY_VALUES
from fmu.paths import check_new_file
from pipeline.cli import run_command
from pipeline.run.executors import add_cluster_option
from pipeline.run.rundir import OutputFolder, add_force_option


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m analysis", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("frequency", help="Peterka's protocol: PRTS FRFs, IC fits, human data, linearizations")
    values = p.add_mutually_exclusive_group()
    values.add_argument(
        "--params", type=Path, help="free parameters (JSON), default: the experiment's design"
    )
    values.add_argument(
        "--subject",
        type=Path,
        metavar="FIT_DIR",
        help="a fitted subject (a folder of fit-human): its fitted design values and free parameters",
    )
    values.add_argument(
        "--study-values",
        choices=sorted(STUDY_VALUES),
        help="the study's own parameter values (Tables 1-2: its Hilts or its PSO columns)",
    )
    p.add_argument("--reading", help="the reading of the study's open choices (default: the experiment's)")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--experiment", default="fsa", help="experiment whose design and steps are used")
    source.add_argument("--profile", help="a profile: its experiment and its [analysis] protocol")
    p.add_argument("--amplitudes-deg", type=float, nargs="+", help="PRTS amplitudes, deg peak to peak")
    p.add_argument("--cycles", type=int, help="PRTS cycles per amplitude, the first discarded")
    p.add_argument(
        "--fmu",
        type=Path,
        default=None,
        help="the driven-platform plant FMU (default: the project's build/fmu/BlockPersonDrivenPlatform.fmu)",
    )
    p.add_argument(
        "--workers", type=int, help="worker processes, one batch of runs each (default: 1, this process)"
    )
    add_cluster_option(p, "the protocol's batches of runs")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    add_force_option(p)
    r = sub.add_parser("report", help="the pipeline's HTML report and results.json from a run directory")
    r.add_argument("--run-dir", type=Path, required=True, help="the pipeline's run directory")
    r.add_argument("--out", type=Path, required=True, help="report directory (index.html)")
    r.add_argument("--results", type=Path, required=True, help="path of results.json")
    r.add_argument(
        "--force",
        action="store_true",
        help="replace the report in --out (the files an earlier report wrote) and the file --results names",
    )
    bench.register(sub)
    subject_sinusoid.register(sub)
    humanfit.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command in ("bench", "fit-human", "score-subject"):
        return run_command(args.func, args)
    if args.command == "report":
        return run_command(_report, args)
    return run_command(_frequency, args)


def _report(args: argparse.Namespace) -> int:
    from analysis.report import build_report

    check_new_file(args.results, args.force, "--results")
    with OutputFolder(args.out, "report", force=args.force):
        build_report(args.run_dir, args.out, args.results)
    print(f"wrote {args.out / 'index.html'} and {args.results}")
    return 0


def _frequency(args: argparse.Namespace) -> int:
    from analysis.frequency_step import run_frequency
    from fmu.freshness import DEFAULT_DRIVEN_FMU

    summary = run_frequency(
        args.fmu or DEFAULT_DRIVEN_FMU,
        args.experiment,
        args.params,
        args.out,
        profile=args.profile,
        amplitudes_deg=args.amplitudes_deg,
        cycles=args.cycles,
        study_values=args.study_values,
        reading=args.reading,
        force=args.force,
        subject=args.subject,
        workers=args.workers,
        cluster=args.cluster,
    )
    print(
        json.dumps(
            {"linear_prediction": summary["linear_prediction"], "human_inside": summary["human_inside"]}
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
