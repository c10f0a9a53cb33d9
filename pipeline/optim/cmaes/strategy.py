"""CMA-ES (pycma, ask-and-tell) on a :class:`pipeline.optim.problem.Problem`, with checkpoints that resume bit
for bit.

The strategy searches the problem's box scaled to the unit cube (every coordinate in units of its bound
width, so one step size fits all), with pycma's bound transformation keeping every candidate inside. Its
mean starts at the problem's seed, and the seed itself is the first candidate of the first generation (as
it is the PSO's particle 0), so the result is never worse than the seed. All random numbers come from one
``numpy.random.Generator`` (PCG64) handed to pycma as its ``randn``: pycma's global-state seeding is never
used.

Checkpoints hold every generation's candidates and costs. Resuming rebuilds the strategy from the
configuration and replays the generations through ask-and-tell without evaluating anything: the replayed
candidates must equal the recorded ones bit for bit, and the generator must end in the recorded state,
or the checkpoint is refused (a different pycma or numpy). The continuation is then exactly the
uninterrupted run. An epoch is one generation; epoch 0 is the first.
"""

from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import dataclass

import numpy as np

from pipeline.optim.checkpoint import (
    CheckpointError,
    decode_envelope,
    encode_envelope,
    resume_or_start,
)
from pipeline.optim.config import fingerprint
from pipeline.optim.config import run_identity as _run_identity
from pipeline.optim.evaluate import PenalizedCosts
from pipeline.optim.history import EpochRecord, RunResult, verify_stored
from pipeline.optim.problem import Problem, run_arguments
from pipeline.optim.progress import epoch_hook
from pipeline.optim.settings import CMAESConfig
from pipeline.run.files import atomic_write_bytes

logger = logging.getLogger("pipeline.optim.cmaes")

ALGORITHM_VERSION = 1
"""Bumped whenever a change here would make an old checkpoint continue differently."""

CHECKPOINT_FORMAT = "pipeline.optim.cmaes checkpoint"
CHECKPOINT_VERSION = 1


def run_identity(problem: Problem, config: CMAESConfig) -> dict:
    """Everything that determines a run (``n_epochs`` excepted), as
    :func:`pipeline.optim.pso.config.run_identity` is for the PSO."""
    return _run_identity({"algorithm": "cmaes", "algorithm_version": ALGORITHM_VERSION}, problem, config)


@dataclass(frozen=True, eq=False)
class Generation:
    """One generation as told to the strategy: candidates in unit-cube coordinates, their costs (penalty
    in place of failures) and which were penalized."""

    unit: np.ndarray
    costs: np.ndarray
    penalized: np.ndarray

    def to_dict(self):
        return {
            "unit": self.unit.tolist(),
            "costs": self.costs.tolist(),
            "penalized": [bool(p) for p in self.penalized],
        }

    @classmethod
    def from_dict(cls, data):
        unit = np.array(data["unit"], dtype=float)
        costs = np.array(data["costs"], dtype=float)
        penalized = np.array(data["penalized"], dtype=bool)
        if unit.ndim != 2 or costs.shape != (len(unit),) or penalized.shape != costs.shape:
            raise ValueError(
                f"inconsistent generation: shapes {unit.shape}, {costs.shape}, {penalized.shape}"
            )
        return cls(unit, costs, penalized)


_RESULT_KEYS = frozenset(
    "problem config fingerprint epochs_completed best generations history mean sigma stop cma_version "
    "numpy_version".split()
)


