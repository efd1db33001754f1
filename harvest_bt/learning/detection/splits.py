"""Train/validation/test splits of a labelled photo set by *group* — the parent photograph a crop was
cut from — so that no fruit is in two splits (docs/design.md §12).

Crops cut from one photograph with overlap show the same fruit twice: split by crop and the test
split holds fruit the model was trained on. A split file names the groups of each split and how a
frame's group is read off its file name::

    {"group_pattern": "^(DSC_\\\\d+)_",            # a regex: group 1 of the match is the group
     "splits": {"train": ["DSC_1042", …], "val": […], "test": […]},
     "seed": 0, "made_from": "…", "frames": {"train": 106, …}, "fruits": {…}}

:func:`make_split` draws one (seeded, groups shuffled, each split filled to its share of frames);
:func:`select` keeps a dataset's frames of one split and refuses frames whose group the file does
not name, so a split never silently drops or adds frames. ``--split FILE:NAME`` on the detector's
commands takes one.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from harvest_bt.outputs import write_atomic

from .coco import CocoError, CocoSet


@dataclass(frozen=True)
class Split:
    """A read split file: the regex that reads a frame's group, and each split's groups."""

    path: Path
    group_pattern: str
    splits: dict[str, frozenset[str]]

    def group_of(self, name: str) -> str | None:
        found = re.search(self.group_pattern, Path(name).name)
        return found.group(1) if found else None

    def split_of(self, name: str) -> str | None:
        group = self.group_of(name)
        return next((split for split, groups in self.splits.items() if group in groups), None)


def load_split(path: str | Path) -> Split:
    """Read a split file; one-line CocoError for a file that is not one (no such file, not JSON, no
    usable pattern, a group in two splits)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CocoError(f"{path}: no such split file") from None
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise CocoError(f"{path}: not a split file ({e})") from None
    pattern, splits = (data.get("group_pattern"), data.get("splits")) if isinstance(data, dict) else (None, None)
    if not isinstance(pattern, str) or not isinstance(splits, dict) or not splits:
        raise CocoError(f"{path}: a split file needs 'group_pattern' (a regex) and 'splits' {{name: [groups]}}")
    try:
        if re.compile(pattern).groups < 1:
            raise CocoError(f"{path}: group_pattern {pattern!r} has no group ( … ) to read the group from")
    except re.error as e:
        raise CocoError(f"{path}: group_pattern {pattern!r} is not a regex ({e})") from None
    seen: dict[str, str] = {}
    for name, groups in splits.items():
        if not isinstance(groups, list) or not all(isinstance(g, str) for g in groups):
            raise CocoError(f"{path}: split {name!r} must be a list of group names")
        for g in groups:
            if g in seen:
                raise CocoError(f"{path}: group {g!r} is in splits {seen[g]!r} and {name!r}")
            seen[g] = name
    return Split(path, pattern, {name: frozenset(groups) for name, groups in splits.items()})


def parse_split_option(text: str) -> tuple[Path, str]:
    """``FILE:NAME`` (``--split``) → (file, split name); a ValueError when it is not that form."""
    file, sep, name = str(text).rpartition(":")
    if not sep or not file or not name:
        raise ValueError(f"--split: expected FILE:NAME (e.g. splits.json:val), got {text!r}")
    return Path(file), name


def select(data: CocoSet, split: Split, name: str) -> CocoSet:
    """The frames of ``data`` in split ``name``. A frame whose group no split names is a CocoError
    (the split file was made for another set), as is a split the file does not have."""
    if name not in split.splits:
        raise CocoError(f"{split.path}: no split {name!r} (it has {', '.join(sorted(split.splits))})")
    unknown = [im.path.name for im in data.images if split.split_of(im.path.name) is None]
    if unknown:
        raise CocoError(f"{split.path}: {len(unknown)} frame(s) of {data.path} are in no split (e.g. {unknown[0]!r}): "
                        "the split file was made for another set")
    kept = [im for im in data.images if split.split_of(im.path.name) == name]
    return replace(data, images=kept)


def make_split(data: CocoSet, group_pattern: str, shares: dict[str, float], seed: int = 0) -> dict[str, Any]:
    """A split file's content for ``data``: its groups shuffled by ``seed`` and dealt to the splits in
    the order given, each taking groups until it holds its share of the frames (the last takes the
    rest). One-line CocoError for a frame the pattern does not match."""
    probe = Split(data.path, group_pattern, {})
    frames: dict[str, int] = {}
    fruits: dict[str, int] = {}
    for im in data.images:
        group = probe.group_of(im.path.name)
        if group is None:
            raise CocoError(f"{data.path}: frame {im.path.name!r} does not match group_pattern {group_pattern!r}")
        frames[group] = frames.get(group, 0) + 1
        fruits[group] = fruits.get(group, 0) + len(im.annotations)
    groups = sorted(frames)
    order = [groups[i] for i in np.random.default_rng(seed).permutation(len(groups))]
    total = sum(frames.values())
    names = list(shares)
    dealt: dict[str, list[str]] = {n: [] for n in names}
    k = 0
    for n in names[:-1]:
        target = shares[n] / sum(shares.values()) * total
        while k < len(order) and sum(frames[g] for g in dealt[n]) < target:
            dealt[n].append(order[k])
            k += 1
    dealt[names[-1]] = order[k:]
    return {"group_pattern": group_pattern, "seed": seed, "shares": shares, "made_from": data.path.name,
            "splits": {n: sorted(g) for n, g in dealt.items()},
            "groups": {n: len(g) for n, g in dealt.items()},
            "frames": {n: sum(frames[g] for g in dealt[n]) for n in names},
            "fruits": {n: sum(fruits[g] for g in dealt[n]) for n in names}}


def write_split(path: str | Path, content: dict[str, Any]) -> None:
    write_atomic(Path(path), json.dumps(content, indent=1) + "\n")
