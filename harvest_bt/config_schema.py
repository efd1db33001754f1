"""Driver-profile configs checked against a schema before anything starts (docs/design.md §6).

A backend declares the ``config`` it takes as a :class:`Section`: each key a
:class:`~harvest_bt.tree.spec.ParamInfo` (type, range, choices, finite floats — the tree parameters'
own rules, checked by the same :func:`~harvest_bt.tree.values.check_value`), a nested
:class:`Section`, or :class:`Variants` (a mapping whose ``type`` picks its section, as
``detector: {type: learned, ...}``). :func:`check_config` lists every problem, one line each, with
the key's path (``config.detector.dropout = 1.5 is above the maximum 1.0``) and a did-you-mean for a
misspelt key. A section that is ``open`` lets keys through that it does not list (options another
component checks, e.g. the layout generator's).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Union

from harvest_bt.tree.errors import did_you_mean
from harvest_bt.tree.spec import ParamInfo
from harvest_bt.tree.values import check_value, describe


@dataclass(frozen=True)
class Section:
    """A mapping of known keys; ``open``: other keys pass; ``nullable``: ``null`` stands for empty."""

    fields: Mapping[str, Spec] = field(default_factory=dict)
    open: bool = False
    nullable: bool = True


@dataclass(frozen=True)
class Variants:
    """A mapping whose ``key`` entry names one of ``options`` (``default`` when absent)."""

    options: Mapping[str, Section]
    default: str
    key: str = "type"
    nullable: bool = True


Spec = Union[ParamInfo, Section, Variants]


def value(data_type: Any, minimum: float | None = None, maximum: float | None = None,
          choices: tuple[Any, ...] | None = None, description: str = "") -> ParamInfo:
    """An optional config value (the backend has its default)."""
    return ParamInfo(data_type, required=False, description=description, minimum=minimum, maximum=maximum,
                     choices=choices)


def check_config(config: Any, spec: Spec, path: str = "config") -> list[str]:
    """Every problem of ``config`` against ``spec``, one line each (empty: it fits)."""
    if isinstance(spec, ParamInfo):
        problem, _ = check_value(spec, config)
        return [] if problem is None else [f"{path} {problem}"]
    if config is None and spec.nullable:
        return []
    if not isinstance(config, Mapping):
        return [f"{path} must be a mapping, got {describe(config)}"]
    if isinstance(spec, Variants):
        kind = config.get(spec.key, spec.default)
        section = spec.options.get(kind) if isinstance(kind, str) else None
        if section is None:
            names = list(spec.options)
            hint = did_you_mean(kind, names) if isinstance(kind, str) else ""
            return [f"{path}.{spec.key} = {kind!r} is not one of {', '.join(map(repr, names))}{hint}"]
        fields = {spec.key: value(str), **section.fields}
        return check_config(config, Section(fields, section.open), path)
    problems = []
    for key, item in config.items():
        sub = spec.fields.get(key)
        if sub is None:
            if not spec.open:
                known = [str(k) for k in spec.fields]
                hint = did_you_mean(str(key), known) or f" (known: {', '.join(known) or 'none'})"
                problems.append(f"{path}: unknown key {key!r}{hint}")
            continue
        problems += check_config(item, sub, f"{path}.{key}")
    return problems


def require(config: Any, spec: Spec, what: str) -> None:
    """A one-line ValueError (``what: problem; problem``) unless ``config`` fits ``spec``: a backend's
    own guard, for callers that build it without a profile."""
    problems = check_config(config, spec)
    if problems:
        raise ValueError(f"{what}: " + "; ".join(problems))
