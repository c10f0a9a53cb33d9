"""CMA-ES beside the particle swarm: pycma's ask-and-tell on the optimizers' shared search problems,
penalty, checkpoint envelope, progress and epoch records (:mod:`pipeline.optim`), as
:mod:`pipeline.optim.pso`.

Typical use::

    from pipeline.optim.cmaes import CMAESConfig, minimize

    result = minimize(evaluate, problem, CMAESConfig(rng_seed=1), checkpoint="build/cma/stage1.ckpt")
    result.best_params, result.best_cost

See ``docs/optimize.md`` for how it is set up and how it compares with the PSO.
"""

from pipeline.optim.cmaes.strategy import (
    CHECKPOINT_FORMAT,
    CMAESResult,
    Generation,
    load_checkpoint,
    minimize,
    run_identity,
)
from pipeline.optim.settings import CMAESConfig, budget_epochs, default_population

__all__ = [
    "CHECKPOINT_FORMAT",
    "CMAESConfig",
    "CMAESResult",
    "Generation",
    "budget_epochs",
    "default_population",
    "load_checkpoint",
    "minimize",
    "run_identity",
]
