"""What an optimizer run (PSO or CMA-ES) searches: named parameters, a seed position and box bounds; the
two-stage helper; and the checks of the arguments every optimizer's ``minimize`` takes."""

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from pipeline.optim.progress import resolve_progress
from pipeline.optim.settings import DEFAULT_BAND, check_band, check_log_range


def _vector(owner, name, values, n=None):
    """A read-only 1-D float64 copy of ``values``, or a clear error."""
    try:
        array = np.array(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{owner}.{name} must be a 1-D array of numbers, got {values!r}") from exc
    if array.ndim != 1:
        raise ValueError(f"{owner}.{name} must be 1-D, got shape {array.shape}")
    if n is not None and array.shape != (n,):
        raise ValueError(f"{owner}.{name} has shape {array.shape}; expected ({n},), one value per parameter")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"{owner}.{name}[{i}] = {float(array[i])!r} is not finite; expected a finite number")
    array.flags.writeable = False
    return array


def _names(owner, names, n):
    if names is None:
        return tuple(f"x{i}" for i in range(n))
    if isinstance(names, str):
        raise ValueError(f"{owner}.names must be a sequence of strings, got the single string {names!r}")
    names = tuple(names)
    if len(names) != n:
        raise ValueError(f"{owner}.names has {len(names)} entries; expected {n}, one per parameter")
    for i, name in enumerate(names):
        if not isinstance(name, str) or not name:
            raise ValueError(f"{owner}.names[{i}] = {name!r}; expected a non-empty string")
    seen = set()
    for name in names:
        if name in seen:
            raise ValueError(f"{owner}.names contains {name!r} twice; parameter names must be unique")
        seen.add(name)
    return names


def _label(names, i):
    return f"[{i}] ({names[i]!r})"


def band_bounds(seed, band=DEFAULT_BAND, names=None):
    """Bounds of +/- ``band`` (a fraction) around each seed value, with signs kept.

    A seed of -60 with ``band=0.2`` gets [-72, -48]; a seed of 134 gets [107.2, 160.8].

    Parameters
    ----------
    seed : array_like, shape (n,)
        Seed values; none may be zero (a relative band around zero is empty).
    band : float
        Half-width as a fraction of ``|seed|``, in (0, 1) so that the bounds keep the seed's sign.
    names : sequence of str, optional
        Parameter names, used only in error messages.

    Returns
    -------
    lower, upper : ndarray, shape (n,)
    """
    seed = _vector("band_bounds", "seed", seed)
    names = _names("band_bounds", names, seed.size)
    try:
        band = check_band(band)
    except ValueError as exc:
        raise ValueError(f"band_bounds: {exc}") from None
    zero = np.flatnonzero(seed == 0.0)
    if zero.size:
        i = int(zero[0])
        raise ValueError(
            f"band_bounds: seed{_label(names, i)} is 0, and a +/-{band:.0%} band around 0 is empty; "
            "give explicit bounds for this parameter"
        )
    a, b = seed * (1.0 - band), seed * (1.0 + band)
    return np.minimum(a, b), np.maximum(a, b)