@dataclass(frozen=True, eq=False)
class CMAESResult(RunResult):
    """The strategy after ``epochs_completed`` epochs: the result of :func:`minimize` and a checkpoint's body.

    ``history`` has one :class:`~pipeline.optim.history.EpochRecord` per generation (best so far, mean cost,
    spread
    of the candidates relative to the bound widths, penalized candidates); ``mean`` is the distribution's
    mean in problem coordinates and ``sigma`` its step size as a fraction of the bound widths; ``stop``
    lists pycma's termination criteria that ended the run early (empty if the epochs ran out first).
    """

    problem: Problem
    config: CMAESConfig
    epochs_completed: int
    generations: tuple
    history: tuple
    mean: np.ndarray
    sigma: float
    stop: dict
    cma_version: str
    numpy_version: str

    identity = staticmethod(run_identity)

    @property
    def n_evaluations(self) -> int:
        return sum(len(g.costs) for g in self.generations)

    @property
    def n_penalized(self) -> int:
        return int(sum(g.penalized.sum() for g in self.generations))

    @property
    def best_position(self) -> np.ndarray:
        return np.array(self.history[-1].best_position)

    @property
    def best_cost(self) -> float:
        return self.history[-1].best_cost

    def to_dict(self):
        return {
            **self.summary_dict({"cost": self.best_cost, "params": self.best_params}),
            "generations": [g.to_dict() for g in self.generations],
            "history": [r.to_dict() for r in self.history],
            "mean": self.mean.tolist(),
            "sigma": self.sigma,
            "stop": dict(self.stop),
            "cma_version": self.cma_version,
            "numpy_version": self.numpy_version,
        }

    @classmethod
    def from_dict(cls, data):
        result = cls(
            **cls.summary_fields(data, _RESULT_KEYS, CMAESConfig),
            generations=tuple(Generation.from_dict(g) for g in data["generations"]),
            history=tuple(EpochRecord.from_dict(r) for r in data["history"]),
            mean=np.array(data["mean"], dtype=float),
            sigma=float(data["sigma"]),
            stop=dict(data["stop"]),
            cma_version=str(data["cma_version"]),
            numpy_version=str(data["numpy_version"]),
        )
        n = result.epochs_completed + 1
        if len(result.generations) != n or len(result.history) != n:
            raise ValueError(
                f"{len(result.generations)} generations and {len(result.history)} history records for "
                f"{result.epochs_completed} completed epochs; expected {n} of each"
            )
        verify_stored(data, result, {"cost": result.best_cost, "params": result.best_params}, "history")
        return result


class _Strategy:
    """pycma's strategy on the unit cube of a problem, and the run's bookkeeping."""

    def __init__(self, problem: Problem, config: CMAESConfig, evaluate):
        self.problem, self.config = problem, config
        self.width = problem.upper - problem.lower
        self.costs = PenalizedCosts(
            evaluate, config.penalty, problem.names, "candidate", "CMAESConfig.penalty"
        )
        self.rng = np.random.default_rng(config.rng_seed)
        n = problem.n_dims
        options = {
            "popsize": config.population_for(n),
            "bounds": [[0.0] * n, [1.0] * n],
            "randn": self._randn,
            "seed": np.nan,  # pycma seeds numpy's global generator only for its own randn
            "maxiter": math.inf,  # the loop below counts the epochs
            "maxfevals": math.inf,
            "verbose": -9,
            "verb_disp": 0,
            "verb_log": 0,  # no outcmaes/ files
        }
        seed_unit = (problem.seed - problem.lower) / self.width
        # pycma is imported here, not with this module: `import cma` takes seconds (scipy.stats,
        # matplotlib), which every command that only reads a profile would pay
        import cma

        self.cma_version = cma.__version__
        self.es = cma.CMAEvolutionStrategy(seed_unit.tolist(), config.sigma, options)
        # the seed is the first candidate evaluated, as the PSO's particle 0
        self.es.inject([seed_unit], force=True)
        self.generations: list[Generation] = []
        self.history: list[EpochRecord] = []
        self.best_cost, self.best_position = math.inf, problem.seed
        self.stop: dict = {}

    def _randn(self, *shape):
        return self.rng.standard_normal(shape)

    @property
    def epoch(self) -> int:
        return len(self.generations) - 1

    def positions(self, unit: np.ndarray) -> np.ndarray:
        # the clip only guards against lower + width * u rounding one ulp past upper
        return np.clip(self.problem.lower + self.width * unit, self.problem.lower, self.problem.upper)

    def _ask(self) -> np.ndarray:
        return np.array(self.es.ask(), dtype=float)

    def _tell(self, unit: np.ndarray, costs: np.ndarray, penalized: np.ndarray) -> None:
        self.es.tell(list(unit), costs.tolist())
        self.generations.append(Generation(unit, costs, penalized))
        x = self.positions(unit)
        best = int(np.argmin(costs))
        if costs[best] < self.best_cost:  # strict: the first of equal costs stays the best
            self.best_cost, self.best_position = float(costs[best]), x[best]
        valid = costs[~penalized]
        self.history.append(
            EpochRecord(
                self.epoch,
                self.best_cost,
                float(valid.mean()) if valid.size else math.nan,
                float(np.mean(x.std(axis=0) / self.width)),
                int(penalized.sum()),
                tuple(self.best_position.tolist()),
            )
        )
        # called once per generation, live or replayed alike, in case pycma keeps state in it
        self.stop = {str(k): _plain(v) for k, v in self.es.stop().items()}

    def advance(self) -> None:
        unit = self._ask()
        costs, penalized = self.costs(self.positions(unit), self.epoch + 1)
        self._tell(unit, costs, penalized)

    def replay(self, result: CMAESResult, rng_state: dict, source: str) -> None:
        for k, generation in enumerate(result.generations):
            unit = self._ask()
            if unit.shape != generation.unit.shape or not np.array_equal(unit, generation.unit):
                raise CheckpointError(
                    f"{source}: replaying generation {k} gives other candidates than the recorded ones; the "
                    f"checkpoint was written with cma {result.cma_version} and numpy {result.numpy_version}, "
                    f"this is cma {self.cma_version} and numpy {np.__version__}"
                )
            self._tell(unit, generation.costs, generation.penalized)
        if self.rng.bit_generator.state != rng_state:
            raise CheckpointError(f"{source}: the replayed generator does not end in the recorded state")

    def snapshot(self) -> CMAESResult:
        return CMAESResult(
            problem=self.problem,
            config=self.config,
            epochs_completed=self.epoch,
            generations=tuple(self.generations),
            history=tuple(self.history),
            mean=self.positions(np.asarray(self.es.mean, dtype=float)),
            sigma=float(self.es.sigma),
            stop=dict(self.stop),
            cma_version=self.cma_version,
            numpy_version=np.__version__,
        )


