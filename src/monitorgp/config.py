"""Building parameter dataclasses from untyped mappings (TOML files, ``--set NAME=VALUE``).

One place checks names and types, so every parameter set reports mistakes the same way: a
:class:`ConfigError` whose message names where the value came from, the field, and the
expected form.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from typing import Any

__all__ = ["ConfigError", "added_later", "build", "field_types", "parse_scalar", "to_dict"]


class ConfigError(ValueError):
    """A parameter that is unknown or has the wrong form; the message is one line."""


def _type_name(tp: Any) -> str:
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None and type(None) in typing.get_args(tp):
            return None
        errors = []
        for option in options:
            try:
                return _coerce(value, option, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0])
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected a list of {len(args)} values, got {value!r}")
        return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True)))
    if typing.get_origin(tp) is typing.Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{where}: expected one of {', '.join(map(repr, allowed))}, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a table of {tp.__name__} fields, got {value!r}")
        return build(tp, value, where)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{where}: expected true or false, got {value!r}")
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def field_types(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def build(cls: type, mapping: Mapping[str, Any], where: str, base: Any = None) -> Any:
    """An instance of dataclass ``cls`` from ``mapping``; missing fields come from ``base``.

    Unknown fields, wrong types and values the dataclass itself rejects all raise ConfigError
    naming ``where`` and the field.
    """
    types_ = field_types(cls)
    values: dict[str, Any] = {}
    for name, value in mapping.items():
        if name not in types_:
            known = ", ".join(types_)
            raise ConfigError(f"{where}: unknown field {name!r} (expected one of: {known})")
        values[name] = _coerce(value, types_[name], f"{where}.{name}")
    try:
        return dataclasses.replace(base, **values) if base is not None else cls(**values)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


def parse_scalar(text: str) -> Any:
    """A ``--set`` value: integer, number, true/false, or else the string itself."""
    lowered = text.strip().lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    for convert in (int, float):
        try:
            return convert(text)
        except ValueError:
            pass
    if "/" in text:  # a fraction such as 1/500
        top, _, bottom = text.partition("/")
        try:
            return float(top) / float(bottom)
        except (ValueError, ZeroDivisionError):
            pass
    return text.strip()


def added_later(neutral: Any) -> dict[str, Any]:
    """Field metadata of a setting added after stores existed, with the value that behaves as before.

    ``to_dict`` leaves the field out while it has that value, so the definitions (and so the
    keys) of runs stored before it existed stay the same and those runs are still found and
    resumed; a definition read back without it must give it the neutral value (stored GA
    definitions are read on top of PAPER_LITERAL, which has it).
    """
    return {"neutral": neutral}


def to_dict(obj: Any) -> dict[str, Any]:
    """A dataclass as plain JSON-ready values (nested dataclasses become tables)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if "neutral" in f.metadata and value == f.metadata["neutral"]:
            continue
        if dataclasses.is_dataclass(value):
            value = to_dict(value)
        elif isinstance(value, tuple):
            value = list(value)
        out[f.name] = value
    return out
