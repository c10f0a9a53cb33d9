"""The state of a swarm after an epoch, which is both the run's result and its checkpoint content."""

import json
import os
from dataclasses import dataclass

import numpy as np

from pipeline.optim.history import EpochRecord, RunResult, verify_stored
from pipeline.optim.problem import Problem
from pipeline.optim.pso.config import PSOConfig, run_identity
from pipeline.run.files import atomic_write_text

_RESULT_KEYS = frozenset(
    "problem config fingerprint epochs_completed best positions velocities costs pbest_positions pbest_costs "
    "history n_evaluations n_penalized numpy_version".split()
)
"""The keys of :meth:`PSOResult.to_dict`."""


def _frozen(array, shape, name):
    array = np.array(array, dtype=float)
    if array.shape != shape:
        raise ValueError(f"PSOResult.{name} has shape {array.shape}; expected {shape}")
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class PSOResult(RunResult):
    """A swarm after ``epochs_completed`` epochs: the result of :func:`minimize` and a checkpoint's body.

    Attributes
    ----------
    problem : Problem
    config : PSOConfig
    epochs_completed : int
        Last completed epoch (0: only the initial swarm has been evaluated).
    positions, velocities : ndarray, shape (n_particles, n_dims)
        The final swarm (positions evaluated in the last epoch, and the velocities that produced them).
    costs : ndarray, shape (n_particles,)
        Costs of ``positions``, penalty included.
    pbest_positions : ndarray, shape (n_particles, n_dims)
    pbest_costs : ndarray, shape (n_particles,)
        Each particle's best position and cost so far.
    history : tuple of EpochRecord
        One record per epoch, 0 .. epochs_completed.
    n_evaluations : int
        Particle evaluations requested from the cost callback.
    n_penalized : int
        Evaluations whose cost was not finite and got ``config.penalty``.
    numpy_version : str
        numpy version that produced the swarm (bit-exact reproduction needs the same one).
    """

    problem: Problem
    config: PSOConfig
    epochs_completed: int
    positions: np.ndarray
    velocities: np.ndarray
    costs: np.ndarray
    pbest_positions: np.ndarray
    pbest_costs: np.ndarray
    history: tuple
    n_evaluations: int
    n_penalized: int
    numpy_version: str

    identity = staticmethod(run_identity)

    def __post_init__(self):
        swarm = (self.config.n_particles, self.problem.n_dims)
        set_ = object.__setattr__
        for name in ("positions", "velocities", "pbest_positions"):
            set_(self, name, _frozen(getattr(self, name), swarm, name))
        for name in ("costs", "pbest_costs"):
            set_(self, name, _frozen(getattr(self, name), swarm[:1], name))
        set_(self, "history", tuple(self.history))
        if len(self.history) != self.epochs_completed + 1:
            raise ValueError(
                f"PSOResult.history has {len(self.history)} records; expected epochs_completed + 1 = "
                f"{self.epochs_completed + 1}"
            )

    @property
    def best_index(self):
        """Index of the particle whose personal best is the global best (first one on ties)."""
        return int(np.argmin(self.pbest_costs))

    @property
    def best_position(self):
        """Global best position, shape (n_dims,)."""
        return self.pbest_positions[self.best_index]

    @property
    def best_cost(self):
        """Global best cost."""
        return float(self.pbest_costs[self.best_index])

    def to_dict(self):
        """JSON-serializable form (strict JSON: no NaN). Floats round-trip exactly."""
        best = {"index": self.best_index, "cost": self.best_cost, "params": self.best_params}
        return {
            **self.summary_dict(best),
            "positions": self.positions.tolist(),
            "velocities": self.velocities.tolist(),
            "costs": self.costs.tolist(),
            "pbest_positions": self.pbest_positions.tolist(),
            "pbest_costs": self.pbest_costs.tolist(),
            "history": [r.to_dict() for r in self.history],
            "n_evaluations": self.n_evaluations,
            "n_penalized": self.n_penalized,
            "numpy_version": self.numpy_version,
        }

    @classmethod
    def from_dict(cls, data):
        """Inverse of :meth:`to_dict`. The stored fingerprint and best entry must match the content."""
        result = cls(
            **cls.summary_fields(data, _RESULT_KEYS, PSOConfig),
            positions=data["positions"],
            velocities=data["velocities"],
            costs=data["costs"],
            pbest_positions=data["pbest_positions"],
            pbest_costs=data["pbest_costs"],
            history=[EpochRecord.from_dict(r) for r in data["history"]],
            n_evaluations=int(data["n_evaluations"]),
            n_penalized=int(data["n_penalized"]),
            numpy_version=str(data["numpy_version"]),
        )
        best = {"index": result.best_index, "cost": result.best_cost, "params": result.best_params}
        verify_stored(data, result, best, "swarm")
        return result

    def write_json(self, path):
        """Write :meth:`to_dict` as indented JSON (atomically)."""
        atomic_write_text(path, json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n")

    @classmethod
    def read_json(cls, path):
        """Read a file written by :meth:`write_json`."""
        with open(os.fspath(path), encoding="utf-8") as f:
            return cls.from_dict(json.load(f))