def _plain(value):
    """pycma's termination values as JSON numbers or strings."""
    if isinstance(value, bool | int | float | str) or value is None:
        return value
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value)


def save_checkpoint(path, result: CMAESResult, rng_state: dict) -> None:
    body = {"result": result.to_dict(), "rng_state": rng_state}
    atomic_write_bytes(path, encode_envelope(CHECKPOINT_FORMAT, CHECKPOINT_VERSION, body))


def load_checkpoint(path) -> tuple[CMAESResult, dict]:
    """Read and verify a CMA-ES checkpoint: ``(result so far, generator state)``; raises CheckpointError."""
    path = os.fspath(path)
    source = f"checkpoint {path!r}"
    with open(path, "rb") as f:
        body = decode_envelope(f.read(), CHECKPOINT_FORMAT, CHECKPOINT_VERSION, source)
    try:
        return CMAESResult.from_dict(body["result"]), dict(body["rng_state"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{source}: checksum is valid but the content is inconsistent: {exc}") from exc


def minimize(evaluate, problem, config=None, *, checkpoint=None, resume=False, progress="auto"):
    """Minimize a cost over a box with CMA-ES; the same contract as :func:`pipeline.optim.pso.minimize`.

    ``evaluate(X) -> costs`` gets a read-only (population, n_dims) array of candidates; a non-finite cost
    becomes ``config.penalty`` and is logged. ``checkpoint`` is rewritten atomically after every
    generation; ``resume`` continues it (refused if it belongs to another problem or configuration, or if
    its replay does not reproduce it), and the result is bit-identical to an uninterrupted run.
    Returns a :class:`CMAESResult`.
    """
    config, report, path = run_arguments(
        problem, config, CMAESConfig, "pipeline.optim.cmaes.CMAESConfig", evaluate, progress, checkpoint
    )
    strategy = _Strategy(problem, config, evaluate)
    started = time.perf_counter()
    loaded = resume_or_start(path, resume, load_checkpoint, run_identity, problem, config)
    if loaded is not None:
        strategy.replay(*loaded, f"checkpoint {path!r}")
        logger.info("CMA-ES resumed from %r after epoch %d of %d", path, strategy.epoch, config.n_epochs)
    else:
        logger.info(
            "CMA-ES starting: population %d, %d parameters, %d epochs, fingerprint %s",
            config.population_for(problem.n_dims),
            problem.n_dims,
            config.n_epochs,
            fingerprint(run_identity(problem, config))[:12],
        )
    after_epoch = epoch_hook(
        strategy, path, save_checkpoint, report, config.n_epochs, started, strategy.epoch
    )

    while strategy.epoch < config.n_epochs and not strategy.stop:
        strategy.advance()
        after_epoch()
    if strategy.stop:
        logger.info("CMA-ES stopped by %s after epoch %d", ", ".join(strategy.stop), strategy.epoch)
    result = strategy.snapshot()
    logger.info("CMA-ES finished after epoch %d: best cost %r", result.epochs_completed, result.best_cost)
    return result