@dataclass(frozen=True, eq=False)
class Problem:
    """The search space of one optimizer run.

    Parameters
    ----------
    seed : array_like, shape (n,)
        The seed solution (the FSA design); it becomes particle 0 (the first CMA-ES candidate). Must lie
        inside the bounds.
    lower, upper : array_like, shape (n,)
        Finite box bounds with ``lower < upper`` elementwise. Use :meth:`around` for the default band.
    names : sequence of str, optional
        Unique parameter names such as ``"Kp.I_tonic"``; default ``x0, x1, ...``.
    fixed : mapping of str to float, optional
        Values of parameters held constant during this run (set by :func:`subproblem`). The optimizer
        does not use them; they are part of the run identity so that a checkpoint is not resumed
        against different fixed values.
    context : mapping, optional
        Any other JSON-serializable facts the cost depends on (cost-function version, FMU hash,
        simulation settings). Also part of the run identity.
    """

    seed: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    names: tuple = None
    fixed: Mapping = field(default=None)
    context: Mapping = field(default=None)

    def __post_init__(self):
        owner = "Problem"
        set_ = object.__setattr__
        seed = _vector(owner, "seed", self.seed)
        if seed.size == 0:
            raise ValueError(f"{owner}.seed is empty; expected at least one parameter")
        n = seed.size
        lower = _vector(owner, "lower", self.lower, n)
        upper = _vector(owner, "upper", self.upper, n)
        names = _names(owner, self.names, n)
        for i in range(n):
            if not lower[i] < upper[i]:
                raise ValueError(
                    f"{owner}: bounds of parameter {_label(names, i)} are lower = {float(lower[i])!r}, "
                    f"upper = {float(upper[i])!r}; expected lower < upper (a fixed parameter does not "
                    "belong in the problem: see subproblem())"
                )
            if not math.isfinite(float(upper[i]) - float(lower[i])):  # Python floats: no warning
                raise ValueError(
                    f"{owner}: bound width of parameter {_label(names, i)} overflows "
                    f"({float(lower[i])!r} .. {float(upper[i])!r}); expected a finite width"
                )
            if not lower[i] <= seed[i] <= upper[i]:
                raise ValueError(
                    f"{owner}: seed{_label(names, i)} = {float(seed[i])!r} lies outside its bounds "
                    f"[{float(lower[i])!r}, {float(upper[i])!r}]; the seed must be inside the bounds"
                )
        fixed = {} if self.fixed is None else dict(self.fixed)
        for key, value in fixed.items():
            if not isinstance(key, str) or not key:
                raise ValueError(f"{owner}.fixed key {key!r}: expected a non-empty parameter name")
            if key in names:
                raise ValueError(f"{owner}.fixed[{key!r}]: a parameter cannot be both free and fixed")
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"{owner}.fixed[{key!r}] = {value!r}; expected a finite number")
            fixed[key] = float(value)
        context = {} if self.context is None else dict(self.context)
        try:
            json.dumps(context, allow_nan=False, sort_keys=True)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{owner}.context must be JSON-serializable (finite numbers): {exc}") from exc
        set_(self, "seed", seed)
        set_(self, "lower", lower)
        set_(self, "upper", upper)
        set_(self, "names", names)
        set_(self, "fixed", fixed)
        set_(self, "context", context)

    @classmethod
    def around(cls, seed, names=None, *, band=DEFAULT_BAND, bounds=None, fixed=None, context=None):
        """A problem whose bounds are the +/- ``band`` band of :func:`band_bounds` around the seed.

        ``bounds`` maps parameter names to explicit ``(lower, upper)`` pairs that replace the band for
        those parameters (needed for a zero seed). A name not in ``names`` is refused.
        """
        seed = _vector("Problem.around", "seed", seed)
        names = _names("Problem.around", names, seed.size)
        bounds = {} if bounds is None else dict(bounds)
        unknown = sorted(set(bounds) - set(names))
        if unknown:
            raise ValueError(f"Problem.around: bounds given for unknown parameters {unknown}; known: {names}")
        lower, upper = np.empty(seed.size), np.empty(seed.size)
        banded = [i for i, name in enumerate(names) if name not in bounds]
        if banded:
            lo, hi = band_bounds(seed[banded], band, [names[i] for i in banded])
            lower[banded], upper[banded] = lo, hi
        for name, pair in bounds.items():
            i = names.index(name)
            try:
                lower[i], upper[i] = pair
            except (TypeError, ValueError) as exc:
                raise ValueError(
                    f"Problem.around: bounds[{name!r}] = {pair!r}; expected (lower, upper)"
                ) from exc
        return cls(seed, lower, upper, names, fixed, context)

    @property
    def n_dims(self):
        """Number of free parameters."""
        return self.seed.size

    def to_dict(self):
        """JSON-serializable form (floats round-trip exactly through JSON)."""
        return {
            "names": list(self.names),
            "seed": self.seed.tolist(),
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "fixed": dict(self.fixed),
            "context": dict(self.context),
        }

    @classmethod
    def from_dict(cls, data):
        """Inverse of :meth:`to_dict`."""
        require_exact_keys(data, {"names", "seed", "lower", "upper", "fixed", "context"}, "Problem.from_dict")
        return cls(data["seed"], data["lower"], data["upper"], data["names"], data["fixed"], data["context"])


@dataclass(frozen=True, eq=False)
class SubProblem:
    """A subset of a full named parameter vector set free, the rest held at ``full_values``.

    Made by :func:`subproblem`. ``problem`` is what :func:`pipeline.optim.pso.minimize` optimizes;
    :meth:`expand` maps its positions back to full vectors, and :meth:`wrap` turns a full-vector
    evaluator into one for the sub-problem. With ``log_scale`` the problem's coordinates are the natural
    logarithms of the free values (a search over orders of magnitude, for positive parameters).
    """

    full_names: tuple
    full_values: np.ndarray
    free_indices: np.ndarray
    problem: Problem
    log_scale: bool = False

    def expand(self, x):
        """Full parameter vector(s) from sub-problem position(s): shape (k,) -> (N,), (m, k) -> (m, N)."""
        x = np.asarray(x, dtype=float)
        k = self.free_indices.size
        if x.shape[-1:] != (k,) or x.ndim > 2:
            raise ValueError(f"SubProblem.expand: got shape {x.shape}; expected ({k},) or (m, {k})")
        full = np.broadcast_to(self.full_values, x.shape[:-1] + self.full_values.shape).copy()
        full[..., self.free_indices] = np.exp(x) if self.log_scale else x
        return full

    def restrict(self, full):
        """The sub-problem coordinates of full parameter vector(s): shape (N,) -> (k,), (m, N) -> (m, k)."""
        full = np.asarray(full, dtype=float)
        n = len(self.full_names)
        if full.shape[-1:] != (n,) or full.ndim > 2:
            raise ValueError(f"SubProblem.restrict: got shape {full.shape}; expected ({n},) or (m, {n})")
        free = full[..., self.free_indices].copy()
        return np.log(free) if self.log_scale else free

    def wrap(self, evaluate_full):
        """An evaluator of sub-problem positions built on one of full vectors, ``(m, N) -> (m,)``."""
        return _ExpandedEvaluator(self, evaluate_full)


