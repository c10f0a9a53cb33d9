"""A synthetic nervous system declared as data: neurons, synapses, inputs, outputs, parameter groups.

Every number is in the SNS unit system of :mod:`pipeline.units` (mV, nA, uS, nF, ms). The classes here
only describe a network and check that the description makes sense; :mod:`pipeline.sns.network` compiles
a :class:`NetworkSpec` into batched numpy and casadi functions.

Free parameters
---------------
A :class:`ParameterGroup` names numbers that an optimizer may change and ties symmetric members together:
the group ``Kp_exc`` with fields ``("E_s", "g_max")`` and members ``("err_ccw->KpE_ccw",
"err_cw->KpE_cw")`` contributes the two free parameters ``Kp_exc.E_s`` and ``Kp_exc.g_max``, each of which
sets that field of every member at once. The spec lists its free parameters as a flat named vector
(:meth:`NetworkSpec.free_parameter_names`, :meth:`NetworkSpec.free_parameter_defaults`); a batch of such
vectors is applied by :meth:`pipeline.sns.network.CompiledNetwork.parameters`, a single one by
:meth:`NetworkSpec.with_free_parameters`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import units

#: Neuron fields that a parameter group may set, with the unit of each.
NEURON_FIELDS: dict[str, str] = {
    "C_m": units.CAPACITANCE,
    "G_m": units.CONDUCTANCE,
    "E_r": units.VOLTAGE,
    "I_tonic": units.CURRENT,
}
#: Synapse fields that a parameter group may set, with the unit of each.
SYNAPSE_FIELDS: dict[str, str] = {
    "g_max": units.CONDUCTANCE,
    "E_s": units.VOLTAGE,
    "E_lo": units.VOLTAGE,
    "E_hi": units.VOLTAGE,
}

JSON_FORMAT = "sns-network"
JSON_VERSION = 1
#: The units block written into (and required in) every JSON file.
JSON_UNITS = {
    "voltage": units.VOLTAGE,
    "current": units.CURRENT,
    "conductance": units.CONDUCTANCE,
    "capacitance": units.CAPACITANCE,
    "time": units.TIME,
}

# Names appear in CSV column headers, in free-parameter names ("group.field") and in casadi symbol
# names, so they are restricted to identifier-like strings; "->" is allowed for synapse names.
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_SYNAPSE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(->[A-Za-z_][A-Za-z0-9_]*)?$")


class SpecError(ValueError):
    """A network description (or a parameter vector applied to it) is invalid."""


def _check_name(kind: str, name: Any, pattern: re.Pattern = _NAME) -> None:
    if not isinstance(name, str) or not pattern.match(name):
        raise SpecError(
            f"{kind} name {name!r} is invalid: expected a non-empty identifier "
            "(letters, digits, underscore; not starting with a digit)"
        )


def _check_number(owner: str, what: str, value: Any, unit: str, *, positive=False, non_negative=False):
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise SpecError(f"{owner}: {what} must be a number in {unit}, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise SpecError(f"{owner}: {what} must be finite, got {value!r} {unit}")
    if positive and value <= 0.0:
        raise SpecError(f"{owner}: {what} must be positive, got {value!r} {unit}")
    if non_negative and value < 0.0:
        raise SpecError(f"{owner}: {what} must be non-negative, got {value!r} {unit}")
    return value


@dataclass(frozen=True)
class Neuron:
    """A non-spiking conductance neuron (the study's eqs. 1-3).

    Parameters
    ----------
    name : str
        Unique identifier.
    C_m : float
        Membrane capacitance, nF (> 0). The membrane time constant is C_m/G_m (ms).
    G_m : float
        Leak conductance, uS (> 0).
    E_r : float
        Resting (leak reversal) potential, mV.
    I_tonic : float
        Constant applied current, nA (a bias, e.g. the gain neurons' tonic stimulus).
    """

    name: str
    C_m: float
    G_m: float
    E_r: float
    I_tonic: float = 0.0

    def __post_init__(self):
        _check_name("neuron", self.name)
        owner = f"neuron {self.name!r}"
        object.__setattr__(self, "C_m", _check_number(owner, "C_m", self.C_m, "nF", positive=True))
        object.__setattr__(self, "G_m", _check_number(owner, "G_m", self.G_m, "uS", positive=True))
        object.__setattr__(self, "E_r", _check_number(owner, "E_r", self.E_r, "mV"))
        object.__setattr__(self, "I_tonic", _check_number(owner, "I_tonic", self.I_tonic, "nA"))

    @property
    def tau(self) -> float:
        """Membrane time constant C_m/G_m, ms."""
        return self.C_m / self.G_m


@dataclass(frozen=True)
class Synapse:
    """A graded (piecewise-linear) chemical synapse (the study's eq. 4).

    Its conductance is ``g_max * clip((V_pre - E_lo)/(E_hi - E_lo), 0, 1)`` and it injects
    ``G_s * (E_s - V_post)`` into the postsynaptic neuron.

    Parameters
    ----------
    name : str
        Unique identifier (``"pre->post"`` is the convention the builders use).
    pre, post : str
        Names of the presynaptic and postsynaptic neurons.
    g_max : float
        Maximum conductance, uS (>= 0).
    E_s : float
        Synaptic reversal potential, mV (absolute, not relative to rest).
    E_lo, E_hi : float
        Presynaptic threshold and saturation voltages, mV, ``E_lo < E_hi``.
    study_numbers : tuple of int
        The synapse numbers of McNeal & Hunt's Fig. 2/Table 2 that this synapse stands for (empty when
        it has none).
    """

    name: str
    pre: str
    post: str
    g_max: float
    E_s: float
    E_lo: float
    E_hi: float
    study_numbers: tuple[int, ...] = ()

    def __post_init__(self):
        _check_name("synapse", self.name, _SYNAPSE_NAME)
        owner = f"synapse {self.name!r}"
        _check_name(f"{owner}: presynaptic neuron", self.pre)
        _check_name(f"{owner}: postsynaptic neuron", self.post)
        object.__setattr__(self, "g_max", _check_number(owner, "g_max", self.g_max, "uS", non_negative=True))
        for what in ("E_s", "E_lo", "E_hi"):
            object.__setattr__(self, what, _check_number(owner, what, getattr(self, what), "mV"))
        if not self.E_hi > self.E_lo:
            raise SpecError(
                f"{owner}: saturation E_hi = {self.E_hi} mV must exceed threshold E_lo = {self.E_lo} mV"
            )
        numbers = tuple(self.study_numbers)
        for n in numbers:
            if isinstance(n, bool) or not isinstance(n, int | np.integer) or n <= 0:
                raise SpecError(f"{owner}: study numbers must be positive integers, got {n!r}")
        if len(set(numbers)) != len(numbers):
            raise SpecError(f"{owner}: study numbers {numbers} contain duplicates")
        object.__setattr__(self, "study_numbers", tuple(int(n) for n in numbers))


@dataclass(frozen=True)
class ParameterGroup:
    """Named optimizable numbers shared by several neurons or synapses.

    Parameters
    ----------
    name : str
        Group name; the free parameters are called ``f"{name}.{field}"``.
    kind : {"neuron", "synapse"}
        What the members are.
    members : tuple of str
        Names of the tied neurons or synapses. Their values of each field must agree in the spec (the
        group's default is that common value).
    fields : tuple of str
        Fields set by the group: a subset of :data:`NEURON_FIELDS` or :data:`SYNAPSE_FIELDS`.
    description : str
        Free text (what the group is in the study).
    """

    name: str
    kind: str
    members: tuple[str, ...]
    fields: tuple[str, ...]
    description: str = ""

    def __post_init__(self):
        _check_name("parameter group", self.name)
        owner = f"parameter group {self.name!r}"
        if self.kind not in ("neuron", "synapse"):
            raise SpecError(f"{owner}: kind must be 'neuron' or 'synapse', got {self.kind!r}")
        members, fields = tuple(self.members), tuple(self.fields)
        if not members:
            raise SpecError(f"{owner}: needs at least one member")
        if len(set(members)) != len(members):
            raise SpecError(f"{owner}: members {members} contain duplicates")
        allowed = NEURON_FIELDS if self.kind == "neuron" else SYNAPSE_FIELDS
        if not fields:
            raise SpecError(f"{owner}: needs at least one field out of {sorted(allowed)}")
        for f in fields:
            if f not in allowed:
                raise SpecError(
                    f"{owner}: unknown {self.kind} field {f!r}; expected one of {sorted(allowed)}"
                )
        if len(set(fields)) != len(fields):
            raise SpecError(f"{owner}: fields {fields} contain duplicates")
        object.__setattr__(self, "members", members)
        object.__setattr__(self, "fields", fields)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The free-parameter names this group contributes, ``"group.field"``."""
        return tuple(f"{self.name}.{f}" for f in self.fields)


@dataclass(frozen=True)
class FreeParameter:
    """One entry of the flat free-parameter vector: which field of which members it sets."""

    name: str
    kind: str
    field: str
    members: tuple[str, ...]
    unit: str
    default: float


@dataclass(frozen=True)
class NetworkSpec:
    """A whole network as data, validated on construction.

    Parameters
    ----------
    neurons : sequence of Neuron
    synapses : sequence of Synapse
    inputs : sequence of str
        Neurons that receive an applied current; the columns of ``I_app`` follow this order.
    outputs : mapping of str to str
        Output name -> neuron name (several outputs may read the same neuron).
    groups : sequence of ParameterGroup
        The optimizable parameters. A field of a member may belong to at most one group.
    metadata : mapping
        JSON-serializable free-form information (design parameters, diagram layout, provenance).
    """

    neurons: tuple[Neuron, ...]
    synapses: tuple[Synapse, ...] = ()
    inputs: tuple[str, ...] = ()
    outputs: Mapping[str, str] = field(default_factory=dict)
    groups: tuple[ParameterGroup, ...] = ()
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        neurons, synapses = tuple(self.neurons), tuple(self.synapses)
        inputs, groups = tuple(self.inputs), tuple(self.groups)
        for n in neurons:
            if not isinstance(n, Neuron):
                raise SpecError(f"neurons must be Neuron objects, got {n!r}")
        for s in synapses:
            if not isinstance(s, Synapse):
                raise SpecError(f"synapses must be Synapse objects, got {s!r}")
        for g in groups:
            if not isinstance(g, ParameterGroup):
                raise SpecError(f"groups must be ParameterGroup objects, got {g!r}")
        if not neurons:
            raise SpecError("a network needs at least one neuron")
        neuron_names = [n.name for n in neurons]
        _unique("neuron", neuron_names)
        _unique("synapse", [s.name for s in synapses])
        _unique("parameter group", [g.name for g in groups])
        known = set(neuron_names)

        def need_neuron(what: str, name: str) -> None:
            if name not in known:
                raise SpecError(f"{what}: unknown neuron {name!r}; known neurons: {', '.join(neuron_names)}")

        for s in synapses:
            need_neuron(f"synapse {s.name!r} (presynaptic)", s.pre)
            need_neuron(f"synapse {s.name!r} (postsynaptic)", s.post)
        _unique("input", inputs)
        for name in inputs:
            need_neuron("input", name)
        outputs = dict(self.outputs)
        for out_name, neuron in outputs.items():
            _check_name("output", out_name)
            need_neuron(f"output {out_name!r}", neuron)
        numbers = [k for s in synapses for k in s.study_numbers]
        if len(set(numbers)) != len(numbers):
            dup = sorted({k for k in numbers if numbers.count(k) > 1})
            raise SpecError(f"study synapse numbers {dup} are claimed by more than one synapse")
        try:
            json.dumps(dict(self.metadata), allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise SpecError(f"metadata must be JSON-serializable: {exc}") from None

        object.__setattr__(self, "neurons", neurons)
        object.__setattr__(self, "synapses", synapses)
        object.__setattr__(self, "inputs", inputs)
        object.__setattr__(self, "outputs", outputs)
        object.__setattr__(self, "groups", groups)
        object.__setattr__(self, "metadata", dict(self.metadata))
        self._check_groups()

    def _check_groups(self) -> None:
        by_kind = {"neuron": {n.name: n for n in self.neurons}, "synapse": {s.name: s for s in self.synapses}}
        claimed: dict[tuple[str, str, str], str] = {}
        for g in self.groups:
            items = by_kind[g.kind]
            for m in g.members:
                if m not in items:
                    raise SpecError(
                        f"parameter group {g.name!r}: unknown {g.kind} {m!r}; known: {', '.join(items)}"
                    )
            for f in g.fields:
                for m in g.members:
                    key = (g.kind, m, f)
                    if key in claimed:
                        raise SpecError(
                            f"{g.kind} {m!r} field {f!r} is in both groups {claimed[key]!r} and {g.name!r}"
                        )
                    claimed[key] = g.name
                values = {getattr(items[m], f) for m in g.members}
                if len(values) != 1:
                    raise SpecError(
                        f"parameter group {g.name!r}: its members must share one value of {f!r} (that is "
                        f"what ties them), got {sorted(values)}"
                    )

    # ----------------------------------------------------------------------------------------------
    # Look-ups

    @property
    def neuron_names(self) -> tuple[str, ...]:
        return tuple(n.name for n in self.neurons)

    @property
    def synapse_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.synapses)

    def neuron(self, name: str) -> Neuron:
        """The neuron called ``name`` (SpecError if there is none)."""
        for n in self.neurons:
            if n.name == name:
                return n
        raise SpecError(f"unknown neuron {name!r}; known neurons: {', '.join(self.neuron_names)}")

    def synapse(self, name: str) -> Synapse:
        """The synapse called ``name`` (SpecError if there is none)."""
        for s in self.synapses:
            if s.name == name:
                return s
        raise SpecError(f"unknown synapse {name!r}; known synapses: {', '.join(self.synapse_names)}")

    def group(self, name: str) -> ParameterGroup:
        for g in self.groups:
            if g.name == name:
                return g
        raise SpecError(f"unknown parameter group {name!r}; known: {', '.join(g.name for g in self.groups)}")

    # ----------------------------------------------------------------------------------------------
    # Free parameters

    def free_parameters(self) -> tuple[FreeParameter, ...]:
        """The free-parameter vector, entry by entry, in group order then field order."""
        out = []
        for g in self.groups:
            units_of = NEURON_FIELDS if g.kind == "neuron" else SYNAPSE_FIELDS
            first = self.neuron(g.members[0]) if g.kind == "neuron" else self.synapse(g.members[0])
            for f in g.fields:
                out.append(
                    FreeParameter(f"{g.name}.{f}", g.kind, f, g.members, units_of[f], getattr(first, f))
                )
        return tuple(out)

    def free_parameter_names(self) -> tuple[str, ...]:
        """Names of the free parameters, e.g. ``("Kp.I_tonic", ..., "Kp_exc.E_s", "Kp_exc.g_max", ...)``."""
        return tuple(p.name for p in self.free_parameters())

    def free_parameter_defaults(self) -> np.ndarray:
        """The spec's own values of the free parameters (the seed of an optimization), shape (n_free,)."""
        return np.array([p.default for p in self.free_parameters()], dtype=float)

    def free_parameter_vector(self, values: Mapping[str, float]) -> np.ndarray:
        """Turn a mapping ``name -> value`` into a vector in :meth:`free_parameter_names` order.

        Every free parameter must be given exactly once; unknown names are refused.
        """
        names = self.free_parameter_names()
        unknown = sorted(set(values) - set(names))
        missing = [n for n in names if n not in values]
        if unknown:
            raise SpecError(f"unknown free parameters {unknown}; this network's are {list(names)}")
        if missing:
            raise SpecError(f"missing free parameters {missing}")
        return np.array([float(values[n]) for n in names])

    def with_free_parameters(self, values: Sequence[float] | np.ndarray) -> NetworkSpec:
        """A copy of the spec with one free-parameter vector applied (validated like any spec)."""
        params = self.free_parameters()
        values = np.asarray(values, dtype=float)
        if values.shape != (len(params),):
            raise SpecError(f"expected a free-parameter vector of shape ({len(params)},), got {values.shape}")
        neurons = {n.name: n for n in self.neurons}
        synapses = {s.name: s for s in self.synapses}
        for p, v in zip(params, values, strict=True):
            items = neurons if p.kind == "neuron" else synapses
            for m in p.members:
                try:
                    items[m] = dataclasses.replace(items[m], **{p.field: float(v)})
                except SpecError as exc:
                    raise SpecError(f"free parameter {p.name} = {float(v)!r}: {exc}") from None
        return dataclasses.replace(self, neurons=tuple(neurons.values()), synapses=tuple(synapses.values()))

    # ----------------------------------------------------------------------------------------------
    # JSON

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON representation; the file states its units."""
        return {
            "format": JSON_FORMAT,
            "version": JSON_VERSION,
            "units": dict(JSON_UNITS),
            "neurons": [dataclasses.asdict(n) for n in self.neurons],
            "synapses": [
                {**dataclasses.asdict(s), "study_numbers": list(s.study_numbers)} for s in self.synapses
            ],
            "inputs": list(self.inputs),
            "outputs": dict(self.outputs),
            "groups": [
                {**dataclasses.asdict(g), "members": list(g.members), "fields": list(g.fields)}
                for g in self.groups
            ],
            "free_parameters": [
                {"name": p.name, "unit": p.unit, "default": p.default} for p in self.free_parameters()
            ],
            "metadata": dict(self.metadata),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> NetworkSpec:
        """Inverse of :meth:`to_dict`; refuses files in another format, version or unit system."""
        if not isinstance(data, Mapping):
            raise SpecError(f"a network file must hold a JSON object, got {type(data).__name__}")
        if data.get("format") != JSON_FORMAT:
            raise SpecError(
                f"not an SNS network file: format is {data.get('format')!r}, expected {JSON_FORMAT!r}"
            )
        if data.get("version") != JSON_VERSION:
            raise SpecError(
                f"unsupported network file version {data.get('version')!r}; expected {JSON_VERSION}"
            )
        if data.get("units") != JSON_UNITS:
            raise SpecError(
                f"network file units {data.get('units')!r} differ from the SNS units {JSON_UNITS}"
            )
        try:
            neurons = tuple(Neuron(**n) for n in data["neurons"])
            synapses = tuple(
                Synapse(**{**s, "study_numbers": tuple(s.get("study_numbers", ()))}) for s in data["synapses"]
            )
            groups = tuple(
                ParameterGroup(**{**g, "members": tuple(g["members"]), "fields": tuple(g["fields"])})
                for g in data.get("groups", ())
            )
        except KeyError as exc:
            raise SpecError(f"network file lacks the entry {exc}") from None
        except TypeError as exc:
            raise SpecError(f"network file has a malformed entry: {exc}") from None
        spec = cls(
            neurons=neurons,
            synapses=synapses,
            inputs=tuple(data.get("inputs", ())),
            outputs=dict(data.get("outputs", {})),
            groups=groups,
            metadata=dict(data.get("metadata", {})),
        )
        listed = data.get("free_parameters")
        if listed is not None:
            names = [p.get("name") for p in listed]
            if names != list(spec.free_parameter_names()):
                raise SpecError(
                    f"network file lists free parameters {names} but its groups define "
                    f"{list(spec.free_parameter_names())}"
                )
        return spec

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> NetworkSpec:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise SpecError(f"network file is not valid JSON: {exc}") from None
        return cls.from_dict(data)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_json() + "\n")

    @classmethod
    def load(cls, path: str | Path) -> NetworkSpec:
        return cls.from_json(Path(path).read_text())


def _unique(kind: str, names: Sequence[str]) -> None:
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise SpecError(f"duplicate {kind} name {name!r}")
        seen.add(name)
