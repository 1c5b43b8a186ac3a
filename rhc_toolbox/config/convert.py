"""Typed conversion of plain TOML data into frozen, validated dataclasses.

One generic converter serves every scenario table and every backend's options: it
follows the dataclass field annotations (``float``, ``int``, ``bool``, ``str``,
``tuple[X, ...]``, fixed-length tuples, nested dataclasses, ``dict[str, X]`` and
optional sub-tables ``X | None``, whose default is ``None``),
rejects unknown keys, missing fields, wrong shapes and non-finite numbers, and prefixes
every error with the dotted path of the offending field. numpy scalars and arrays (given
from Python, e.g. ``load_scenario(..., **{"controller.Q": np.array([...])})``) count as
the Python numbers and lists they hold (:func:`plain_data`); bools stay refused where
numbers are expected. Range checks live in each
dataclass's ``__post_init__`` and raise :class:`~rhc_toolbox.errors.ScenarioError` with
the bare field name; the converter adds the path.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeAlias, TypeVar

import numpy as np

from rhc_toolbox.errors import ScenarioError

T = TypeVar("T")

SeedLike: TypeAlias = int | np.integer[Any]
"""What a seed may be given as (checked by :func:`seed_value`)."""


def _describe(value: object) -> str:
    """``value`` for a message: its repr, cut to 60 characters; an integer too long to
    show (or beyond Python's 4,300-digit ``repr``) by its size."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 128:
        digits = math.floor(value.bit_length() * math.log10(2)) + 1
        return f"an integer of about {digits} digits"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def plain_data(value: object) -> Any:
    """``value`` with every numpy scalar and array replaced by the Python number, bool,
    string or (nested) list it holds, walking tables (as dicts) and arrays (as lists).

    Anything else is returned as it is, for validation to accept or reject.
    """
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    if isinstance(value, Mapping):
        return {key: plain_data(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [plain_data(item) for item in value]
    return value


def finite_number(value: object, path: str) -> float:
    """``value`` (an int or a float, not a bool) as a finite float.

    An integer beyond float range (309 digits and more) is refused like an infinity,
    not passed on to fail as an :class:`OverflowError` somewhere later.

    Raises
    ------
    ScenarioError
        Under ``path``: ``must be a number`` or ``must be a finite number``.
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(path, f"must be a number (got {_describe(value)})")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        shown = _describe(value)
        limit = f"±{sys.float_info.max:.3g}"
        raise ScenarioError(path, f"must be a finite number, within {limit} (got {shown})")
    return number


SEED_LIMIT = 2**64
"""Seeds are integers below 2⁶⁴: numpy's generators and the compiled drivers take 64-bit
seeds, so a larger one would alias a smaller one (2⁷⁰ would run as 0)."""


def seed_value(value: object, field: str = "seed") -> int:
    """``value`` as a random seed: an integer in 0..2⁶⁴ − 1 (a numpy integer too; not a
    bool; :data:`SEED_LIMIT` says why the bound).

    Raises
    ------
    ScenarioError
        Under ``field``: ``must be an integer in 0..2**64 - 1 (got …)``.
    """
    number = value.tolist() if isinstance(value, np.generic) else value
    if isinstance(number, bool) or not isinstance(number, int) or not 0 <= number < SEED_LIMIT:
        raise ScenarioError(
            field,
            f"must be an integer in 0..2**64 - 1 (got {_describe(value)})",
        )
    return number


def _convert(value: object, annotation: Any, path: str) -> Any:
    if isinstance(value, np.ndarray | np.generic):
        value = value.tolist()
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (types.UnionType, typing.Union) and type(None) in args:
        if value is None:
            return None
        (inner,) = (a for a in args if a is not type(None))
        return _convert(value, inner, path)
    if annotation is float:
        return finite_number(value, path)
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(path, f"must be an integer (got {_describe(value)})")
        return value
    if annotation is bool:
        if not isinstance(value, bool):
            raise ScenarioError(path, f"must be true or false (got {_describe(value)})")
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise ScenarioError(path, f"must be a string (got {_describe(value)})")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ScenarioError(path, f"must be an array (got {_describe(value)})")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ScenarioError(path, f"must have exactly {len(args)} entries (got {len(value)})")
        return tuple(
            _convert(v, a, f"{path}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if origin in (dict, Mapping):
        if not isinstance(value, Mapping):
            raise ScenarioError(path, f"must be a table (got {_describe(value)})")
        return types.MappingProxyType(
            {str(k): _convert(v, args[1], f"{path}.{k}") for k, v in value.items()}
        )
    if dataclasses.is_dataclass(annotation) and isinstance(annotation, type):
        return from_mapping(annotation, value, path)
    raise TypeError(f"unsupported annotation {annotation!r} at {path}")  # pragma: no cover


def from_mapping(cls: type[T], data: object, path: str = "") -> T:
    """Build the frozen dataclass ``cls`` from plain data, validating everything.

    Parameters
    ----------
    cls
        A dataclass type whose annotations drive the conversion.
    data
        A mapping (typically parsed TOML).
    path
        Dotted path of ``data`` inside the scenario, used in error messages.

    Raises
    ------
    ScenarioError
        On an unknown key, a missing field, a wrong type or shape, a non-finite number
        or a range violation; the message names the field and what is allowed.
    """
    kwargs = field_values(cls, data, path)
    try:
        return cls(**kwargs)
    except ScenarioError as error:
        raise error.within(path) if path else error from None


def field_values(cls: type[Any], data: object, path: str = "") -> dict[str, Any]:
    """The fields of ``data`` converted to the types of dataclass ``cls``, unchecked.

    What :func:`from_mapping` passes to ``cls``: the given fields only (absent ones
    keep their defaults), each converted and type-checked, without the range checks
    of ``cls.__post_init__``.

    Raises
    ------
    ScenarioError
        On an unknown key, a missing required field, a wrong type or shape or a
        non-finite number.
    """
    if not isinstance(data, Mapping):
        raise ScenarioError(path, f"must be a table (got {_describe(data)})")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"{path}.{unknown[0]}" if path else unknown[0]
        raise ScenarioError(where, f"unknown key; allowed keys here: {', '.join(sorted(fields))}")
    kwargs: dict[str, Any] = {}
    for name, field in fields.items():
        sub = f"{path}.{name}" if path else name
        if name not in data:
            no_default = (
                field.default is dataclasses.MISSING
                and field.default_factory is dataclasses.MISSING
            )
            if no_default:
                raise ScenarioError(sub, "missing required field")
            continue
        kwargs[name] = _convert(data[name], hints[name], sub)
    return kwargs


def to_plain(obj: object) -> Any:
    """Convert a (nested) dataclass back to plain TOML/JSON-compatible data."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): to_plain(v) for k, v in obj.items()}
    if isinstance(obj, tuple | list):
        return [to_plain(v) for v in obj]
    return obj


def check(condition: bool, field: str, message: str, related: tuple[str, ...] = ()) -> None:
    """Raise :class:`ScenarioError` for ``field`` unless ``condition`` holds.

    ``related`` names the other fields of the same table that a check across fields
    involves (see :attr:`ScenarioError.related`); a ``__post_init__`` runs its checks of
    single values first and those across fields last.
    """
    if not condition:
        raise ScenarioError(field, message, related)


def options_of(component: object) -> dict[str, Any]:
    """The ``options`` dataclass of a built backend or estimator as plain data.

    ``{}`` for a component without one (e.g. a custom backend given as a factory).
    """
    options = getattr(component, "options", None)
    if dataclasses.is_dataclass(options) and not isinstance(options, type):
        plain: dict[str, Any] = to_plain(options)
        return plain
    return {}