@dataclass(frozen=True)
class _ExpandedEvaluator:
    # A class rather than a closure so that it pickles when the caller sends it to worker processes.
    sub: SubProblem
    evaluate_full: object

    def __call__(self, x):
        return self.evaluate_full(self.sub.expand(x))


def subproblem(names, values, free, *, band=DEFAULT_BAND, bounds=None, context=None, log_range=None):
    """Set a named subset of a full parameter vector free, for one stage of a two-stage search.

    Stage 1 of the study frees the three tonic currents; stage 2 frees the synapse parameters, starting
    from stage 1's best full vector (``stage1.expand(result1.best_position)``).

    Parameters
    ----------
    names : sequence of str
        Names of the full parameter vector, e.g. ``"Kp.I_tonic"``, ``"Kp_exc.E_s"``.
    values : array_like, shape (N,)
        The full vector: seed for the free entries, fixed values for the others.
    free : sequence of str
        Names to optimize, in the order the sub-problem uses.
    band : float
        Default bound band around each free seed value (see :func:`band_bounds`).
    bounds : mapping of str to (lower, upper), optional
        Explicit bounds by name. Entries for parameters that are not free are ignored, so one mapping
        can serve both stages; names that are not in ``names`` are refused.
    context : mapping, optional
        Passed to :class:`Problem` (part of the run identity).
    log_range : (float, float), optional
        Search the free parameters on a log scale over [lo*seed, hi*seed] (0 < lo < 1 < hi) instead of a
        band: the problem's coordinates are then natural logarithms, and ``band``/``bounds`` do not apply.
        The seeds must be positive.

    Returns
    -------
    SubProblem
    """
    values = _vector("subproblem", "values", values)
    names = _names("subproblem", names, values.size)
    if isinstance(free, str):
        raise ValueError(f"subproblem: free must be a sequence of names, got the single string {free!r}")
    free = tuple(free)
    if not free:
        raise ValueError("subproblem: free is empty; expected at least one parameter name to optimize")
    unknown = [name for name in free if name not in names]
    if unknown:
        raise ValueError(f"subproblem: free names {unknown} are not parameters; known: {names}")
    if len(set(free)) != len(free):
        raise ValueError(f"subproblem: free lists a name twice: {free}")
    bounds = {} if bounds is None else dict(bounds)
    unknown = sorted(set(bounds) - set(names))
    if unknown:
        raise ValueError(f"subproblem: bounds given for unknown parameters {unknown}; known: {names}")
    index = np.array([names.index(name) for name in free], dtype=int)
    index.flags.writeable = False
    fixed = {name: float(values[i]) for i, name in enumerate(names) if name not in free}
    if log_range is not None:
        return _log_subproblem(names, values, free, index, fixed, log_range, context)
    problem = Problem.around(
        values[index],
        free,
        band=band,
        bounds={k: v for k, v in bounds.items() if k in free},
        fixed=fixed,
        context=context,
    )
    return SubProblem(names, values, index, problem)


def _log_subproblem(names, values, free, index, fixed, log_range, context):
    try:
        lo, hi = check_log_range(log_range)
    except ValueError as exc:
        raise ValueError(f"subproblem: log_range = {log_range!r}; {exc}") from exc.__cause__
    seed = values[index]
    bad = [free[i] for i in range(len(free)) if not seed[i] > 0]
    if bad:
        raise ValueError(f"subproblem: a log-scale search needs positive seeds; {bad} are not")
    log_seed = np.log(seed)
    # the coordinates are logarithms, and their names say so (penalty logs, history columns)
    log_names = [f"log({name})" for name in free]
    problem = Problem(log_seed, log_seed + math.log(lo), log_seed + math.log(hi), log_names, fixed, context)
    return SubProblem(names, values, index, problem, log_scale=True)


def require_exact_keys(data, keys, reader: str) -> None:
    """A stored record (a dict from JSON) must have exactly ``keys``; ``reader`` names who reads it."""
    if not isinstance(data, dict) or set(data) != keys:
        got = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise ValueError(f"{reader} expects exactly the keys {sorted(keys)}, got {got}")


def run_arguments(
    problem, config, config_type: type, config_name: str, evaluate, progress, checkpoint, more=None
):
    """The arguments every optimizer's ``minimize`` takes, checked: a Problem, its own settings (None: the
    defaults, ``config_type()``), a cost function, then ``more()`` (the optimizer's own checks, if any), the
    progress argument and the checkpoint's path. Returns ``(config, progress callback or None, path or
    None)``."""
    config = config_type() if config is None else config
    if not isinstance(problem, Problem):
        raise ValueError(f"problem must be a pipeline.optim.pso.Problem, got {type(problem).__name__}")
    if not isinstance(config, config_type):
        raise ValueError(f"config must be a {config_name}, got {type(config).__name__}")
    if not callable(evaluate):
        raise ValueError(f"evaluate must be callable, got {evaluate!r}")
    if more is not None:
        more()
    return config, resolve_progress(progress), None if checkpoint is None else os.fspath(checkpoint)
