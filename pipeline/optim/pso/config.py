"""Hyperparameters of the particle swarm and the run identity that checkpoints are checked against."""

from dataclasses import dataclass

from pipeline.optim.config import DEFAULT_PENALTY, SettingsDict, integer, real
from pipeline.optim.config import run_identity as _run_identity

VARIANTS = ("study", "standard")
"""``study``: the lab's published MATLAB PSO; ``standard``: textbook per-particle, per-dimension draws."""

STUDY_DECIMALS = 4
"""The study variant rounds every position to this many decimals after each update, as the lab's code does."""

ALGORITHM_VERSION = 1
"""Bumped whenever a change to the update rules would make an old checkpoint continue differently."""


@dataclass(frozen=True)
class PSOConfig(SettingsDict):
    """Hyperparameters of one PSO run. Defaults are the study's (McNeal & Hunt, eqs. 5-6).

    Parameters
    ----------
    variant : {"study", "standard"}
        ``"study"`` reproduces the lab's MATLAB PSO (one scalar r1 and r2 per epoch shared by the whole
        swarm, positions rounded to 4 decimals, velocities proportional to positions at the start).
        ``"standard"`` is the textbook PSO (r1, r2 drawn per particle and per dimension, no rounding,
        velocity zeroed where a particle hits a bound). See ``docs/pso.md``.
    n_particles : int
        Swarm size (>= 1). Particle 0 always starts at the problem's seed.
    n_epochs : int
        Number of update epochs after the initial evaluation (epoch 0); >= 0. There is no convergence
        test, as in the study. Not part of the run identity: a finished run can be extended.
    w : float
        Inertia weight, in [0, 1). Inertia >= 1 lets velocities grow without limit.
    c1, c2 : float
        Personal (cognitive) and group (social) acceleration coefficients, >= 0.
    rng_seed : int
        Seed of the optimizer's own ``numpy.random.Generator`` (PCG64); >= 0.
    penalty : float
        Cost given to a particle whose evaluation is not finite (NaN, inf) or failed. Finite and > 0; it
        should exceed any cost a working particle can have, so that a failure never looks attractive.
    """

    variant: str = "study"
    n_particles: int = 20
    n_epochs: int = 200
    w: float = 0.8
    c1: float = 0.1
    c2: float = 0.1
    rng_seed: int = 0
    penalty: float = DEFAULT_PENALTY

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"PSOConfig.variant must be one of {VARIANTS}, got {self.variant!r}")
        self.normalise(
            ("n_particles", integer(1)),
            ("n_epochs", integer(0)),
            ("w", real(minimum=0.0, below=1.0)),
            ("c1", real(minimum=0.0)),
            ("c2", real(minimum=0.0)),
            ("rng_seed", integer(0)),
            ("penalty", real(positive=True)),
        )


def run_identity(problem, config):
    """Everything that determines a PSO run's trajectory, as a JSON-serializable dict
    (:func:`pipeline.optim.config.run_identity`)."""
    return _run_identity({"algorithm_version": ALGORITHM_VERSION}, problem, config)
