"""Building the batch ``evaluate`` callback from a per-particle cost, with per-particle failure capture.

The optimizer's contract is ``evaluate(X) -> costs``: ``X`` has shape (n_particles, n_dims), the result
shape (n_particles,), and a particle whose simulation failed gets NaN (or inf). :class:`ParticleEvaluator`
adapts a scalar cost ``cost(x) -> float`` to that contract, runs it through any ``map`` (builtin, a
``multiprocessing.Pool.map``, a ``concurrent.futures`` executor's map) and turns an exception raised for one
particle into NaN, so one bad parameter set never stops the swarm.
"""

import functools
import logging
import math
import traceback

import numpy as np

logger = logging.getLogger("pipeline.pso")


def _guarded_cost(cost, x):
    # Runs in the worker process: an exception must be caught here, since one raised through
    # Pool.map would abort the whole batch.
    try:
        return float(cost(x)), None
    except Exception as exc:  # noqa: BLE001 - any failure of one particle is that particle's failure
        return math.nan, "".join(traceback.format_exception_only(exc)).strip()


class ParticleEvaluator:
    """Batch evaluator over a per-particle cost function.

    Parameters
    ----------
    cost : callable
        ``cost(x) -> float`` for one position ``x`` of shape (n_dims,). Must be picklable (a module-level
        function or a picklable object) when ``map`` sends work to other processes.
    map : callable, optional
        A ``map``-like function that preserves order, default the builtin ``map``. For two worker
        processes: ``with multiprocessing.Pool(2) as pool: ParticleEvaluator(cost, pool.map)``.

    Notes
    -----
    The evaluator never touches the optimizer's random numbers, so the swarm's trajectory does not depend
    on how (or in how many processes) costs are computed. Exceptions are logged here with their message;
    the optimizer then logs the penalty with the particle's parameters.
    """

    def __init__(self, cost, map=map):  # noqa: A002 - mirrors the builtin it defaults to
        if not callable(cost):
            raise ValueError(f"ParticleEvaluator: cost must be callable, got {cost!r}")
        if not callable(map):
            raise ValueError(f"ParticleEvaluator: map must be callable, got {map!r}")
        self._cost = cost
        self._map = map

    def __call__(self, positions):
        rows = list(np.asarray(positions, dtype=float))
        outcomes = list(self._map(functools.partial(_guarded_cost, self._cost), rows))
        if len(outcomes) != len(rows):
            raise RuntimeError(f"map returned {len(outcomes)} results for {len(rows)} particles")
        for i, (_, error) in enumerate(outcomes):
            if error is not None:
                logger.warning("cost function raised for particle %d (its cost becomes NaN): %s", i, error)
        return np.array([value for value, _ in outcomes], dtype=float)
