"""Modelica unit strings -> FMI UnitDefinitions (SI base-unit exponents and a factor; FMI 2.0 and 3.0)."""

from __future__ import annotations

import math
import re

BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

# derived units used by the plant and the SNS controller, as (factor, exponents of the base units)
_DERIVED = {
    "nA": (1e-9, {"A": 1}),
    "uS": (1e-6, {"kg": -1, "m": -2, "s": 3, "A": 2}),
    "N": (1.0, {"kg": 1, "m": 1, "s": -2}),
    "V": (1.0, {"kg": 1, "m": 2, "s": -3, "A": -1}),
    "mV": (1e-3, {"kg": 1, "m": 2, "s": -3, "A": -1}),
    "ms": (1e-3, {"s": 1}),
    "deg": (math.pi / 180.0, {"rad": 1}),
}

# display units offered for a unit: name -> factor from the unit to the display unit
DISPLAY_UNITS = {"rad": {"deg": 180.0 / math.pi}}

_TERM = re.compile(r"^([A-Za-z]+)(-?\d+)?$")


class UnitError(ValueError):
    """A unit string this project cannot translate."""


def parse_unit(unit: str) -> tuple[float, dict[str, int]]:
    """Factor and base-unit exponents of a Modelica unit string such as "N.m.s/rad" or "1/mV"."""
    numerator, _, denominator = unit.partition("/")
    if "/" in denominator:
        raise UnitError(f"unit '{unit}' has more than one '/'")
    factor, exponents = 1.0, {}

    def add(part: str, sign: int) -> None:
        nonlocal factor
        if part in ("", "1"):
            return
        for term in part.split("."):
            match = _TERM.match(term)
            if not match:
                raise UnitError(f"cannot read the term '{term}' of unit '{unit}'")
            name, power = match.group(1), int(match.group(2) or 1)
            if name in BASE_UNITS:
                scale, base = 1.0, {name: 1}
            elif name in _DERIVED:
                scale, base = _DERIVED[name]
            else:
                raise UnitError(f"unknown unit '{name}' in '{unit}'")
            factor *= scale ** (sign * power)
            for b, e in base.items():
                exponents[b] = exponents.get(b, 0) + sign * power * e

    add(numerator, 1)
    add(denominator, -1)
    return factor, {b: e for b, e in exponents.items() if e != 0}


def per_second(unit: str | None) -> str | None:
    """The unit of the time derivative of a quantity in `unit`."""
    if unit is None:
        return None
    numerator, _, denominator = unit.partition("/")
    if not denominator:
        return f"{numerator}/s"
    match = re.fullmatch(r"(.*?)s(\d*)", denominator.split(".")[-1])
    if match and match.group(1) == "":
        power = int(match.group(2) or 1) + 1
        rest = denominator.split(".")[:-1]
        return f"{numerator}/" + ".".join([*rest, f"s{power}"])
    return f"{numerator}/{denominator}.s"


def conversion_factor(from_unit: str, to_unit: str) -> float:
    """The factor that converts a value in `from_unit` to `to_unit` ("rad" -> "deg": 180/pi); refuses units
    of different dimensions."""
    (f_from, dims_from), (f_to, dims_to) = parse_unit(from_unit), parse_unit(to_unit)
    if dims_from != dims_to:
        raise UnitError(f"cannot convert {from_unit!r} to {to_unit!r}: they measure different quantities")
    return f_from / f_to
