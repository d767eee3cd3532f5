"""Seeded train/val/test split that keeps near-duplicates in one split.

Group key of an image name (its stem):

1. Roboflow augmented copies share the prefix before ``_<ext>.rf.<hash>`` (``0002_png.rf.19d5...`` ->
   ``0002``); our own collision suffix ``__N`` is dropped too.
2. With ``block > 1``, names ending in a frame number are numbered video frames: consecutive frames of
   one prefix (sorted by number) are grouped ``block`` at a time, so neighbouring frames never straddle
   train and val.

Groups are shuffled with ``random.Random(seed)`` and each goes to the split furthest below its target
image count, so the split sizes follow the ratios as closely as whole groups allow.
"""

from __future__ import annotations

import random
import re
from collections.abc import Iterable, Sequence

from ..errors import InputError

_ROBOFLOW = re.compile(r"^(?P<src>.+?)_(?:png|jpe?g|bmp|webp|tiff?)\.rf\.[0-9a-fA-F]+$")
_COLLISION = re.compile(r"__\d+$")
_FRAME = re.compile(r"^(?P<prefix>.*?)(?P<num>\d+)$")


def source_key(stem: str) -> str:
    """The source frame an image name comes from (rule 1 of the module docstring)."""
    stem = _COLLISION.sub("", stem)
    m = _ROBOFLOW.match(stem)
    return m.group("src") if m else stem


def group_keys(stems: Sequence[str], block: int = 1) -> list[str]:
    """One group key per stem (rules 1 and 2)."""
    if block < 1:
        raise InputError(f"split block must be >= 1, got {block}")
    keys = [source_key(s) for s in stems]
    if block == 1:
        return keys
    by_prefix: dict[str, list[tuple[int, str]]] = {}
    for k in set(keys):
        m = _FRAME.match(k)
        if m:
            by_prefix.setdefault(m.group("prefix"), []).append((int(m.group("num")), k))
    remap: dict[str, str] = {}
    for prefix, frames in by_prefix.items():
        for i, (_, k) in enumerate(sorted(frames)):
            remap[k] = f"{prefix}#block{i // block}"
    return [remap.get(k, k) for k in keys]


def parse_ratios(text: str | Iterable[float]) -> tuple[float, float, float]:
    """``"80/10/10"``, ``"0.8,0.1,0.1"`` or three numbers -> fractions summing to 1."""
    if isinstance(text, str):
        parts = [p for p in re.split(r"[/,:\s]+", text.strip()) if p]
    else:
        parts = list(text)
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"split ratios '{text}' must be three numbers like 80/10/10") from None
    if len(vals) == 2:
        vals.append(0.0)
    if len(vals) != 3 or any(v < 0 for v in vals) or sum(vals) <= 0 or vals[0] == 0:
        raise InputError(f"split ratios '{text}' must be three non-negative numbers with train > 0")
    total = sum(vals)
    return vals[0] / total, vals[1] / total, vals[2] / total


def grouped_split(stems: Sequence[str], ratios: tuple[float, float, float] = (0.8, 0.1, 0.1), seed: int = 0,
                  block: int = 1) -> list[str]:
    """Split name (``train``/``val``/``test``) for each stem, whole groups at a time (see the module doc)."""
    keys = group_keys(stems, block)
    groups: dict[str, list[int]] = {}
    for i, k in enumerate(keys):
        groups.setdefault(k, []).append(i)
    order = sorted(groups)
    random.Random(seed).shuffle(order)
    names = ("train", "val", "test")
    target = [r * len(stems) for r in ratios]
    count = [0.0, 0.0, 0.0]
    out = [""] * len(stems)
    for k in order:
        members = groups[k]
        # the split furthest below its target (relative), ties to the earlier split; empty ratios never
        deficit = [(target[j] - count[j]) / target[j] if target[j] > 0 else -1e9 for j in range(3)]
        j = max(range(3), key=lambda j: (deficit[j], -j))
        count[j] += len(members)
        for i in members:
            out[i] = names[j]
    return out


def leaked_groups(assignment: dict[str, str], block: int = 1) -> dict[str, set[str]]:
    """Groups (key -> splits) whose images lie in more than one split: a leak from train into val/test."""
    stems = [n.rsplit(".", 1)[0] for n in assignment]
    keys = group_keys(stems, block)
    seen: dict[str, set[str]] = {}
    for k, split in zip(keys, assignment.values()):
        seen.setdefault(k, set()).add(split)
    return {k: v for k, v in seen.items() if len(v) > 1}
