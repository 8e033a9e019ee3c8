"""Settings dataclasses from TOML-shaped tables: one builder for config sections and for the
settings a saved controller's header holds, so that both are checked the same way.

[`build_from_table`][jaxmpc.table_builder.build_from_table] builds a frozen dataclass from a table, checking every value against
the field's annotation, building a dataclass-typed field from a sub-table, and naming
``where.key`` in every error.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing


def strip_optional(annotation):
    """``X | None`` -> ``X``; anything else unchanged."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        members = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(members) == 1:
            return members[0]
    return annotation


def coerce_value(value, annotation, where: str, infinite_ok: bool = False):
    """Check / convert one TOML value against a dataclass field annotation. A float is
    refused when it is NaN, or infinite unless ``infinite_ok`` (a threshold whose ``inf``
    means off, `jaxmpc._checks.INFINITE_OK`)."""
    annotation = strip_optional(annotation)
    origin = typing.get_origin(annotation)
    if annotation is dict:
        if not isinstance(value, dict):
            raise ValueError(f"{where} must be a table; got {value!r}")
        return dict(value)
    if annotation is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where} must be true or false; got {value!r}")
        return value
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where} must be a number; got {value!r}")
        if math.isnan(value) or (math.isinf(value) and not infinite_ok):
            raise ValueError(f"{where} must be finite; got {value!r}")
        return float(value)
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where} must be an integer; got {value!r}")
        return value
    if annotation is typing.Any:
        return tuple(value) if isinstance(value, list) else value
    if annotation is str:
        if not isinstance(value, str):
            raise ValueError(f"{where} must be a string; got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{where} must be a list; got {value!r}")
        (item,) = [a for a in typing.get_args(annotation) if a is not Ellipsis]
        return tuple(coerce_value(v, item, f"{where}[{i}]", infinite_ok)
                     for i, v in enumerate(value))
    raise TypeError(f"unsupported annotation {annotation!r} for {where}")


def build_from_table(cls, table, where: str, inject: dict | None = None):
    """``cls(**table)`` with every value checked against ``cls``'s field annotations; a
    field whose type is a dataclass is built from a sub-table (``[where.field]``).
    ``inject`` maps a dataclass type to fields the config fixes elsewhere (e.g. the
    profile's horizon, from ``[features]``); a table may not set them."""
    if not isinstance(table, dict):
        raise ValueError(f"[{where}] must be a table; got {table!r}")
    inject = inject or {}
    given = dict(inject.get(cls, {}))
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls) if f.init} - set(given)
    for key in table:
        if key in given:
            raise ValueError(f"{where}.{key} is set by the config elsewhere (the horizon is "
                             f"[features] horizon); remove it from [{where}]")
    unknown = sorted(set(table) - fields)
    if unknown:
        raise ValueError(f"unknown key(s) {unknown} in [{where}]; known keys: {sorted(fields)}")
    kwargs = dict(given)
    metadata = {f.name: f.metadata for f in dataclasses.fields(cls)}
    for key, value in table.items():
        hint = strip_optional(hints[key])
        if dataclasses.is_dataclass(hint):
            kwargs[key] = build_from_table(hint, value, f"{where}.{key}", inject)
        else:
            kwargs[key] = coerce_value(value, hint, f"{where}.{key}",
                                       metadata[key].get("infinite_ok", False))
    for f in dataclasses.fields(cls):  # nested dataclasses the table leaves out
        hint = strip_optional(hints[f.name])
        if f.name not in kwargs and hint in inject:
            kwargs[f.name] = build_from_table(hint, {}, f"{where}.{f.name}", inject)
    try:
        return cls(**kwargs)
    except ValueError as err:
        raise ValueError(f"[{where}] {err}") from err
