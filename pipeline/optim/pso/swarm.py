"""The particle swarm optimizer: initialization, the update rule (study eqs. 5-6), the epoch loop."""

import logging
import time

import numpy as np

from pipeline.optim.checkpoint import resume_or_start
from pipeline.optim.config import fingerprint
from pipeline.optim.evaluate import PenalizedCosts
from pipeline.optim.history import EpochRecord
from pipeline.optim.problem import run_arguments
from pipeline.optim.progress import epoch_hook
from pipeline.optim.pso.checkpoint import load_checkpoint, save_checkpoint
from pipeline.optim.pso.config import STUDY_DECIMALS, PSOConfig, run_identity
from pipeline.optim.pso.result import PSOResult

logger = logging.getLogger("pipeline.optim.pso")

STUDY_V0_FRACTION = 0.1
"""Study variant: V0 = X * 0.1 * U(-1, 1), elementwise (the lab's MATLAB code)."""

STANDARD_V0_FRACTION = 0.1
"""Standard variant: V0 = 0.1 * (upper - lower) * U(-1, 1): small against the box, whatever the sign."""

STOP_CRITERIA = ("converged",)
"""What ``minimize(stop_when=...)`` stops a run at before ``n_epochs`` (None: never; the study's protocol)."""

CONVERGENCE_PATIENCE = 40
CONVERGENCE_RTOL = 1e-6
"""A run has converged once its best cost improved by at most CONVERGENCE_RTOL (relative) over the last
CONVERGENCE_PATIENCE epochs. Chosen on six paper-scale runs (twelve stages, docs/pso.md): they would have
stopped after 54-153 of 200 epochs, and no final best cost is better than the one at the stop by more than
1.1e-8 (relative); with 25 epochs of patience one stage would have stopped 1.1 % short."""


def convergence_epoch(history, patience=CONVERGENCE_PATIENCE, rtol=CONVERGENCE_RTOL):
    """The first epoch at which the run had converged (see CONVERGENCE_PATIENCE), or None."""
    best = [record.best_cost for record in history]
    for e in range(patience, len(best)):
        if best[e - patience] - best[e] <= rtol * abs(best[e]):
            return history[e].epoch
    return None


class _Swarm:
    """Mutable swarm state and the operations on it. The generator is the only source of randomness."""

    def __init__(self, problem, config, evaluate):
        self.problem = problem
        self.config = config
        self.evaluate = evaluate
        self._width = problem.upper - problem.lower
        self._costs = PenalizedCosts(evaluate, config.penalty, problem.names)

    # -- initialization -------------------------------------------------------------------------------

    def start(self):
        """Draw the initial swarm and evaluate it (epoch 0)."""
        p, c = self.problem, self.config
        shape = (c.n_particles, p.n_dims)
        self.rng = np.random.default_rng(c.rng_seed)
        # The clip only guards against lower + width * u rounding one ulp past upper.
        x = np.clip(p.lower + self._width * self.rng.random(shape), p.lower, p.upper)
        unit = 2.0 * self.rng.random(shape) - 1.0
        if c.variant == "study":
            # As in the lab's code, V0 is computed before particle 0 is replaced by the seed.
            v = x * STUDY_V0_FRACTION * unit
        else:
            v = STANDARD_V0_FRACTION * self._width * unit
        x[0] = p.seed
        self.epoch = 0
        self.positions, self.velocities = x, v
        self.costs, penalized = self._evaluate(x)
        self.pbest_positions, self.pbest_costs = x.copy(), self.costs.copy()
        self.n_evaluations = c.n_particles
        self.n_penalized = int(penalized.sum())
        self.history = [self._record(penalized)]

    def restore(self, result, rng_state):
        """Continue from a checkpointed :class:`PSOResult` and the generator state saved with it."""
        self.rng = np.random.Generator(np.random.PCG64())
        self.rng.bit_generator.state = rng_state
        self.epoch = result.epochs_completed
        self.positions = np.array(result.positions)
        self.velocities = np.array(result.velocities)
        self.costs = np.array(result.costs)
        self.pbest_positions = np.array(result.pbest_positions)
        self.pbest_costs = np.array(result.pbest_costs)
        self.n_evaluations = result.n_evaluations
        self.n_penalized = result.n_penalized
        self.history = list(result.history)

    # -- one epoch ------------------------------------------------------------------------------------

    def advance(self):
        """One epoch: move every particle (eqs. 5-6), evaluate, update personal and global bests."""
        p, c = self.problem, self.config
        x, v = self.positions, self.velocities
        gbest = self.pbest_positions[np.argmin(self.pbest_costs)]
        if c.variant == "study":
            # One scalar r1 and one r2 per epoch, shared by all particles and dimensions.
            r1, r2 = self.rng.random(), self.rng.random()
        else:
            r1, r2 = self.rng.random(x.shape), self.rng.random(x.shape)
        v = c.w * v + c.c1 * r1 * (self.pbest_positions - x) + c.c2 * r2 * (gbest - x)
        x = x + v
        if c.variant == "study":
            x = np.round(x, STUDY_DECIMALS)
        outside = (x < p.lower) | (x > p.upper)
        x = np.clip(x, p.lower, p.upper)
        if c.variant == "standard":
            # Absorbing walls: a particle that hit a bound stops there in that dimension instead of
            # pressing against it for several epochs.
            v = np.where(outside, 0.0, v)
        self.epoch += 1
        self.positions, self.velocities = x, v
        self.costs, penalized = self._evaluate(x)
        # "<=" as in the lab's code: on a plateau the personal best follows the particle.
        improved = self.costs <= self.pbest_costs
        self.pbest_positions[improved] = x[improved]
        self.pbest_costs[improved] = self.costs[improved]
        self.n_evaluations += c.n_particles
        self.n_penalized += int(penalized.sum())
        self.history.append(self._record(penalized))

    def _evaluate(self, x):
        """Costs of the positions ``x``, with non-finite costs replaced by the penalty (and logged)."""
        return self._costs(x, self.epoch)

    def _record(self, penalized):
        best = int(np.argmin(self.pbest_costs))
        valid = self.costs[~penalized]
        mean = float(valid.mean()) if valid.size else float("nan")
        spread = float(np.mean(self.positions.std(axis=0) / self._width))
        return EpochRecord(
            self.epoch,
            float(self.pbest_costs[best]),
            mean,
            spread,
            int(penalized.sum()),
            tuple(self.pbest_positions[best].tolist()),
        )

    def snapshot(self):
        return PSOResult(
            problem=self.problem,
            config=self.config,
            epochs_completed=self.epoch,
            positions=self.positions,
            velocities=self.velocities,
            costs=self.costs,
            pbest_positions=self.pbest_positions,
            pbest_costs=self.pbest_costs,
            history=self.history,
            n_evaluations=self.n_evaluations,
            n_penalized=self.n_penalized,
            numpy_version=np.__version__,
        )


