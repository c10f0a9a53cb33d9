"""``python -m pipeline compare-optimizers``: PSO against CMA-ES on equal budgets, over seeds.

Examples
--------
::

    python -m pipeline compare-optimizers --profile quick --out build/compare/quick
    python -m pipeline compare-optimizers --profile paper --reuse build/pipeline/paper/opt \\
        build/pipeline/paper/seeds --out build/pipeline/paper/optimizers

Runs the profile's two-stage optimization with each optimizer, for the [comparison] seeds and budgets
(fractions of the [pso] epochs; CMA-ES gets the PSO's evaluations), into OUT/runs/<budget>/<optimizer>/
seed_<k>; --resume continues what an earlier call left there, --force starts over; --reuse names finished
optimize folders (or folders of them) to take instead where they are the same run. Writes
OUT/comparison.json (every run's measures and the summary over seeds), OUT/comparison.md (the table),
OUT/convergence.png, OUT/costs.png and OUT/parameters.png. See docs/optimize.md.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from fmu.freshness import default_plant_fmu, plant_fmu_help, require_current_fmu
from pipeline.run.executors import add_cluster_option, check_executor_options
from pipeline.run.rundir import OutputFolder, add_force_option, check_output_path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "compare-optimizers",
        help="PSO against CMA-ES on equal evaluation budgets, over seeds",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--profile", default="paper", help="paper, quick, or a profile .toml file")
    p.add_argument("--seeds", type=int, help="seeds per optimizer and budget (default: the profile's)")
    p.add_argument(
        "--budgets", type=float, nargs="+", help="fractions of the profile's epochs (default: the profile's)"
    )
    p.add_argument("--reuse", type=Path, nargs="*", default=[], help="finished optimize folders to reuse")
    p.add_argument("--workers", type=int, help="worker processes (default: all cores)")
    add_cluster_option(p, "the optimizations' evaluations")
    p.add_argument("--fmu", type=Path, help=plant_fmu_help())
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument(
        "--resume", action="store_true", help="continue the comparison in --out: its finished runs are kept"
    )
    add_force_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.comparison.run import compare
    from pipeline.study.profile_schema import check_profile_keys

    # --seeds and --budgets stand for the profile's keys, and are held to their bounds
    check_profile_keys("the command line", "comparison", seeds=args.seeds, budgets=args.budgets)
    check_executor_options(args.workers, args.cluster)
    check_output_path(args.out)
    fmu = default_plant_fmu(args.fmu)
    require_current_fmu(fmu)
    # a failure keeps the runs (finished ones and checkpoints): --resume continues them
    with OutputFolder(
        args.out, "compare-optimizers", force=args.force, resume=args.resume, keep_on_failure=("runs/*",)
    ) as folder:
        record = compare(
            args.profile, fmu, folder.path, args.workers, args.reuse, args.seeds, args.budgets, args.cluster
        )
    print(json.dumps({"verdict": record["verdict"]}))
    return 0
