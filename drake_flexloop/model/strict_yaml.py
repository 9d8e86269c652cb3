"""Strict building of dataclasses from plain YAML data, with errors that name the dotted field.

The rig file (:mod:`drake_flexloop.model.rig_loading`) and the scenario files
(:mod:`drake_flexloop.experiments.scenario`) are read and parsed by the
strict reader (:mod:`drake_flexloop.model.strict_files`, which keeps Drake's
conventions of ``pydrake.common.yaml.yaml_load_data``) and built into their
dataclasses by :func:`build_dataclass`, a loader driven by the type hints,
so that every problem is found once, at load, and reported as a
``ValueError`` that names the dotted field path, the bad value and the valid
range, e.g.::

    models/testbed.yaml: bodies.B1.link.EI = -39.3 is out of range; valid: (0, inf)

Drake's ``yaml_load_typed`` is not used because it accepts what this loader
must reject (``2.0`` for an int, the string ``"39.3"`` for a float, lists of
any length) and does not report dotted paths. A field's valid range is the
``rule`` in its metadata (an object with ``ok(value)`` and a ``str`` that
names the range: :mod:`drake_flexloop.model.params` defines them).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any, Literal

from drake_flexloop.model.strict_files import cut_text, shown

__all__ = ["build_dataclass"]


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _type_name(schema: Any) -> str:
    if typing.get_origin(schema) is Literal:
        return " or ".join(repr(a) for a in typing.get_args(schema))
    return getattr(schema, "__name__", str(schema))


def _wrong_type(path: str, value: Any, expected: str) -> ValueError:
    hint = ""
    if isinstance(value, str) and expected in ("a float", "an int"):
        try:
            finite = math.isfinite(float(value))
        except ValueError:
            finite = False
        if finite:
            if "e" in value.lower():
                hint = (
                    " (YAML 1.1 reads an exponent number as a float only with a"
                    " '.' and a signed exponent: write 1.0e-6 or 1.0e+3)"
                )
            else:
                hint = " (a number in quotes is a string: drop the quotes)"
    return ValueError(
        f"{path} = {shown(value)} ({type(value).__name__}) has the wrong type;"
        f" expected {expected}{hint}"
    )


def _build(schema: Any, data: Any, path: str) -> Any:
    """Build a value of type ``schema`` from plain YAML data, strictly."""
    if dataclasses.is_dataclass(schema):
        where = path or "the top level"
        names = [f.name for f in dataclasses.fields(schema)]
        if not isinstance(data, dict):
            raise ValueError(
                f"{where}: expected a mapping with keys {', '.join(names)};"
                f" got {type(data).__name__} {shown(data)}"
            )
        for key in data:
            if key not in names:
                raise ValueError(
                    f"{_join(path, cut_text(str(key)))}: unknown key; valid keys of"
                    f" {where}: {', '.join(names)}"
                )
        hints = typing.get_type_hints(schema)
        kwargs = {}
        for f in dataclasses.fields(schema):
            sub = _join(path, f.name)
            if f.name not in data:
                if f.default is not dataclasses.MISSING:
                    kwargs[f.name] = f.default
                    continue
                if f.default_factory is not dataclasses.MISSING:
                    kwargs[f.name] = f.default_factory()
                    continue
                raise ValueError(f"{sub}: missing key (expected {_type_name(hints[f.name])})")
            value = _build(hints[f.name], data[f.name], sub)
            rule = f.metadata.get("rule")
            if rule is not None and value is not None:
                items = value if isinstance(value, tuple) else (value,)
                for i, item in enumerate(items):
                    if not rule.ok(item):
                        at = f"{sub}[{i}]" if isinstance(value, tuple) else sub
                        raise ValueError(f"{at} = {shown(item)} is out of range; valid: {rule}")
            kwargs[f.name] = value
        return schema(**kwargs)

    origin = typing.get_origin(schema)
    if origin is dict:
        # a mapping of names to numbers or lists of numbers (a law's parameters)
        if not isinstance(data, dict):
            raise _wrong_type(path, data, "a mapping of names to numbers or lists of numbers")
        out = {}
        for key, value in data.items():
            if not isinstance(key, str):
                raise ValueError(f"{path}: key {shown(key)} is not a name (a string)")
            sub = _join(path, key)
            out[key] = (tuple(_build(float, d, f"{sub}[{i}]") for i, d in enumerate(value))
                        if isinstance(value, (list, tuple)) else _build(float, value, sub))
        return out
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(schema) if a is not type(None)]
        if data is None and len(args) < len(typing.get_args(schema)):
            return None
        if len(args) == 1:
            return _build(args[0], data, path)
        raise TypeError(f"strict_yaml.py: no loader for union type {schema!r} at {path}")
    if origin is tuple and typing.get_args(schema)[-1:] == (Ellipsis,):
        item = typing.get_args(schema)[0]
        if not isinstance(data, (list, tuple)):
            raise _wrong_type(path, data, f"a list of {_type_name(item)}s")
        return tuple(_build(item, d, f"{path}[{i}]") for i, d in enumerate(data))
    if origin is tuple:
        args = typing.get_args(schema)
        expected = f"a list of {len(args)} {_type_name(args[0])}s"
        if not isinstance(data, (list, tuple)):
            raise _wrong_type(path, data, expected)
        if len(data) != len(args):
            raise ValueError(
                f"{path} = {shown(list(data))} has {len(data)} entries; expected {expected}"
            )
        return tuple(_build(a, d, f"{path}[{i}]") for i, (a, d) in enumerate(zip(args, data)))
    if origin is Literal:
        choices = typing.get_args(schema)
        if not isinstance(data, str) or data not in choices:
            raise ValueError(
                f"{path} = {shown(data)} is not a valid choice; valid: {_type_name(schema)}"
            )
        return data
    if schema is float:
        # int -> float is exact; bool is not a number here.
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            raise _wrong_type(path, data, "a float")
        if not math.isfinite(data):
            raise ValueError(f"{path} = {shown(data)} is out of range; valid: a finite number")
        return float(data)
    if schema is int:
        if isinstance(data, bool) or not isinstance(data, int):
            raise _wrong_type(path, data, "an int")
        return data
    if schema is bool:
        if not isinstance(data, bool):
            raise _wrong_type(path, data, "a bool (true or false)")
        return data
    if schema is str:
        if not isinstance(data, str):
            raise _wrong_type(path, data, "a string")
        return data
    raise TypeError(f"strict_yaml.py: no loader for field type {schema!r} at {path}")


def build_dataclass(schema: Any, data: Any, path: str = "") -> Any:
    """Build the dataclass ``schema`` from plain YAML data with the strict rules of this module.

    Unknown keys, wrong types and (for fields without a default) missing keys
    raise ``ValueError`` naming the dotted field path. Fields with defaults may
    be omitted; ``X | None`` fields accept null; ``tuple[float, ...]`` takes a
    list of any length. Range rules in field metadata (``_rule``) are checked.
    """
    return _build(schema, data, path)


def _as_data(obj: Any) -> Any:
    """Plain data (dicts, lists, scalars) of a dataclass tree, for re-validation."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _as_data(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [_as_data(x) for x in obj]
    return obj

