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

# the logger the penalty warnings have always had (docs/pso.md), CMA-ES's candidates' too
logger = logging.getLogger("pipeline.optim.pso")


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


def _format_params(names, x):
    return ", ".join(f"{name}={value!r}" for name, value in zip(names, x.tolist(), strict=True))


class PenalizedCosts:
    """An optimizer's view of ``evaluate(X) -> costs``: checked, with non-finite costs replaced by the
    penalty and logged with the parameters (one owner of that policy for PSO and CMA-ES).

    ``member`` names a row of ``X`` in the messages ("particle", "candidate"); ``owner`` names the setting
    to raise when a finite cost reaches the penalty (e.g. "PSOConfig.penalty").
    """

    def __init__(self, evaluate, penalty, names, member="particle", owner="PSOConfig.penalty"):
        self.evaluate, self.penalty, self.names = evaluate, penalty, names
        self.member, self.owner = member, owner
        self._penalty_warned = False

    def __call__(self, x, epoch):
        """(costs with the penalty in place of non-finite ones, mask of the penalized rows) of ``x``."""
        n = len(x)
        # The callback gets a read-only copy: it cannot alter the optimizer's state, even by mistake.
        view = np.array(x, dtype=float)
        view.flags.writeable = False
        returned = self.evaluate(view)
        try:
            raw = np.array(returned, dtype=float)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"evaluate must return {n} numbers, got {returned!r}") from exc
        if raw.shape != (n,):
            raise ValueError(
                f"evaluate returned shape {raw.shape}; expected ({n},), one cost per {self.member}"
            )
        penalized = ~np.isfinite(raw)
        for i in np.flatnonzero(penalized):
            logger.warning(
                "epoch %d, %s %d: cost %r is not finite, penalized with %r; parameters: %s",
                epoch,
                self.member,
                i,
                float(raw[i]),
                self.penalty,
                _format_params(self.names, view[i]),
            )
        if penalized.all():
            logger.error("epoch %d: every %s was penalized; the cost function is failing", epoch, self.member)
        valid = raw[~penalized]
        if not self._penalty_warned and valid.size and valid.max() >= self.penalty:
            self._penalty_warned = True
            logger.warning(
                "a finite cost %r reaches the penalty %r: failed %ss can look as good as working ones; "
                "raise %s",
                float(valid.max()),
                self.penalty,
                self.member,
                self.owner,
            )
        return np.where(penalized, self.penalty, raw), penalized
