"""End-to-end guidance metrics: what a person following the per-frame decisions experiences.

Conventions (the same as :mod:`clearway.metrics.navigation`): the positive class is *safe*;
a decision is *safe* when its action is in :data:`~clearway.metrics.navigation.SAFE_ACTIONS`
(go on: forward, caution, a slight step aside), *unsafe* otherwise (turn, stop). Times are
seconds on the frame clock (``Frame.timestamp``).

* ``false_safe_rate`` = FP / (FP + TN): labelled-unsafe frames called safe (the dangerous error);
  ``false_unsafe_rate`` = FN / (FN + TP). Frames labelled ``unsure`` are excluded and counted.
* ``direction_agreement``: over labelled frames with a free side, the share whose decision goes
  that way: ``ahead`` <-> a safe action, ``left`` <-> turn/slight left, ``right`` <-> turn/slight
  right, ``none`` <-> stop.
* ``changes_per_10s``: action changes between consecutive decided frames per 10 s of clip.
* ``spoken_per_min``: spoken messages per minute of clip.
* ``warning_delay``: per unsafe *episode* (a run of consecutive unsafe labels; an ``unsure`` label
  neither starts nor ends one), the time from the episode's first unsafe label to the first unsafe
  decision at or after it, up to the episode's end; ``None`` = missed (never warned).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError
from ..serialise import jsonable
from ..types import Action
from .navigation import SAFE_ACTIONS, Confusion, false_safe_rate, false_unsafe_rate

FREE_SIDES = ("ahead", "left", "right", "none")

_SIDE_ACTIONS = {
    "left": frozenset({Action.TURN_LEFT, Action.SLIGHT_LEFT}),
    "right": frozenset({Action.TURN_RIGHT, Action.SLIGHT_RIGHT}),
    "none": frozenset({Action.STOP}),
}


def side_agrees(free_side: str, action: Action | str) -> bool:
    """Whether a decision's action goes towards the labelled free side (see module doc)."""
    a = Action(action)
    if free_side == "ahead":
        return a in SAFE_ACTIONS
    if free_side not in _SIDE_ACTIONS:
        raise InputError(f"unknown free side {free_side!r}; expected one of {', '.join(FREE_SIDES)}")
    return a in _SIDE_ACTIONS[free_side]


def clip_duration(timestamps: Sequence[float]) -> float:
    """Span of a clip in seconds: last - first timestamp plus one median frame interval (NaN for < 2 frames)."""
    t = np.sort(np.asarray(timestamps, np.float64))
    if t.size < 2:
        return math.nan
    return float(t[-1] - t[0] + np.median(np.diff(t)))


def decision_changes(actions: Sequence[Action | str]) -> int:
    """Number of times the action differs from the previous frame's."""
    acts = [Action(a) for a in actions]
    return sum(a != b for a, b in itertools.pairwise(acts))


def changes_per_10s(timestamps: Sequence[float], actions: Sequence[Action | str]) -> float:
    """Decision changes per 10 s of clip (NaN when the clip has no duration)."""
    if len(timestamps) != len(actions):
        raise InputError(f"{len(timestamps)} timestamps for {len(actions)} decisions")
    d = clip_duration(timestamps)
    return decision_changes(actions) * 10.0 / d if d and d > 0 else math.nan


def per_minute(count: int, duration_s: float) -> float:
    """``count`` events over ``duration_s`` seconds as a rate per minute (NaN for no duration)."""
    return count * 60.0 / duration_s if duration_s and duration_s > 0 else math.nan


@dataclass(frozen=True)
class Episode:
    """One run of unsafe labels: ``start_s`` / ``end_s`` of its first and last unsafe label, and the
    delay to the first unsafe decision (``None`` = no warning inside the episode)."""

    start_s: float
    end_s: float
    delay_s: float | None


def unsafe_episodes(label_times: Sequence[float], label_unsafe: Sequence[bool | None]) -> list[tuple[float, float]]:
    """``(start, end)`` of each run of unsafe labels (``None`` = unsure: skipped, does not break a run)."""
    order = np.argsort(np.asarray(label_times, np.float64), kind="stable")
    out: list[tuple[float, float]] = []
    start = end = None
    for i in order:
        u, t = label_unsafe[i], float(label_times[i])
        if u is None:
            continue
        if u:
            start = t if start is None else start
            end = t
        elif start is not None:
            out.append((start, end))
            start = end = None
    if start is not None:
        out.append((start, end))
    return out


