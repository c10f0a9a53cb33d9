"""Reproducible, resumable particle swarm optimization (the study's PSO and a textbook variant).

Typical use::

    from pipeline.pso import PSOConfig, Problem, minimize

    problem = Problem.around(fsa_values, names)          # +/- 20 % bounds, signs kept
    result = minimize(evaluate, problem, PSOConfig(rng_seed=1), checkpoint="build/pso/stage1.ckpt")
    result.best_params, result.best_cost
    result.write_history_csv("build/pso/stage1_history.csv")

See ``docs/pso.md`` for the algorithm, the two variants, and the checkpoint format.
"""

from .checkpoint import CheckpointError, CheckpointMismatchError, load_checkpoint
from .config import STUDY_DECIMALS, VARIANTS, PSOConfig
from .evaluate import ParticleEvaluator
from .problem import DEFAULT_BAND, Problem, SubProblem, band_bounds, subproblem
from .progress import EpochProgress, ProgressUpdate
from .result import HISTORY_COLUMNS, EpochRecord, PSOResult
from .swarm import minimize

__all__ = [
    "DEFAULT_BAND",
    "HISTORY_COLUMNS",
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
    "load_checkpoint",
    "minimize",
    "subproblem",
]
