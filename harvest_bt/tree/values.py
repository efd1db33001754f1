"""Parameter values against their declarations: type checks, coercion and one-line descriptions.

A YAML value is checked against a :class:`~harvest_bt.tree.spec.ParamInfo` (type, range, choices)
before any node is built; the messages quote the offending value the way the loader reports it.
"""

from __future__ import annotations

import math
import types
import typing
from typing import Any

from .errors import did_you_mean
from .spec import ParamInfo


def type_name(value: Any) -> str:
    """The YAML-ish name of a value's type: null, mapping, list, int, str, …"""
    if value is None:
        return "null"
    if isinstance(value, dict):
        return "mapping"
    if isinstance(value, (list, tuple)):
        return "list"
    return type(value).__name__


def describe(value: Any) -> str:
    """``str 'five'``, ``int 3``, ``null``: a value as quoted in messages."""
    if value is None:
        return "null"
    text = repr(value)
    return f"{type_name(value)} {text if len(text) <= 40 else text[:37] + '...'}"


def _options(data_type: Any) -> tuple[Any, ...] | None:
    """The alternatives of a tuple of types or a union, else None."""
    if isinstance(data_type, tuple):
        return data_type
    if typing.get_origin(data_type) in (typing.Union, types.UnionType):
        return typing.get_args(data_type)
    return None


def _type_label(data_type: Any) -> str:
    """``int``, ``int or float``, ``list of str``: a ParamInfo data_type as said in messages."""
    options = _options(data_type)
    if options is not None:
        return " or ".join(_type_label(t) for t in options)
    if data_type is Any:
        return "any value"
    if data_type is type(None):
        return "null"
    origin, args = typing.get_origin(data_type) or data_type, typing.get_args(data_type)
    if origin is tuple and args and args[-1] is not Ellipsis:
        return f"list of {len(args)} ({', '.join(_type_label(t) for t in args)})"
    if origin in (list, tuple):
        return f"list of {_type_label(args[0])}" if args else "list"
    if origin is dict:
        return "mapping"
    return getattr(origin, "__name__", str(origin))


def _coerce(value: Any, data_type: Any, strict: bool = False) -> tuple[bool, Any]:
    """Whether ``value`` fits ``data_type``, and the value converted (int → float, list → tuple).

    YAML typing is strict: an int parameter takes an int only (a bool is no int); a float takes an
    int or a float. ``strict`` forbids the conversions (used to prefer exact matches in unions).
    """
    options = _options(data_type)
    if options is not None:
        for exact in (True, False):
            for option in options:
                ok, converted = _coerce(value, option, exact)
                if ok:
                    return True, converted
        return False, value
    if data_type is Any:
        return True, value
    if data_type is type(None):
        return value is None, value
    origin, args = typing.get_origin(data_type) or data_type, typing.get_args(data_type)
    if origin is bool:
        return isinstance(value, bool), value
    if origin is int:
        return isinstance(value, int) and not isinstance(value, bool), value
    if origin is float:
        if isinstance(value, int) and not isinstance(value, bool) and not strict:
            return True, float(value)
        return isinstance(value, float), value
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)) or (strict and not isinstance(value, origin)):
            return False, value
        if origin is tuple and args and args[-1] is not Ellipsis:   # tuple[int, str]: fixed length
            if len(value) != len(args):
                return False, value
            item_types = list(args)
        else:                                                        # list[X], tuple[X, ...], list
            item_types = [args[0] if args else Any] * len(value)
        items = []
        for item, item_type in zip(value, item_types):
            ok, converted = _coerce(item, item_type, strict)
            if not ok:
                return False, value
            items.append(converted)
        return True, origin(items)
    if not isinstance(origin, type):
        return True, value  # a typing construct the loader does not check (e.g. a Protocol)
    return isinstance(value, origin), value


def _all_finite(value: Any) -> bool:
    """False when ``value`` is, or a list or mapping holds, a NaN or infinite float."""
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, (list, tuple)):
        return all(_all_finite(v) for v in value)
    if isinstance(value, dict):
        return all(_all_finite(v) for v in value.values())
    return True


def check_value(info: ParamInfo, value: Any) -> tuple[str | None, Any]:
    """A problem with ``value`` for ``info`` (the text after "parameter 'x' "), and the converted value."""
    ok, value = _coerce(value, info.data_type)
    if not ok:
        return f"expects {_type_label(info.data_type)}, got {describe(value)}", value
    if info.finite and not _all_finite(value):
        return f"= {value!r} is not a finite number", value
    if info.choices is not None and value not in info.choices:
        hint = did_you_mean(value, [c for c in info.choices if isinstance(c, str)]) if isinstance(value, str) else ""
        return f"= {value!r} is not one of {', '.join(repr(c) for c in info.choices)}{hint}", value
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if info.minimum is not None and value < info.minimum:
            return f"= {value!r} is below the minimum {info.minimum!r}", value
        if info.maximum is not None and value > info.maximum:
            return f"= {value!r} is above the maximum {info.maximum!r}", value
    return None, value
