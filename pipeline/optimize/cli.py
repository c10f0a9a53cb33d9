"""``python -m pipeline optimize``: the study's two-stage PSO of the balance SNS, or CMA-ES on its search.

Examples
--------
::

    python -m pipeline optimize --profile quick --out build/opt/quick
    python -m pipeline optimize --profile paper --workers 2 --out build/opt/paper
    python -m pipeline optimize --profile paper --resume --out build/opt/paper     # after an interruption
    python -m pipeline optimize --profile paper --stop-when converged --out build/opt/paper-converged
    python -m pipeline optimize --profile paper --cluster local --workers 2 --out build/opt/paper
    python -m pipeline optimize --profile paper --optimizer cmaes --out build/opt/paper-cmaes
    python -m pipeline optimize --profile paper --cluster tcp://10.0.0.5:8786 --out build/opt/paper

--cluster evaluates the swarms on Dask (docs/cluster.md): `local` starts a LocalCluster on the loopback
interface, an address connects to a running scheduler (tcp:// is unauthenticated: use tls:// off a
trusted network). The results are identical to the local process pool's.

--out must be a new or empty folder, or one of an earlier run: --resume continues it (every finished stage
and checkpoint must belong to this run: same profile, seed, cost, FMU and sources), --force replaces it.
One command at a time may write a folder. Ctrl-C (or SIGTERM) stops the workers and keeps the last
checkpoint: --resume then continues to the result the run would have had uninterrupted.

--stop-when converged ends each stage at the epoch at which it has converged (its best cost no longer
improving over a window of epochs: pipeline.optim.pso.convergence_epoch, docs/pso.md) instead of running every
epoch of the profile as the study does. Each stage's record gives that epoch (converged_epoch) either way.

Writes DIR/result.json (best parameters per stage, costs and cost terms, seed, profile, provenance),
DIR/history.csv (per stage and epoch: best cost, mean cost, swarm spread), DIR/best_params.json (usable
as `simulate --params`), the study's Tables 1-2 as DIR/table1_tonic.{csv,md} and
DIR/table2_synapses.{csv,md}, and per stage a checkpoint, a result and a history file.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from fmu.freshness import default_plant_fmu, plant_fmu_help, require_current_fmu
from pipeline.optim.pso import CONVERGENCE_PATIENCE, CONVERGENCE_RTOL, STOP_CRITERIA
from pipeline.optimize.resources import prepare_run
from pipeline.optimize.run import STAGES, run_optimization
from pipeline.run.executors import add_cluster_option, check_executor_options
from pipeline.run.interrupt import Interrupted
from pipeline.run.rundir import OutputFolder, add_force_option, check_output_path
from pipeline.study.profile import OPTIMIZERS, load_profile

#: what a failed or interrupted run keeps, so that --resume can continue it
RESUMABLE = ("checkpoint_*.json", "stage_*.json", "history_*.csv")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "optimize",
        help="two-stage, FSA-seeded PSO of the balance SNS",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--profile", default="paper", help="paper, quick, or a profile .toml file")
    p.add_argument("--stage", choices=("tonic", "synapses", "both"), default="both")
    p.add_argument("--seed", type=int, help="PSO random seed (overrides the profile)")
    p.add_argument("--cost", choices=("study", "coactivation"), help="cost variant (overrides the profile)")
    p.add_argument("--reading", help="a reading of the study's open choices (overrides the profile's)")
    p.add_argument(
        "--optimizer",
        choices=OPTIMIZERS,
        help="pso (the study's, the default) or cmaes (CMA-ES on the same search); overrides the profile",
    )
    p.add_argument(
        "--workers", type=int, help="worker processes, local or of --cluster local (default: all cores)"
    )
    add_cluster_option(p, "the swarms' evaluations")
    continuation = p.add_mutually_exclusive_group()  # --force discards what --resume continues
    continuation.add_argument(
        "--resume", action="store_true", help="continue the run in --out (its checkpoints)"
    )
    add_force_option(continuation)
    p.add_argument(
        "--stop-when",
        choices=STOP_CRITERIA,
        help=f"(PSO) stop each stage once it has converged (its best cost improved by at most "
        f"{CONVERGENCE_RTOL:g} over the last {CONVERGENCE_PATIENCE} epochs); default: every epoch of the "
        "profile (the study's)",
    )
    p.add_argument("--fmu", type=Path, help=plant_fmu_help())
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    check_output_path(args.out)
    profile = load_profile(
        args.profile, seed=args.seed, cost=args.cost, reading=args.reading, optimizer=args.optimizer
    )
    check_executor_options(args.workers, args.cluster)
    fmu = default_plant_fmu(args.fmu)
    require_current_fmu(fmu)
    stages = tuple(STAGES) if args.stage == "both" else (args.stage,)
    workers = prepare_run(profile, args.workers, len(stages), args.cluster)
    try:
        with OutputFolder(
            args.out,
            "optimize",
            force=args.force,
            resume=args.resume,
            resumable=True,
            keep_on_failure=RESUMABLE,
        ) as folder:
            result = run_optimization(
                profile,
                fmu,
                folder.path,
                stages,
                workers,
                args.resume,
                cluster=args.cluster,
                stop_when=args.stop_when,
            )
    except Interrupted as exc:
        kept = args.out.is_dir() and any(args.out.glob("checkpoint_*.json"))
        advice = "continue with --resume" if kept else f"nothing was kept in {args.out}"
        raise Interrupted(exc.signum, f"{exc.detail}; {advice}") from None
    summary = {
        s: {"start_cost": r["start_cost"], "best_cost": r["best_cost"]} for s, r in result["stages"].items()
    }
    print(json.dumps(summary))
    return 0
