"""What every optimizer records per epoch (:class:`EpochRecord`), its history CSV, and the checks of a
stored result's summary against its content."""

import csv
import io
import math
from dataclasses import dataclass

import numpy as np

from pipeline.optim.config import fingerprint
from pipeline.optim.problem import Problem, require_exact_keys
from pipeline.run.files import atomic_write_text

HISTORY_COLUMNS = ("epoch", "best_cost", "mean_cost", "spread", "n_penalized")
"""The scalar columns of the history CSV; the best position follows as one ``best:<name>`` column each."""


def _float_or_none(x):
    # JSON has no NaN; a mean over zero valid particles is written as null.
    return None if math.isnan(x) else float(x)


def _none_to_nan(x):
    return math.nan if x is None else float(x)


@dataclass(frozen=True)
class EpochRecord:
    """Summary of one epoch (epoch 0 is the evaluation of the initial swarm, or CMA-ES's first generation).

    Attributes
    ----------
    epoch : int
    best_cost : float
        Global best cost so far (never increases).
    mean_cost : float
        Mean cost of this epoch's particles that were not penalized; NaN if all were.
    spread : float
        Swarm spread: the mean over dimensions of the (population) standard deviation of the particles'
        positions divided by that dimension's bound width. 0 when the swarm has collapsed to a point;
        about 0.29 for a uniform swarm; at most 0.5.
    n_penalized : int
        Particles of this epoch whose cost was not finite and got the penalty.
    best_position : tuple of float
        Global best position after this epoch.
    """

    epoch: int
    best_cost: float
    mean_cost: float
    spread: float
    n_penalized: int
    best_position: tuple

    def to_dict(self):
        return {
            "epoch": self.epoch,
            "best_cost": self.best_cost,
            "mean_cost": _float_or_none(self.mean_cost),
            "spread": self.spread,
            "n_penalized": self.n_penalized,
            "best_position": list(self.best_position),
        }

    @classmethod
    def from_dict(cls, data):
        return cls(
            int(data["epoch"]),
            float(data["best_cost"]),
            _none_to_nan(data["mean_cost"]),
            float(data["spread"]),
            int(data["n_penalized"]),
            tuple(float(v) for v in data["best_position"]),
        )


def history_column(history, column):
    """One column of a run's epoch records as an array (``best_position``: one row per epoch)."""
    if column == "best_position":
        return np.array([r.best_position for r in history])
    if column not in HISTORY_COLUMNS:
        raise ValueError(f"unknown history column {column!r}; expected one of {HISTORY_COLUMNS}")
    return np.array([getattr(r, column) for r in history])


def write_history_csv(path, names, history):
    """Write a history of :class:`EpochRecord`: columns ``epoch, best_cost, mean_cost, spread,
    n_penalized, best:<name>...``.

    Floats are written with ``repr`` (exact round trip); a NaN mean cost is written ``nan``.
    """
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(list(HISTORY_COLUMNS) + [f"best:{name}" for name in names])
    for r in history:
        scalars = [r.epoch, repr(r.best_cost), repr(r.mean_cost), repr(r.spread), r.n_penalized]
        writer.writerow(scalars + [repr(v) for v in r.best_position])
    atomic_write_text(path, buffer.getvalue())


def verify_stored(data, result, best, of):
    """A result read back (``result``, from the dict ``data``) must carry the fingerprint and ``best``
    entry it was stored with; ``of`` names what the best entry is checked against."""
    if data["fingerprint"] != result.fingerprint:
        raise ValueError("stored fingerprint does not match the stored problem and configuration")
    if data["best"] != best:
        raise ValueError(f"stored best entry {data['best']!r} does not match the {of} ({best!r})")


class RunResult:
    """What a PSO and a CMA-ES result share, on their fields ``problem``, ``config``, ``epochs_completed``
    and ``history``, their ``best_position`` and ``best_cost``, and the class's ``identity`` (the
    optimizer's ``run_identity``)."""

    identity = None

    @property
    def best_params(self):
        """The best position as ``{name: value}``."""
        return dict(zip(self.problem.names, self.best_position.tolist(), strict=True))

    @property
    def fingerprint(self):
        """SHA-256 of the run identity (problem and hyperparameters, ``n_epochs`` excluded)."""
        return fingerprint(type(self).identity(self.problem, self.config))

    def history_array(self, column):
        """One history column as an array, e.g. ``history_array("best_cost")``."""
        return history_column(self.history, column)

    def write_history_csv(self, path):
        """Write the history (:func:`write_history_csv`)."""
        write_history_csv(path, self.problem.names, self.history)

    @classmethod
    def summary_fields(cls, data, keys, config_type):
        """The fields every result has, from its dict form ``data`` (which must have exactly ``keys``):
        ``problem``, ``config`` (a ``config_type``) and ``epochs_completed``."""
        require_exact_keys(data, keys, f"{cls.__name__}.from_dict")
        return {
            "problem": Problem.from_dict(data["problem"]),
            "config": config_type.from_dict(data["config"]),
            "epochs_completed": int(data["epochs_completed"]),
        }

    def summary_dict(self, best):
        """The first entries of the result's dict form, ``best`` its best entry."""
        return {
            "problem": self.problem.to_dict(),
            "config": self.config.to_dict(),
            "fingerprint": self.fingerprint,
            "epochs_completed": self.epochs_completed,
            "best": best,
        }
