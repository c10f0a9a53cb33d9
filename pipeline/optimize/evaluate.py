"""Evaluate swarms of free-parameter vectors on worker processes, each owning its FMU instances.

A swarm is split into contiguous chunks, one per worker (a local process, or a Dask worker process:
pipeline/optimize/cluster.py); a worker runs its chunk in lockstep (one FMU instance per particle, one
batched SNS) and keeps its closed loops between epochs. Runs do not influence each other (tested bit for
bit), so the costs, and the PSO history, do not depend on the number of workers or where they run. A
particle whose parameters the network refuses, or whose simulation fails, gets cost NaN, which the PSO
turns into a penalty and logs with the parameters.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from pipeline.cosim.compiled import CompiledClosedLoop
from pipeline.cosim.experiment import Experiment
from pipeline.cosim.master import ClosedLoop
from pipeline.sns.model import SpecError
from pipeline.workers import WorkerPool

log = logging.getLogger("pipeline.optimize")
_LOOPS: dict[tuple, ClosedLoop] = {}


LOOP_CLASSES = {"fmu": ClosedLoop, "compiled": CompiledClosedLoop}


def _loop(fmu_path: str, experiment: Experiment, n: int, backend: str = "fmu") -> ClosedLoop:
    key = (fmu_path, repr(experiment), n, backend)
    if key not in _LOOPS:
        _LOOPS[key] = LOOP_CLASSES[backend](fmu_path, experiment, n)
    return _LOOPS[key]


def evaluate_chunk(
    fmu_path: str, experiment: Experiment, X: np.ndarray, backend: str = "fmu"
) -> tuple[np.ndarray, list[dict]]:
    """Costs (n,) and score dicts of free-parameter vectors X (n, n_free), run in lockstep."""
    n = len(X)
    costs = np.full(n, np.nan)
    scores: list[dict] = [{} for _ in range(n)]
    if n == 0:
        return costs, scores
    probe = _loop(fmu_path, experiment, 1)
    valid = []
    for i, x in enumerate(X):
        try:
            probe.check_parameters(x)
            valid.append(i)
        except SpecError as exc:
            scores[i] = {"error": str(exc)}
    if valid:
        loop = _loop(fmu_path, experiment, len(valid), backend)
        trajectories = loop.run(X[valid])
        for j, (i, score) in enumerate(zip(valid, loop.score(trajectories), strict=True)):
            failure = trajectories.failures[j]
            scores[i] = score.to_dict() | ({"error": failure.message} if failure else {})
            costs[i] = score.cost
    return costs, scores


class SwarmEvaluator:
    """`evaluate(X) -> costs` for the PSO, on `workers` processes (1: in this process), or on a Dask
    cluster: `cluster="local"` (a LocalCluster of `workers` processes on the loopback interface) or a
    scheduler address ("tcp://HOST:PORT", "tls://HOST:PORT"; pipeline.optimize.cluster)."""

    def __init__(
        self,
        fmu_path: Path,
        experiment: Experiment,
        workers: int | None = None,
        backend: str = "fmu",
        cluster: str | None = None,
    ):
        if backend not in LOOP_CLASSES:
            raise ValueError(f"unknown backend {backend!r}; expected one of {list(LOOP_CLASSES)}")
        self.backend = backend
        self.fmu_path = str(fmu_path)
        self.experiment = experiment
        self._pool = None
        self._cluster = None
        if cluster is not None:
            from .cluster import DaskCluster

            self._cluster = DaskCluster(cluster, fmu_path, workers)
            self.workers = None
        else:
            self.workers = workers or os.cpu_count() or 1
            if self.workers < 1:
                raise ValueError(f"workers must be >= 1, got {self.workers}")
            if self.workers > 1:
                self._pool = WorkerPool(self.workers)  # they ignore Ctrl-C: this process stops them
        self.evaluations = 0
        self.last_scores: list[dict] = []

    def __call__(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        n_chunks = self._cluster.slots() if self._cluster else self.workers
        batches = [X[c] for c in np.array_split(np.arange(len(X)), n_chunks) if len(c)]
        if self._cluster:
            results = self._cluster.map(self.experiment, batches, self.backend)
        else:
            jobs = [(self.fmu_path, self.experiment, b, self.backend) for b in batches]
            results = (
                self._pool.map(evaluate_chunk, jobs) if self._pool else [evaluate_chunk(*j) for j in jobs]
            )
        costs = np.concatenate([r[0] for r in results])
        self.last_scores = [s for r in results for s in r[1]]
        for i, s in enumerate(self.last_scores):
            if "error" in s:
                log.warning("particle %d failed: %s", i, s["error"])
        self.evaluations += len(X)
        return costs

    def describe(self) -> dict:
        """Where the evaluations run, for the provenance record."""
        if self._cluster:
            return self._cluster.describe()
        return {"kind": "processes" if self._pool else "in-process", "workers": self.workers}

    def close(self, abandon: bool = False) -> None:
        """Stop the workers: after the work in progress (default), or at once (`abandon`: after an error
        or an interruption, when nothing they compute is wanted any more)."""
        if self._pool is not None:
            self._pool.close(abandon)
            self._pool = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __enter__(self) -> SwarmEvaluator:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(abandon=exc_type is not None)
