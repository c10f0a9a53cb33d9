"""Reproducible, resumable particle swarm optimization (the study's PSO and a textbook variant).

Typical use::

    from pipeline.optim.pso import PSOConfig, Problem, minimize

    problem = Problem.around(fsa_values, names)          # +/- 20 % bounds, signs kept
    result = minimize(evaluate, problem, PSOConfig(rng_seed=1), checkpoint="build/pso/stage1.ckpt")
    result.best_params, result.best_cost
    result.write_history_csv("build/pso/stage1_history.csv")

See ``docs/pso.md`` for the algorithm, the two variants, and the checkpoint format. The problem, the
evaluator, the progress, the epoch records and the checkpoint envelope are the optimizers' shared ones
(:mod:`pipeline.optim`), named here too as the swarm's interface.
"""

from pipeline.optim.checkpoint import CheckpointError, CheckpointMismatchError
from pipeline.optim.evaluate import ParticleEvaluator
from pipeline.optim.history import HISTORY_COLUMNS, EpochRecord
from pipeline.optim.problem import DEFAULT_BAND, Problem, SubProblem, band_bounds, subproblem
from pipeline.optim.progress import EpochProgress, ProgressUpdate
from pipeline.optim.pso.checkpoint import load_checkpoint
from pipeline.optim.pso.config import STUDY_DECIMALS, VARIANTS, PSOConfig
from pipeline.optim.pso.result import PSOResult
from pipeline.optim.pso.swarm import (
    CONVERGENCE_PATIENCE,
    CONVERGENCE_RTOL,
    STOP_CRITERIA,
    convergence_epoch,
    minimize,
)

__all__ = [
    "CONVERGENCE_PATIENCE",
    "CONVERGENCE_RTOL",
    "DEFAULT_BAND",
    "HISTORY_COLUMNS",
    "STOP_CRITERIA",
    "STUDY_DECIMALS",
    "VARIANTS",
    "CheckpointError",
    "CheckpointMismatchError",
    "EpochProgress",
    "EpochRecord",
    "PSOConfig",
    "PSOResult",
    "ParticleEvaluator",
    "Problem",
    "ProgressUpdate",
    "SubProblem",
    "band_bounds",
    "convergence_epoch",
    "load_checkpoint",
    "minimize",
    "subproblem",
]
