"""The optimizers' settings: each optimizer's hyperparameters with their defaults and checks, and the checks
of the search's band and log range. Plain data: a module that reads settings (a profile) imports this and
not the optimizers' code, so a simulation that reads a profile does not depend on the PSO or on CMA-ES."""

import math
from dataclasses import dataclass

from pipeline.optim.config import DEFAULT_PENALTY, SettingsDict, integer, optional, real, require_real

DEFAULT_EPOCHS = 200
"""Epochs after the first, by default, of either optimizer: the study's (McNeal & Hunt, 200 per stage)."""

DEFAULT_BAND = 0.2
"""Default half-width of the bounds around each seed value, as a fraction of that value (+/- 20 %)."""


def check_band(band):
    """``band`` as a float if it is a fraction in (0, 1): a band of 1 or more would let a bound cross zero
    and flip the parameter's sign. A ValueError saying so otherwise (the one statement of the range, for
    :func:`band_bounds` and for the settings files that give a band)."""
    if isinstance(band, bool) or not isinstance(band, int | float) or not 0.0 < band < 1.0:
        raise ValueError(f"band must be a fraction in (0, 1) so signs are kept, got {band!r}")
    return float(band)


def check_log_range(log_range):
    """``(lower, upper)`` as floats if they are finite factors with 0 < lower < 1 < upper (the range must
    contain the seed); otherwise a ValueError saying what was expected (for :func:`subproblem` and the
    settings files, which name the value)."""
    try:
        lo, hi = (float(v) for v in log_range)
    except (TypeError, ValueError) as exc:
        raise ValueError("expected (lower factor, upper factor)") from exc
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < 1.0 < hi):
        raise ValueError("expected factors 0 < lower < 1 < upper")
    return lo, hi


VARIANTS = ("study", "standard")
"""``study``: the lab's published MATLAB PSO; ``standard``: textbook per-particle, per-dimension draws."""

STUDY_DECIMALS = 4
"""The study variant rounds every position to this many decimals after each update, as the lab's code does."""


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
    n_epochs: int = DEFAULT_EPOCHS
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


def default_population(n_dims: int) -> int:
    """pycma's default population size, int(4 + 3 ln n): 7 for the 3 tonic currents, 11 for 14 synapses."""
    return int(4 + 3 * math.log(n_dims))


def budget_epochs(evaluations: int, population: int) -> int:
    """The epochs after the first generation that stay within ``evaluations`` (the PSO's
    particles x (epochs + 1)): the largest E with population x (E + 1) <= evaluations."""
    epochs = evaluations // population - 1
    if epochs < 0:
        raise ValueError(f"a budget of {evaluations} evaluations is less than one generation of {population}")
    return epochs


def _fraction(owner, name, value):
    value = require_real(owner, name, value, positive=True)
    if value > 1.0:
        raise ValueError(f"{owner}.{name} must be a fraction of the bound width in (0, 1], got {value!r}")
    return value


@dataclass(frozen=True)
class CMAESConfig(SettingsDict):
    """Settings of one CMA-ES run.

    Parameters
    ----------
    population : int or None
        Candidates per generation (lambda, >= 2); None: pycma's default, :func:`default_population`.
    n_epochs : int
        Generations after the first (>= 0); the run evaluates population x (n_epochs + 1) candidates
        unless pycma's own termination criteria (tolfun, tolx, ...) stop it earlier. Not part of the run
        identity: a finished run can be extended.
    sigma : float
        Initial step size as a fraction of every parameter's bound width, in (0, 1]; pycma advises about a
        quarter of the domain.
    rng_seed : int
        Seed of the strategy's ``numpy.random.Generator`` (PCG64); >= 0.
    penalty : float
        Cost of a candidate whose evaluation is not finite (as :attr:`pipeline.optim.pso.PSOConfig.penalty`).
    """

    population: int | None = None
    n_epochs: int = DEFAULT_EPOCHS
    sigma: float = 0.25
    rng_seed: int = 0
    penalty: float = DEFAULT_PENALTY

    def __post_init__(self):
        self.normalise(
            ("population", optional(integer(2))),
            ("n_epochs", integer(0)),
            ("sigma", _fraction),
            ("rng_seed", integer(0)),
            ("penalty", real(positive=True)),
        )

    def population_for(self, n_dims: int) -> int:
        return self.population if self.population is not None else default_population(n_dims)
