"""Typed, frozen configuration: YAML mappings checked into dataclasses.

Every stage's configuration is a tree of frozen :mod:`dataclasses`. A field states its type with an
annotation and its admissible range with :func:`param`; :func:`from_mapping` builds the tree from a
plain mapping (what ``yaml.safe_load`` gives) and stops at the first unknown key, wrong type or
out-of-range value with a :class:`ConfigError` naming the dotted key::

    collect.icub_tool.image_width: expected an integer >= 16, got 3

Supported annotations: ``int``, ``float``, ``bool``, ``str``, ``Literal[...]``, ``tuple[T, ...]``,
``tuple[T1, T2]``, ``dict[str, T]`` and nested config dataclasses.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from typing import Any, Literal, TypeVar, cast, get_args, get_origin

from mindseye.errors import ConfigError

__all__ = ["ConfigError", "check_folder_names", "check_known_keys", "config_keys", "from_mapping", "param", "to_mapping"]

T = TypeVar("T")


def param(
    default: Any, *, ge: float | None = None, gt: float | None = None, le: float | None = None, lt: float | None = None
) -> Any:
    """A dataclass field with a default and bounds (inclusive ``ge``/``le``, exclusive ``gt``/``lt``).

    Bounds apply to a number, or to each element of a tuple of numbers.
    """
    bounds = {k: v for k, v in (("ge", ge), ("gt", gt), ("le", le), ("lt", lt)) if v is not None}
    if isinstance(default, (list, dict, set)):
        raise TypeError("mutable defaults are not allowed in frozen configs; use a tuple")
    return dataclasses.field(default=default, metadata={"bounds": bounds})


_WORDS = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}
_SYMBOLS = {"ge": ">=", "gt": ">", "le": "<=", "lt": "<"}


def _describe(tp: Any, bounds: Mapping[str, float]) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        inner = _describe(args[0], bounds)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_plural(inner)}"
        return f"a list of {len(args)} {_plural(inner)}"
    if origin is dict:
        return f"a mapping of names to {_plural(_describe(get_args(tp)[1], bounds))}"
    if dataclasses.is_dataclass(tp):
        return "a mapping"
    text = _WORDS.get(tp, getattr(tp, "__name__", str(tp)))
    conds = [f"{_SYMBOLS[k]} {v:g}" for k, v in bounds.items()]
    return text + (" " + " and ".join(conds) if conds else "")


def _plural(text: str) -> str:
    for word, plural in (
        ("an integer", "integers"),
        ("a number", "numbers"),
        ("a string", "strings"),
        ("a mapping", "mappings"),
        ("true or false", "booleans"),
    ):
        if text.startswith(word):
            return plural + text[len(word) :]
    return text


def _fail(key: str, tp: Any, bounds: Mapping[str, float], value: Any) -> ConfigError:
    return ConfigError(key, f"expected {_describe(tp, bounds)}, got {value!r}")


def _in_bounds(x: float, bounds: Mapping[str, float]) -> bool:
    return all({"ge": x >= b, "gt": x > b, "le": x <= b, "lt": x < b}[k] for k, b in bounds.items())


def _convert(tp: Any, value: Any, key: str, bounds: Mapping[str, float]) -> Any:
    origin = get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:  # only `X | None` is used
        members = [a for a in get_args(tp) if a is not type(None)]
        return None if value is None else _convert(members[0], value, key, bounds)
    if origin is Literal:
        if value in get_args(tp) and isinstance(value, type(get_args(tp)[0])):
            return value
        raise _fail(key, tp, bounds, value)
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise _fail(key, tp, bounds, value)
        if len(args) == 2 and args[1] is Ellipsis:
            kinds = [args[0]] * len(value)
        elif len(args) == len(value):
            kinds = list(args)
        else:
            raise _fail(key, tp, bounds, value)
        return tuple(_convert(k, v, f"{key}[{i}]", bounds) for i, (k, v) in enumerate(zip(kinds, value)))
    if origin is dict:
        if not isinstance(value, Mapping):
            raise _fail(key, tp, bounds, value)
        ktp, vtp = get_args(tp)
        return {str(k): _convert(vtp, v, f"{key}.{k}", bounds) for k, v in value.items()}
    if dataclasses.is_dataclass(tp):
        if value is None:  # an empty section (every key commented out) keeps the defaults
            value = {}
        if not isinstance(value, Mapping):
            raise _fail(key, tp, bounds, value)
        return from_mapping(cast(type, tp), value, prefix=key)  # a config annotation: a class, not an instance
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise _fail(key, tp, bounds, value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(key, tp, bounds, value)
    elif tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _fail(key, tp, bounds, value)
        value = float(value)
    elif tp is str:
        if not isinstance(value, str):
            raise _fail(key, tp, bounds, value)
    else:
        raise TypeError(f"{key}: unsupported config annotation {tp!r}")
    if bounds and not _in_bounds(value, bounds):
        raise _fail(key, tp, bounds, value)
    return value


def check_known_keys(cls: type, data: Any, prefix: str = "") -> None:
    """Raise :class:`ConfigError` for the first key anywhere in ``data`` that ``cls`` does not have.

    Run before any value is checked, so that a misspelt key is reported as unknown rather than as
    whatever its misplaced value happens to violate.
    """
    if not isinstance(data, Mapping) or not dataclasses.is_dataclass(cls):
        return
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls)}
    dotted = (prefix + ".") if prefix else ""
    for name, value in data.items():
        if name not in fields:
            known = ", ".join(sorted(fields))
            raise ConfigError(f"{dotted}{name}", f"unknown key (expected one of: {known})")
        tp = hints[name]
        if get_origin(tp) is typing.Union or get_origin(tp) is types.UnionType:
            tp = next(a for a in get_args(tp) if a is not type(None))
        if dataclasses.is_dataclass(tp):
            check_known_keys(cast(type, tp), value, dotted + name)  # an annotation: a class, not an instance
        elif get_origin(tp) is dict and isinstance(value, Mapping) and dataclasses.is_dataclass(get_args(tp)[1]):
            for k, v in value.items():
                check_known_keys(get_args(tp)[1], v, f"{dotted}{name}.{k}")


def check_folder_names(field: str, names: Any) -> None:
    """Names a stage joins to ``data_dir`` must be plain folder names, so that no path from a config
    (or a dataset) reaches outside ``data_dir``; raises ValueError worded for :func:`from_mapping`."""
    for name in (names,) if isinstance(names, str) else names:
        if not name or name in (".", "..") or "/" in name or "\\" in name or name.startswith("~"):
            raise ValueError(f"{field}: {name!r} is not a plain folder name under data_dir")


def from_mapping(cls: type[T], data: Mapping[str, Any] | None, prefix: str = "") -> T:
    """Build the frozen dataclass ``cls`` from ``data``; absent keys keep their defaults.

    Unknown keys anywhere in the tree are reported first (:func:`check_known_keys`).
    """
    if not prefix:
        check_known_keys(cls, data)
    data = {} if data is None else data
    if not isinstance(data, Mapping):
        raise ConfigError(prefix, f"expected a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    dotted = (prefix + ".") if prefix else ""
    for name in data:
        if name not in fields:
            known = ", ".join(sorted(fields))
            raise ConfigError(f"{dotted}{name}", f"unknown key (expected one of: {known})")
    kwargs = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], dotted + name, f.metadata.get("bounds", {}))
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(dotted + name, "missing required key")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except ValueError as exc:  # a cross-field check in __post_init__, worded "field[.sub]: problem"
        head, _, rest = str(exc).partition(": ")
        if head.split(".")[0] in fields and rest:
            raise ConfigError(dotted + head, rest) from None
        raise ConfigError(prefix, str(exc)) from None


def config_keys(obj: Any, prefix: str = "") -> list[tuple[str, str, Any]]:
    """Every key of the config tree ``obj`` (an instance, e.g. ``PipelineConfig()``): its dotted name,
    what it takes (type and range, as an error would word it) and its value there (the default)."""
    out: list[tuple[str, str, Any]] = []
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value, key = getattr(obj, f.name), prefix + f.name
        if dataclasses.is_dataclass(value):
            out += config_keys(value, key + ".")
        elif isinstance(value, dict) and value and all(dataclasses.is_dataclass(v) for v in value.values()):
            for name, v in value.items():
                out += config_keys(v, f"{key}.{name}.")
        else:
            out.append((key, _describe(hints[f.name], f.metadata.get("bounds", {})), to_mapping(value)))
    return out


def to_mapping(obj: Any) -> Any:
    """The plain-data form of a config tree (tuples become lists), for writing YAML."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_mapping(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [to_mapping(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_mapping(v) for k, v in obj.items()}
    return obj
