"""Reading the project's TOML definitions (experiments, profiles): a file by built-in name or by path, and
its sections checked against a typed model (pydantic, :func:`read_model`). Every refusal names the file, the
key and what was expected."""

from __future__ import annotations

import tomllib
import typing
from pathlib import Path

#: what a message calls the type a pydantic error says the value is not
_TYPE_NAMES = {
    "int_type": "int",
    "float_type": "float",
    "string_type": "str",
    "list_type": "list",
    "bool_type": "bool",
}


def read_model(source: str, data: dict, model, error: type[ValueError]):
    """The instance of the pydantic ``model`` (whose fields are the document's sections, each a model of
    its keys) that ``data``, a parsed TOML document, describes; ``error`` naming the source and the key
    otherwise: unknown sections or keys, a section that is not a table, a wrong type, a value that is not
    finite or out of its bounds."""
    from pydantic import ValidationError

    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise error(f"{source}: {_message(model, exc.errors())}") from None


def _message(model, errors: list[dict]) -> str:
    """One error's message, the most basic first: an unknown section, then per section (in the model's
    order) a section that is not a table, unknown keys, then a key's value."""
    sections = list(model.model_fields)

    def rank(e):
        loc = e["loc"]
        section = sections.index(loc[0]) if loc[0] in sections else -1
        kind = 0 if e["type"] in ("model_type", "dict_type") else 1 if e["type"] == "extra_forbidden" else 2
        return (len(loc) > 1, section, kind)

    first = min(errors, key=rank)
    loc = first["loc"]
    if first["type"] == "extra_forbidden":
        scope = model if len(loc) == 1 else _section(model, loc[0])
        unknown = sorted(
            str(e["loc"][-1]) for e in errors if e["type"] == "extra_forbidden" and e["loc"][:-1] == loc[:-1]
        )
        where = "section(s)" if len(loc) == 1 else "key(s)"
        inside = "" if len(loc) == 1 else f" in [{loc[0]}]"
        return f"unknown {where} {unknown}{inside}; expected {sorted(scope.model_fields)}"
    if len(loc) == 1:
        return f"{loc[0]} must be a table ([{loc[0]}]), got {first['input']!r}"
    section, name = loc[0], loc[1]
    field = _section(model, section).model_fields[name]
    key = f"{section}.{name}" + "".join(f"[{i}]" for i in loc[2:] if isinstance(i, int))
    value = first["input"]
    kind = first["type"]
    if kind in _TYPE_NAMES:
        # a union (str | float) reports each member: name them all
        kinds = [
            _TYPE_NAMES[e["type"]] for e in errors if e["loc"][:2] == loc[:2] and e["type"] in _TYPE_NAMES
        ]
        return f"{key} must be a {' or '.join(dict.fromkeys(kinds))}, got {value!r}"
    if kind == "finite_number":
        return f"{key} must be finite, got {value!r}"
    if kind == "literal_error":
        return f"{key} = {value!r}; expected one of {list(_choices(field.annotation))}"
    if kind == "value_error":  # a validator's own words, phrased to follow the key's value
        return f"{key} = {value!r}; {first['ctx']['error']}"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        metadata = _metadata(field, loc[2:])
        unit = (field.json_schema_extra or {}).get("unit") if not loc[2:] else None
        return (
            f"{key} = {value!r} is out of range; expected {_interval(metadata)}{f' {unit}' if unit else ''}"
        )
    if kind in ("too_short", "too_long"):
        ctx = first["ctx"]
        wanted = f"at least {ctx['min_length']}" if kind == "too_short" else f"at most {ctx['max_length']}"
        return f"{key} = {value!r} has {ctx['actual_length']} entries; expected {wanted}"
    return f"{key} = {value!r}: {first['msg']}"


def _section(model, name):
    return model.model_fields[name].annotation


def _choices(annotation) -> tuple:
    """The strings a Literal (or an optional Literal) allows."""
    if typing.get_origin(annotation) is typing.Literal:
        return typing.get_args(annotation)
    return tuple(c for arg in typing.get_args(annotation) for c in _choices(arg))


def _metadata(field, path) -> list:
    """The constraints (annotated_types' Gt, Ge, Lt, Le, ...) of a field, or of its list's elements
    (``path``: the indices after the key)."""
    if not path:
        return list(field.metadata)
    annotation = field.annotation
    while typing.get_origin(annotation) is typing.Annotated:
        annotation = typing.get_args(annotation)[0]
    element = typing.get_args(annotation)[0]
    return [c for m in typing.get_args(element)[1:] for c in getattr(m, "metadata", [m])]


def _interval(metadata) -> str:
    """The bounds of a field as the messages write them: "0 < value <= 100", "value >= 0"."""
    bounds = {
        name: next((getattr(m, name) for m in metadata if getattr(m, name, None) is not None), None)
        for name in ("ge", "gt", "le", "lt")
    }
    lower = next(((op, b) for op, b in ((">=", bounds["ge"]), (">", bounds["gt"])) if b is not None), None)
    upper = next(((op, b) for op, b in (("<=", bounds["le"]), ("<", bounds["lt"])) if b is not None), None)
    if lower and upper:
        flipped = {">=": "<=", ">": "<"}[lower[0]]
        return f"{lower[1]:g} {flipped} value {upper[0]} {upper[1]:g}"
    op, bound = lower or upper
    return f"value {op} {bound:g}"


def read_toml(
    name_or_path: str | Path, builtin_dir: Path, what: str, error: type[ValueError]
) -> tuple[Path, dict]:
    """A built-in TOML file by name (a .toml in builtin_dir) or a path: (its path, its parsed document).

    what: "experiment" or "profile", for the messages; error: the exception class to raise.
    """
    path = Path(name_or_path)
    if path.suffix != ".toml":
        builtin = builtin_dir / f"{name_or_path}.toml"
        if not builtin.is_file():
            known = sorted(p.stem for p in builtin_dir.glob("*.toml"))
            raise error(f"unknown {what} {name_or_path!r}; built-in ones are {known}, or give a .toml file")
        path = builtin
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise error(f"{what} file {path} does not exist") from None
    except IsADirectoryError:
        raise error(f"{what} file {path} is a folder; expected a .toml file") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from exc
    if not data:
        known = sorted(p.stem for p in builtin_dir.glob("*.toml"))
        raise error(
            f"{path} is empty: an {what} file must set at least one section; for the defaults use a "
            f"built-in {what} ({', '.join(known)})"
        )
    return path, data
