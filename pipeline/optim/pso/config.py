"""The particle swarm's run identity, that checkpoints are checked against (its settings:
pipeline.optim.settings)."""

from pipeline.optim.config import run_identity as _run_identity
from pipeline.optim.settings import STUDY_DECIMALS, VARIANTS, PSOConfig

__all__ = ["ALGORITHM_VERSION", "STUDY_DECIMALS", "VARIANTS", "PSOConfig", "run_identity"]

ALGORITHM_VERSION = 1
"""Bumped whenever a change to the update rules would make an old checkpoint continue differently."""


def run_identity(problem, config):
    """Everything that determines a PSO run's trajectory, as a JSON-serializable dict
    (:func:`pipeline.optim.config.run_identity`)."""
    return _run_identity({"algorithm_version": ALGORITHM_VERSION}, problem, config)
