"""What the optimizers' settings share: the checks of their numbers, their dict form, and the run identity
(with its fingerprint) that checkpoints are checked against.

PSO's :class:`pipeline.optim.pso.PSOConfig` and CMA-ES's :class:`pipeline.optim.cmaes.CMAESConfig` are
frozen dataclasses built on :class:`SettingsDict`; each validates its fields with :func:`require_int` and
:func:`require_real`.
"""

import dataclasses
import hashlib
import json
import math
import numbers

DEFAULT_PENALTY = 1e6
"""The cost of a candidate whose evaluation failed or is not finite, unless a run's settings say otherwise:
above any cost a working candidate of the study's problems has, so that a failure never looks attractive."""


def require_int(owner, name, value, minimum):
    """``value`` as an int >= ``minimum``; ``owner.name`` in the message otherwise."""
    # bool is an int subclass; True particles is a typo, not a count.
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{owner}.{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{owner}.{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def require_real(owner, name, value, *, minimum=None, below=None, positive=False):
    """``value`` as a finite float within the bounds given; ``owner.name`` in the message otherwise."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{owner}.{name} must be a finite real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{owner}.{name} must be a finite real number, got {value!r}")
    if positive and value <= 0.0:
        raise ValueError(f"{owner}.{name} must be > 0, got {value!r}")
    if minimum is not None and value < minimum:
        raise ValueError(f"{owner}.{name} must be >= {minimum}, got {value!r}")
    if below is not None and value >= below:
        raise ValueError(f"{owner}.{name} must be < {below}, got {value!r}")
    return value


def integer(minimum):
    """A rule of :meth:`SettingsDict.normalise`: an int >= ``minimum``."""
    return lambda owner, name, value: require_int(owner, name, value, minimum)


def real(**bounds):
    """A rule of :meth:`SettingsDict.normalise`: a finite float within ``bounds`` (:func:`require_real`)."""
    return lambda owner, name, value: require_real(owner, name, value, **bounds)


def optional(rule):
    """A rule of :meth:`SettingsDict.normalise`: None, or what ``rule`` accepts."""
    return lambda owner, name, value: None if value is None else rule(owner, name, value)


class SettingsDict:
    """An optimizer's settings (a frozen dataclass): their checks, their dict form and its inverse."""

    def normalise(self, *rules):
        """Check the fields named by ``rules`` (``(name, rule)`` pairs, in that order) and store what each
        rule returns: numeric types are normalised (numpy scalars, ints given for floats), so that equal
        settings have equal fingerprints. The messages name ``<class>.<field>``."""
        owner = type(self).__name__
        for name, rule in rules:
            object.__setattr__(self, name, rule(owner, name, getattr(self, name)))

    def to_dict(self):
        """The fields as a JSON-serializable dict."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data):
        """Inverse of :meth:`to_dict`; unknown or missing fields are refused."""
        fields = {f.name for f in dataclasses.fields(cls)}
        if not isinstance(data, dict) or set(data) != fields:
            got = sorted(data) if isinstance(data, dict) else type(data).__name__
            expected = sorted(fields)
            raise ValueError(f"{cls.__name__}.from_dict expects exactly the fields {expected}, got {got}")
        return cls(**data)


def run_identity(header, problem, config):
    """``header`` (the algorithm and its version), then the problem and the settings but ``n_epochs``.

    Two runs with the same identity (and the same numpy version) produce the same history bit for bit.
    ``n_epochs`` is deliberately excluded: it only says where to stop, so a checkpoint can be resumed
    with a larger ``n_epochs`` to extend a run.
    """
    identity = dict(header)
    identity.update(problem.to_dict())
    identity.update({k: v for k, v in config.to_dict().items() if k != "n_epochs"})
    return identity


def fingerprint(identity):
    """SHA-256 (hex) of the canonical JSON of a run identity."""
    canonical = json.dumps(identity, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()


def _flat(identity, prefix=""):
    """Nested dicts as one level of dotted keys: {"context": {"cost": "study"}} -> {"context.cost": ...}."""
    flat = {}
    for key, value in identity.items():
        if isinstance(value, dict) and value:
            flat.update(_flat(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def identity_differences(expected, found, limit=6, found_label="checkpoint"):
    """Human-readable list of the entries in which two run identities differ (nested keys dotted)."""
    expected, found = _flat(expected), _flat(found)
    diffs = []
    for key in sorted(set(expected) | set(found)):
        a, b = expected.get(key, "<missing>"), found.get(key, "<missing>")
        if a == b:
            continue
        if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
            for i, (ai, bi) in enumerate(zip(a, b, strict=True)):
                if ai != bi:
                    diffs.append(f"{key}[{i}]: {found_label} {bi!r}, now {ai!r}")
        else:
            diffs.append(f"{key}: {found_label} {b!r}, now {a!r}")
    if len(diffs) > limit:
        diffs = diffs[:limit] + [f"... and {len(diffs) - limit} more"]
    return diffs
