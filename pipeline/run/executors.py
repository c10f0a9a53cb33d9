"""Where batches of closed-loop work run, behind one interface: in this process, on local worker
processes (pipeline.run.workers), or on a Dask cluster (pipeline.run.cluster).

Every job runs on the plant FMU. An executor is made for one FMU and offers:

- ``map(func, jobs)``: ``[func(fmu, *job) for job in jobs]``, in order, where ``fmu`` is the path of the FMU
  where the job runs (the file itself, or a Dask worker's verified copy of it); ``func`` must be a
  module-level function (it travels to other processes);
- ``slots()``: how many jobs run at once (the callers split their work into that many chunks);
- ``describe()``: where the jobs run, for the provenance record;
- ``close(abandon=False)``: stop the workers, after the work in progress or at once (``abandon``: after an
  error or an interruption, when nothing they compute is wanted any more).

Jobs do not influence each other, so a result never depends on the executor that computed it.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Protocol

from pipeline.run.workers import WorkerPool


class Executor(Protocol):
    def map(self, func: Callable, jobs: Iterable[tuple]) -> list: ...

    def slots(self) -> int: ...

    def describe(self) -> dict: ...

    def close(self, abandon: bool = False) -> None: ...


class InProcess:
    """The jobs run one after the other in this process."""

    def __init__(self, fmu_path: Path):
        self.fmu_path = str(fmu_path)

    def map(self, func, jobs) -> list:
        return [func(self.fmu_path, *job) for job in jobs]

    def slots(self) -> int:
        return 1

    def describe(self) -> dict:
        return {"kind": "in-process", "workers": 1}

    def close(self, abandon: bool = False) -> None:
        pass


class WorkerProcesses:
    """The jobs run on `workers` spawned processes of this machine (pipeline.run.workers.WorkerPool: they
    ignore Ctrl-C, this process stops them)."""

    def __init__(self, fmu_path: Path, workers: int):
        self.fmu_path = str(fmu_path)
        self._pool = WorkerPool(workers)

    def map(self, func, jobs) -> list:
        return self._pool.map(func, [(self.fmu_path, *job) for job in jobs])

    def slots(self) -> int:
        return self._pool.size

    def describe(self) -> dict:
        return {"kind": "processes", "workers": self._pool.size}

    def close(self, abandon: bool = False) -> None:
        self._pool.close(abandon)


#: what --cluster takes (docs/cluster.md)
CLUSTER_METAVAR = "local|tcp://HOST:PORT"


def add_cluster_option(parser, what: str = "the evaluations") -> None:
    """The --cluster option of every command whose work can run on Dask (docs/cluster.md); check its
    value, with --workers, by check_executor_options before any work."""
    parser.add_argument(
        "--cluster",
        metavar=CLUSTER_METAVAR,
        help=f"run {what} on Dask: a LocalCluster on this machine, or a running scheduler "
        "(tcp:// or tls://; docs/cluster.md); the results are those of a local run",
    )


def check_executor_options(workers: int | None, cluster: str | None) -> None:
    """Refuse a --workers below 1, a malformed --cluster value and --workers with a cluster that has its
    own workers (pipeline.run.cluster.check_cluster), naming the value; Dask is imported only for a
    cluster."""
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if cluster is not None:
        from pipeline.run.cluster import check_cluster

        check_cluster(cluster, workers)


def open_executor(fmu_path: Path, workers: int | None = None, cluster: str | None = None) -> Executor:
    """The executor for `workers` local processes (default: all cores; 1: this process), or for a Dask
    cluster: `cluster="local"` (a LocalCluster of `workers` processes on the loopback interface) or a
    scheduler address ("tcp://HOST:PORT", "tls://HOST:PORT")."""
    if cluster is not None:
        from pipeline.run.cluster import DaskCluster  # dask only when a cluster is asked for

        return DaskCluster(cluster, fmu_path, workers)
    n = workers or os.cpu_count() or 1
    if n < 1:
        raise ValueError(f"--workers must be >= 1, got {n}")
    return WorkerProcesses(fmu_path, n) if n > 1 else InProcess(fmu_path)


@contextmanager
def opened_executor(
    fmu_path: Path, workers: int | None = None, cluster: str | None = None
) -> Iterator[Executor]:
    """open_executor's executor for the duration of a ``with`` block: closed after it, at once (abandoning
    the work in progress) when the block fails or is interrupted."""
    executor = open_executor(fmu_path, workers, cluster)
    try:
        yield executor
    except BaseException:
        executor.close(abandon=True)
        raise
    executor.close()
