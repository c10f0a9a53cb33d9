"""``python -m pipeline optimize``: the study's two-stage PSO of the balance SNS, or CMA-ES on its search.

Examples
--------
::

    python -m pipeline optimize --profile quick --out build/opt/quick
    python -m pipeline optimize --profile paper --workers 2 --out build/opt/paper
    python -m pipeline optimize --profile paper --resume --out build/opt/paper     # after an interruption
    python -m pipeline optimize --profile paper --cluster local --workers 2 --out build/opt/paper
    python -m pipeline optimize --profile paper --optimizer cmaes --out build/opt/paper-cmaes
    python -m pipeline optimize --profile paper --cluster tcp://10.0.0.5:8786 --out build/opt/paper

--cluster evaluates the swarms on Dask (docs/cluster.md): `local` starts a LocalCluster on the loopback
interface, an address connects to a running scheduler (tcp:// is unauthenticated: use tls:// off a
trusted network). The results are identical to the local process pool's.

Writes DIR/result.json (best parameters per stage, costs and cost terms, seed, profile, provenance),
DIR/history.csv (per stage and epoch: best cost, mean cost, swarm spread), DIR/best_params.json (usable
as `simulate --params`), the study's Tables 1-2 as DIR/table1_tonic.{csv,md} and
DIR/table2_synapses.{csv,md}, and per stage a checkpoint, a result and a history file.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from fmu.freshness import DEFAULT_PLANT_FMU, require_current_fmu

from .profile import OPTIMIZERS, load_profile
from .run import STAGES, run_optimization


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
    p.add_argument(
        "--optimizer",
        choices=OPTIMIZERS,
        help="pso (the study's, the default) or cmaes (CMA-ES on the same search); overrides the profile",
    )
    p.add_argument(
        "--workers", type=int, help="worker processes, local or of --cluster local (default: all cores)"
    )
    p.add_argument(
        "--cluster",
        metavar="local|tcp://HOST:PORT",
        help="evaluate on Dask: a LocalCluster on this machine, or a running scheduler (docs/cluster.md)",
    )
    p.add_argument("--resume", action="store_true", help="continue from the checkpoints in --out")
    p.add_argument(
        "--fmu", type=Path, default=DEFAULT_PLANT_FMU, help=f"plant FMU (default {DEFAULT_PLANT_FMU})"
    )
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    profile = load_profile(args.profile, seed=args.seed, cost=args.cost, optimizer=args.optimizer)
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.cluster is not None:
        from .cluster import check_cluster

        check_cluster(args.cluster, args.workers)
    require_current_fmu(args.fmu)
    stages = tuple(STAGES) if args.stage == "both" else (args.stage,)
    try:
        result = run_optimization(
            profile, args.fmu, args.out, stages, args.workers, args.resume, cluster=args.cluster
        )
    except FileExistsError as exc:
        raise OSError(f"{exc}; pass --resume to continue that run, or choose another --out") from exc
    summary = {
        s: {"start_cost": r["start_cost"], "best_cost": r["best_cost"]} for s, r in result["stages"].items()
    }
    print(json.dumps(summary))
    return 0