def _warn_other_numpy(path, result):
    if result.numpy_version != np.__version__:
        logger.warning(
            "checkpoint %r was written with numpy %s, this is numpy %s: the continuation is only "
            "guaranteed bit-identical with the same numpy",
            path,
            result.numpy_version,
            np.__version__,
        )


def minimize(
    evaluate, problem, config=None, *, checkpoint=None, resume=False, progress="auto", stop_when=None
):
    """Minimize a cost over a box with the particle swarm of McNeal & Hunt (eqs. 5-6).

    Parameters
    ----------
    evaluate : callable
        ``evaluate(X) -> costs`` with ``X`` a read-only array of shape (n_particles, n_dims) and
        ``costs`` of shape (n_particles,). Return NaN (or inf) for a particle whose evaluation failed:
        it gets ``config.penalty``, is logged with its parameters, and the swarm carries on. An exception
        raised by ``evaluate`` itself is not a particle's failure: it propagates, and the run can be
        resumed from the last checkpoint. :class:`~pipeline.optim.pso.ParticleEvaluator` builds ``evaluate``
        from a per-particle cost and a ``map`` (e.g. a process pool), catching per-particle exceptions.
    problem : Problem
        Seed, bounds and parameter names.
    config : PSOConfig, optional
        Hyperparameters; default ``PSOConfig()``, the study's values.
    checkpoint : path-like, optional
        File rewritten atomically after every epoch (epoch 0 included). A run that is killed loses at most
        the epoch in progress. Without ``resume`` the file must not exist yet: an earlier run is never
        overwritten by accident.
    resume : bool
        Continue the run saved in ``checkpoint``. The checkpoint must verify and match ``problem`` and
        ``config`` (except ``n_epochs``, which may be raised to extend a finished run); the final result
        is bit-identical to an uninterrupted run.
    progress : "auto", None, False or callable
        ``"auto"``: a bar on stderr when stderr is a terminal, a line every few seconds otherwise
        (:mod:`pipeline.run.progress`); None/False: silent; a callable gets a
        :class:`~pipeline.optim.pso.ProgressUpdate` after every epoch.
    stop_when : None or "converged"
        None (the study's protocol): run all ``config.n_epochs`` epochs. ``"converged"``: stop at the
        first epoch at which the run has converged (:func:`convergence_epoch`); the result is the run's
        state at that epoch, bit-identical to the same epoch of a full run, and resumable like any.

    Returns
    -------
    PSOResult

    Raises
    ------
    FileExistsError, FileNotFoundError
        Checkpoint present without ``resume``, or absent with it.
    CheckpointError, CheckpointMismatchError
        The checkpoint is corrupted or truncated, or belongs to a different run.
    """

    def check_stop_when():
        if stop_when is not None and stop_when not in STOP_CRITERIA:
            raise ValueError(f"stop_when must be None or one of {STOP_CRITERIA}, got {stop_when!r}")

    config, report, path = run_arguments(
        problem,
        config,
        PSOConfig,
        "pipeline.optim.pso.PSOConfig",
        evaluate,
        progress,
        checkpoint,
        check_stop_when,
    )
    swarm = _Swarm(problem, config, evaluate)
    started = time.perf_counter()

    loaded = resume_or_start(path, resume, load_checkpoint, run_identity, problem, config)
    if loaded is not None:
        _warn_other_numpy(path, loaded[0])
        swarm.restore(*loaded)
        logger.info("PSO resumed from %r after epoch %d of %d", path, swarm.epoch, config.n_epochs)
    else:
        logger.info(
            "PSO (%s) starting: %d particles, %d parameters, %d epochs, fingerprint %s",
            config.variant,
            config.n_particles,
            problem.n_dims,
            config.n_epochs,
            fingerprint(run_identity(problem, config))[:12],
        )
        swarm.start()
    # a fresh run's epoch 0 is timed too
    timed_from = swarm.epoch - (0 if resume else 1)
    after_epoch = epoch_hook(swarm, path, save_checkpoint, report, config.n_epochs, started, timed_from)

    if not resume:
        after_epoch()

    def converged():
        return stop_when == "converged" and convergence_epoch(swarm.history) is not None

    while swarm.epoch < config.n_epochs and not converged():
        swarm.advance()
        after_epoch()
    result = swarm.snapshot()
    if swarm.epoch < config.n_epochs:
        logger.info(
            "PSO converged at epoch %d of %d: best cost %r", swarm.epoch, config.n_epochs, result.best_cost
        )
    else:
        logger.info("PSO finished after epoch %d: best cost %r", result.epochs_completed, result.best_cost)
    return result
