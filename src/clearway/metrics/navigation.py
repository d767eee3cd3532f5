"""Navigation decision metrics of seed 003 (eq. 4.1-4.3).

Per frame the decision is *safe* (go on) or *unsafe* (stop / turn away), and the label says
whether going on was actually safe. **The positive class is "safe"**, which is the only reading
under which seed 003's formulas mean what their names say:

* TP: predicted safe, actually safe.      * FP: predicted safe, actually unsafe (a *false safe*).
* TN: predicted unsafe, actually unsafe.  * FN: predicted unsafe, actually safe (a *false unsafe*).

``accuracy = (TP + TN) / (TP + TN + FP + FN)`` (4.1), ``FSR = FP / (FP + TN)`` (4.2: the share of
unsafe frames called safe, the dangerous error) and ``FUR = FN / (FN + TP)`` (4.3: the share of
safe frames called unsafe, the annoying error). Rates are fractions in ``[0, 1]`` (the seed prints
them x 100 %); a rate whose denominator is 0 is ``NaN``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError
from ..serialise import jsonable
from ..types import Action

DIRECTIONS = ("forward", "turn_left", "turn_right", "stop")
"""The direction vocabulary of the navigation label format."""

SAFE_ACTIONS = frozenset({Action.FORWARD, Action.CAUTION, Action.SLIGHT_LEFT, Action.SLIGHT_RIGHT})
"""Actions counted as a *safe* (go-on) prediction by default: the carrier keeps going (a slight step
aside is advice while the path stays clear); ``turn_*`` and ``stop`` are *unsafe* (path blocked)."""

_DIRECTION_OF = {
    Action.FORWARD: "forward",
    Action.CAUTION: "forward",
    Action.SLIGHT_LEFT: "forward",
    Action.TURN_LEFT: "turn_left",
    Action.SLIGHT_RIGHT: "forward",
    Action.TURN_RIGHT: "turn_right",
    Action.STOP: "stop",
}


def action_is_safe(action: Action | str, safe_actions: Iterable[Action] = SAFE_ACTIONS) -> bool:
    """Whether a decision's action counts as a *safe* (go-on) prediction."""
    return Action(action) in {Action(a) for a in safe_actions}


def action_direction(action: Action | str) -> str:
    """Map an :class:`Action` onto the label vocabulary (``slight_left`` -> ``turn_left``, ...)."""
    return _DIRECTION_OF[Action(action)]


@dataclass(frozen=True)
class Confusion:
    """Counts of the safe/unsafe confusion matrix (positive class = safe)."""

    tp: int
    fp: int
    tn: int
    fn: int

    @classmethod
    def of(cls, predicted_safe: Sequence[bool], actual_safe: Sequence[bool]) -> Confusion:
        p = np.asarray(predicted_safe, dtype=bool).reshape(-1)
        a = np.asarray(actual_safe, dtype=bool).reshape(-1)
        if p.shape != a.shape:
            raise InputError(f"{len(p)} predictions for {len(a)} labels")
        return cls(tp=int((p & a).sum()), fp=int((p & ~a).sum()), tn=int((~p & ~a).sum()), fn=int((~p & a).sum()))

    @property
    def n(self) -> int:
        return self.tp + self.fp + self.tn + self.fn

    def __add__(self, other: Confusion) -> Confusion:
        return Confusion(self.tp + other.tp, self.fp + other.fp, self.tn + other.tn, self.fn + other.fn)


def _ratio(num: int, den: int) -> float:
    return num / den if den else math.nan


def accuracy(c: Confusion) -> float:
    """Seed 003 eq. 4.1: ``(TP + TN) / (TP + TN + FP + FN)``."""
    return _ratio(c.tp + c.tn, c.n)


def false_safe_rate(c: Confusion) -> float:
    """Seed 003 eq. 4.2: ``FP / (FP + TN)``, the fraction of unsafe frames predicted safe."""
    return _ratio(c.fp, c.fp + c.tn)


def false_unsafe_rate(c: Confusion) -> float:
    """Seed 003 eq. 4.3: ``FN / (FN + TP)``, the fraction of safe frames predicted unsafe."""
    return _ratio(c.fn, c.fn + c.tp)


@dataclass(frozen=True)
class NavigationScores:
    """Navigation metrics of one set of frames (rates are fractions, ``NaN`` when undefined)."""

    n: int
    accuracy: float
    false_safe_rate: float
    false_unsafe_rate: float
    confusion: Confusion
    direction_accuracy: float | None = None

    def to_dict(self) -> dict[str, object]:
        d = asdict(self)
        return jsonable(d)


def direction_accuracy(predicted: Sequence[str], expected: Sequence[str]) -> float:
    """Fraction of frames whose predicted direction equals the labelled one."""
    if len(predicted) != len(expected):
        raise InputError(f"{len(predicted)} predicted directions for {len(expected)} labels")
    for d in (*predicted, *expected):
        if d not in DIRECTIONS:
            raise InputError(f"unknown direction {d!r}; expected one of {', '.join(DIRECTIONS)}")
    return _ratio(sum(p == e for p, e in zip(predicted, expected)), len(expected))


def navigation_scores(predicted_safe: Sequence[bool], actual_safe: Sequence[bool],
                      predicted_direction: Sequence[str] | None = None,
                      expected_direction: Sequence[str] | None = None) -> NavigationScores:
    """Accuracy, FSR and FUR (and optionally direction accuracy) of per-frame safe/unsafe decisions."""
    c = Confusion.of(predicted_safe, actual_safe)
    dir_acc = None
    if predicted_direction is not None and expected_direction is not None:
        dir_acc = direction_accuracy(predicted_direction, expected_direction)
    return NavigationScores(c.n, accuracy(c), false_safe_rate(c), false_unsafe_rate(c), c, dir_acc)