def warning_delays(label_times: Sequence[float], label_unsafe: Sequence[bool | None],
                   decision_times: Sequence[float], decision_unsafe: Sequence[bool],
                   grace_s: float = 0.0) -> list[Episode]:
    """Per unsafe episode, the delay from its first unsafe label to the first unsafe decision
    at or after it and no later than the episode's last label + ``grace_s`` (see module doc)."""
    dt = np.asarray(decision_times, np.float64)
    du = np.asarray(decision_unsafe, bool)
    if dt.shape != du.shape:
        raise InputError(f"{len(dt)} decision times for {len(du)} decisions")
    out = []
    for start, end in unsafe_episodes(label_times, label_unsafe):
        hit = np.flatnonzero(du & (dt >= start - 1e-9) & (dt <= end + grace_s + 1e-9))
        out.append(Episode(start, end, float(dt[hit].min() - start) if hit.size else None))
    return out


@dataclass(frozen=True)
class GuidanceScores:
    """Guidance metrics of one labelled clip or image set (rates are fractions; NaN when undefined)."""

    frames: int
    excluded_unsure: int
    false_safe_rate: float
    false_unsafe_rate: float
    confusion: Confusion
    direction_agreement: float
    direction_frames: int
    changes_per_10s: float
    spoken_messages: int
    spoken_per_min: float
    duration_s: float
    episodes: int
    missed_episodes: int
    mean_delay_s: float
    max_delay_s: float

    def to_dict(self) -> dict[str, object]:
        d = asdict(self)
        return jsonable(d)


def guidance_scores(label_unsafe: Sequence[bool | None], label_sides: Sequence[str | None],
                    label_actions: Sequence[Action | str], label_times: Sequence[float] | None = None,
                    all_times: Sequence[float] | None = None, all_actions: Sequence[Action | str] | None = None,
                    spoken: int = 0) -> GuidanceScores:
    """Score the decisions at labelled frames (``label_actions``) against the labels and the whole
    decision sequence (``all_times`` / ``all_actions``, default: the labelled frames) for stability,
    speech rate and warning delay. ``label_unsafe`` entries of ``None`` are ``unsure``: excluded.
    ``label_sides`` entries of ``None`` (or ``unsure``) are left out of direction agreement."""
    n = len(label_unsafe)
    if not len(label_sides) == len(label_actions) == n:
        raise InputError(f"{n} labels, {len(label_sides)} free sides and {len(label_actions)} decisions")
    acts = [Action(a) for a in label_actions]
    keep = [i for i in range(n) if label_unsafe[i] is not None]
    pred_safe = [acts[i] in SAFE_ACTIONS for i in keep]
    actual_safe = [not label_unsafe[i] for i in keep]
    c = Confusion.of(pred_safe, actual_safe)
    dir_idx = [i for i in keep if label_sides[i] in FREE_SIDES]
    agree = sum(side_agrees(label_sides[i], acts[i]) for i in dir_idx)
    times = list(all_times) if all_times is not None else (list(label_times) if label_times is not None else [])
    actions_all = list(all_actions) if all_actions is not None else acts
    if times and len(times) != len(actions_all):
        raise InputError(f"{len(times)} timestamps for {len(actions_all)} decisions")
    duration = clip_duration(times) if times else math.nan
    cps = changes_per_10s(times, actions_all) if times else math.nan
    episodes: list[Episode] = []
    if label_times is not None and times:
        unsafe_all = [Action(a) not in SAFE_ACTIONS for a in actions_all]
        episodes = warning_delays(label_times, label_unsafe, times, unsafe_all)
    delays = [e.delay_s for e in episodes if e.delay_s is not None]
    return GuidanceScores(
        frames=len(keep), excluded_unsure=n - len(keep),
        false_safe_rate=false_safe_rate(c), false_unsafe_rate=false_unsafe_rate(c), confusion=c,
        direction_agreement=agree / len(dir_idx) if dir_idx else math.nan, direction_frames=len(dir_idx),
        changes_per_10s=cps, spoken_messages=int(spoken), spoken_per_min=per_minute(spoken, duration),
        duration_s=duration, episodes=len(episodes), missed_episodes=len(episodes) - len(delays),
        mean_delay_s=float(np.mean(delays)) if delays else math.nan,
        max_delay_s=float(np.max(delays)) if delays else math.nan)
