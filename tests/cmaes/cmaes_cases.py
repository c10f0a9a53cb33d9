"""Problems and costs shared by the CMA-ES tests (module-level, so a child process can import them)."""

import numpy as np

from pipeline.optim.cmaes import CMAESConfig
from pipeline.optim.problem import Problem

SHIFT = np.array([1.3, -0.7, 2.1, 0.4])
"""Where the shifted Rosenbrock function has its minimum 0 (the plain one's is at (1, ..., 1))."""


def shifted_rosenbrock(X):
    """Rosenbrock's function moved so that its minimum 0 lies at SHIFT, per row."""
    Z = np.asarray(X) - SHIFT + 1.0
    return np.sum(100.0 * (Z[:, 1:] - Z[:, :-1] ** 2) ** 2 + (1.0 - Z[:, :-1]) ** 2, axis=1)


def rosenbrock_problem():
    """A box of unequal widths around the optimum, the seed far from it."""
    return Problem(np.zeros(4), np.array([-3.0, -4.0, -1.0, -2.0]), np.array([4.0, 2.0, 5.0, 3.0]))


def wavy(X):
    """A rugged cost, for tests about determinism rather than convergence."""
    X = np.asarray(X)
    return np.sum(np.sin(3.0 * X) * X**2, axis=1) + 0.1 * np.sum(np.abs(X), axis=1)


def kill_test_run(n_epochs):
    problem = Problem.around([13.5, 134.0, -60.0, 2.2, 0.558], ["a", "b", "c", "d", "e"])
    return problem, CMAESConfig(n_epochs=n_epochs, rng_seed=11)
