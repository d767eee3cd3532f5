"""The decision engine: one navigation decision per frame (seed 002 §3.5, Stage 5).

``decide`` is pure: it takes the frame's spatial facts and returns a
:class:`~clearway.types.Decision`; it never raises on unknown tiers, missing depth,
empty scenes or unknown classes. Rules, highest priority first (first match wins;
the reasons of lower rules that also fired are kept as ``"also: ..."``):

====  =====================  ===========================================  =============  ===========
 #    rule                   when                                         action         severity
====  =====================  ===========================================  =============  ===========
 1    ground_hazard          ground check hazard / warning kind            STOP           CRITICAL
                             ``ground_drop`` at level WARNING
 2    collision_warning      a warning at level WARNING about an object     STOP           CRITICAL
                             in the ego path (``collision_zones``, default
                             Center) or about no particular object
 3    proposal:<key>         a proposal STOP with severity CRITICAL         STOP           CRITICAL
 4    center_blocked         Center objects at Near/Medium                 TURN to the    WARNING
                                                                          lower-risk side
      all_blocked            ... and Near objects on both sides            STOP           WARNING
 5    proposal:<key>         a proposal STOP (path blocked by something    STOP           WARNING
                             the detector did not name)
 6    proposal:<key>         a proposal TURN_LEFT / TURN_RIGHT             that turn      WARNING
 7    center_unknown         Center objects of unknown distance            CAUTION        ADVISORY
                             (``unknown_policy = "caution"``)
 8    drop_caution           a ``ground_drop`` warning at level CAUTION    CAUTION        ADVISORY
                             (a drop still some metres away)
      collision_caution      a warning at level CAUTION, or a WARNING      CAUTION        ADVISORY
                             about an object outside the ego path
 9    side_obstacle          Near objects on one side only                 SLIGHT away    ADVISORY
      side_obstacles         Near objects on both sides                    CAUTION        ADVISORY
10    proposal:<key>         a proposal CAUTION / SLIGHT_*                 that action    ADVISORY
11    path_clear             nothing of the above                          FORWARD        INFO
====  =====================  ===========================================  =============  ===========

Proposals are looked at in the order ``nearfield`` (dense metric depth, :mod:`.nearfield`),
``floor`` (the appearance-based floor check, :mod:`.floor`), ``forward_path``, ``grid_direction``,
then any other key. Side choice (rule 4): each object's risk is
``proximity ** weight_distance * class_weight ** weight_class * confidence ** weight_confidence``
and a side's risk is the sum over its objects; the side with the lower risk is
recommended. On a tie the grid direction's turn is followed when it proposes one,
else left. Proximity is the nearness, or ``min(1, near_m / distance)`` for metric
distances, or 1 (near) when unknown: unknown is never far.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..types import Action, Decision, HazardWarning, ProposalKey, Severity, WarningKind, WarningLevel
from .hazard import GroundCheck
from .messages import Messages, metres
from .zones import CENTER, LEFT, MEDIUM, NEAR, RIGHT, UNKNOWN, SceneObjects

PROPOSAL_ORDER = tuple(ProposalKey)
_TURNS = (Action.TURN_LEFT, Action.TURN_RIGHT)
_SOFT = (Action.CAUTION, Action.SLIGHT_LEFT, Action.SLIGHT_RIGHT)
_DEFAULT_MESSAGES: dict[tuple, Messages] = {}


def _messages(cfg) -> Messages:
    """The vocabulary a :class:`~clearway.config.ReasoningConfig` asks for (cached per setting)."""
    names = getattr(cfg, "spoken_names", None) or {}
    allowed = getattr(cfg, "spoken_classes", None)
    min_conf = float(getattr(cfg, "spoken_min_conf", 0.0))
    key = (cfg.language, tuple(sorted(names.items())), None if allowed is None else tuple(allowed), min_conf)
    m = _DEFAULT_MESSAGES.get(key)
    if m is None:
        m = _DEFAULT_MESSAGES[key] = Messages(cfg.language, names, allowed, min_conf)
    return m


_DEFAULT_CONFIG: list = []


def _config(config):
    if config is not None:
        return config
    if not _DEFAULT_CONFIG:
        from ..config import ReasoningConfig

        _DEFAULT_CONFIG.append(ReasoningConfig())
    return _DEFAULT_CONFIG[0]


def object_risk(objects: SceneObjects, config=None) -> np.ndarray:
    """``(N,)`` risk of each object: proximity, class weight and confidence combined (see module doc)."""
    cfg = _config(config)
    n = len(objects)
    if n == 0:
        return np.zeros(0, np.float64)
    dist = objects.distance_m.astype(np.float64)
    near = objects.nearness.astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        prox = np.where(np.isfinite(dist) & (dist > 0), np.minimum(1.0, cfg.near_m / dist),
                        np.where(np.isfinite(near), near, 1.0))  # unknown distance counts as near
    weights = cfg.class_weights
    default = cfg.default_class_weight
    cls = np.array([weights.get(str(c).lower(), default) for c in objects.class_name], np.float64)
    conf = np.clip(objects.confidence.astype(np.float64), 0.0, 1.0)
    return prox ** cfg.weight_distance * cls ** cfg.weight_class * conf ** cfg.weight_confidence


def _describer(objects: SceneObjects):
    """``describe(i)`` -> ``"person #3 (center, near, 1.4 m, conf 0.91)"``."""
    names, zones, tiers = objects.class_name.tolist(), objects.zone.tolist(), objects.tier.tolist()
    dist, near, conf = objects.distance_m.tolist(), objects.nearness.tolist(), objects.confidence.tolist()

    def describe(i: int) -> str:
        d, n = dist[i], near[i]
        extra = f", {d:.1f} m" if d == d else (f", nearness {n:.2f}" if n == n else "")
        return f"{names[i]} #{i} ({zones[i]}, {tiers[i]}{extra}, conf {conf[i]:.2f})"

    return describe


def _ordered_proposals(proposals: Mapping[str, Decision] | None) -> list[tuple[str, Decision]]:
    if not proposals:
        return []
    keys = [k for k in PROPOSAL_ORDER if k in proposals] + sorted(k for k in proposals if k not in PROPOSAL_ORDER)
    return [(k, proposals[k]) for k in keys if isinstance(proposals[k], Decision)]


def decide(objects: SceneObjects | None = None, *, ground: GroundCheck | None = None,
           proposals: Mapping[str, Decision] | None = None, warnings: Sequence[HazardWarning] = (),
           config=None, messages: Messages | None = None) -> Decision:
    """Merge the ground check, the objects' zones/tiers, proposals and warnings into one decision.

    Args:
        objects: from :func:`clearway.reasoning.zones.classify` (``None`` = no detector).
        ground: the ground-hazard check of this frame (``None`` = no depth or check off).
        proposals: sub-system decisions, e.g. ``{"forward_path": ..., "grid_direction": ...}``.
        warnings: hazard/collision warnings of this frame.
        config: a :class:`~clearway.config.ReasoningConfig` (defaults when ``None``).
        messages: vocabulary (default: ``config.language``).
    """
    cfg = _config(config)
    say = messages or _messages(cfg)
    objects = objects if objects is not None else SceneObjects()
    props = _ordered_proposals(proposals)
    warnings = [w for w in (warnings or ()) if isinstance(w, HazardWarning)]
    fired: list[Decision] = []  # every rule that fires, in priority order

    def noun_of(i: int | None) -> str:
        return (say.fallback if i is None or not 0 <= i < len(objects)
                else say.noun(objects.class_name[i], float(objects.confidence[i])))

    # 1. ground hazard
    drops = [w for w in warnings if w.kind == WarningKind.GROUND_DROP and w.level is WarningLevel.WARNING]
    far_drops = [w for w in warnings if w.kind == WarningKind.GROUND_DROP and w.level is WarningLevel.CAUTION]
    if (ground is not None and ground.hazard) or drops:
        why = [f"ground_hazard[{ground.method}]: {ground.reason}"] if ground is not None and ground.hazard else []
        why += [f"warning ground_drop: {w.message or w.level.value}" for w in drops]
        fired.append(Decision(Action.STOP, say.say("ground_hazard"), tuple(why), Severity.CRITICAL,
                              "ground_hazard"))

    # 2. collision warnings (level WARNING), nearest first
    def _wkey(w: HazardWarning) -> float:
        return w.distance_m if w.distance_m is not None and np.isfinite(w.distance_m) else np.inf

    def in_path(w: HazardWarning) -> bool:
        i = w.object_index
        return i is None or not 0 <= i < len(objects) or objects.zone[i] in cfg.collision_zones

    collisions = [w for w in warnings if w.kind != WarningKind.GROUND_DROP]
    hard = sorted((w for w in collisions if w.level is WarningLevel.WARNING and in_path(w)), key=_wkey)
    if hard:
        w = hard[0]
        obj = noun_of(w.object_index)
        msg = (say.say("collision_metres", obj=obj, metres=metres(w.distance_m)) if np.isfinite(_wkey(w))
               else say.say("collision", obj=obj))
        why = tuple(f"warning {x.kind}: {x.message or x.level.value}"
                    + (f" (ttc {x.ttc_s:.1f} s)" if x.ttc_s is not None else "") for x in hard)
        fired.append(Decision(Action.STOP, msg, why, Severity.CRITICAL, "collision_warning"))

    # 3. critical proposals (a sub-system's own fail-safe)
    for key, p in props:
        if p.action is Action.STOP and p.severity >= Severity.CRITICAL:
            fired.append(Decision(Action.STOP, p.message or say.say("path_blocked"),
                                  (f"proposal {key}: {p.message or p.action.value}", *p.reasons),
                                  Severity.CRITICAL, f"proposal:{key}"))
            break

    # 4. center blockers -> turn to the lower-risk side
    zone, tier = objects.zone.tolist(), objects.tier.tolist()
    n = len(objects)
    describe = _describer(objects)
    if n:
        risk = object_risk(objects, cfg).tolist()
        blocking = (MEDIUM, NEAR, UNKNOWN) if cfg.unknown_policy == "medium" else (MEDIUM, NEAR)
        center = [i for i in range(n) if zone[i] == CENTER and tier[i] in blocking]
        near_left = [i for i in range(n) if zone[i] == LEFT and tier[i] == NEAR]
        near_right = [i for i in range(n) if zone[i] == RIGHT and tier[i] == NEAR]
        unknown_center = ([i for i in range(n) if zone[i] == CENTER and tier[i] == UNKNOWN]
                          if cfg.unknown_policy == "caution" else [])
    else:
        risk = []
        center, near_left, near_right, unknown_center = [], [], [], []
    grid = proposals.get(ProposalKey.GRID_DIRECTION) if proposals else None
    if center:
        top = max(center, key=lambda i: risk[i])
        r_left = sum(r for r, z in zip(risk, zone) if z == LEFT)
        r_right = sum(r for r, z in zip(risk, zone) if z == RIGHT)
        why = [f"center_blocked: {describe(i)}" for i in center]
        why.append(f"risk left={r_left:.3f} right={r_right:.3f}")
        if near_left and near_right:
            why += [f"near left: {describe(i)}" for i in near_left]
            why += [f"near right: {describe(i)}" for i in near_right]
            fired.append(Decision(Action.STOP, say.say("ahead", obj=noun_of(top))
                                  + " " + say.say("all_blocked"), tuple(why), Severity.WARNING, "all_blocked"))
        else:
            if abs(r_left - r_right) > 1e-9:
                turn = Action.TURN_LEFT if r_left < r_right else Action.TURN_RIGHT
            elif grid is not None and grid.action in _TURNS:
                turn = grid.action
                why.append("tie broken by grid_direction")
            else:
                turn = Action.TURN_LEFT
                why.append("tie: default left")
            msg = say.say("ahead", obj=noun_of(top)) + " " + say.say(
                "center_blocked", "turn_left" if turn is Action.TURN_LEFT else "turn_right")
            fired.append(Decision(turn, msg, tuple(why), Severity.WARNING, "center_blocked"))

    # 5./6. non-critical proposals: STOP, then turns
    for wanted, sev in (((Action.STOP,), Severity.WARNING), (_TURNS, Severity.WARNING)):
        for key, p in props:
            if p.action in wanted and not (p.action is Action.STOP and p.severity >= Severity.CRITICAL):
                key_msg = {Action.STOP: "path_blocked", Action.TURN_LEFT: "obstacle_turn_left",
                           Action.TURN_RIGHT: "obstacle_turn_right"}[p.action]
                fired.append(Decision(p.action, say.say(key_msg), (f"proposal {key}: {p.message or p.action.value}",
                                                                    *p.reasons), sev, f"proposal:{key}"))
                break

    # 7. center objects of unknown distance
    if unknown_center:
        top = max(unknown_center, key=lambda i: risk[i])
        fired.append(Decision(Action.CAUTION, say.say("unknown_distance", obj=noun_of(top)),
                              tuple(f"center_unknown: {describe(i)}" for i in unknown_center),
                              Severity.ADVISORY, "center_unknown"))

    # 8. a drop some metres ahead: go on slowly (it becomes rule 1 when it is near)
    if far_drops:
        w = far_drops[0]
        msg = (say.say("drop_caution", metres=metres(w.distance_m)) if w.distance_m is not None
               and np.isfinite(w.distance_m) else say.say("caution"))
        fired.append(Decision(Action.CAUTION, msg, tuple(f"warning ground_drop: {x.message or x.level.value}"
                                                         for x in far_drops), Severity.ADVISORY, "drop_caution"))

    # 8. collision caution
    soft = sorted((w for w in collisions if w.level is WarningLevel.CAUTION
                   or (w.level is WarningLevel.WARNING and not in_path(w))), key=_wkey)
    if soft:
        fired.append(Decision(Action.CAUTION, say.say("collision_caution", obj=noun_of(soft[0].object_index)),
                              tuple(f"warning {w.kind}: {w.message or w.level.value}" for w in soft),
                              Severity.ADVISORY, "collision_caution"))

    # 9. isolated near side obstacles -> slight step away
    if near_left or near_right:
        why = tuple([f"near left: {describe(i)}" for i in near_left]
                    + [f"near right: {describe(i)}" for i in near_right])
        if near_left and near_right:
            fired.append(Decision(Action.CAUTION, say.say("side_both"), why, Severity.ADVISORY, "side_obstacles"))
        elif near_left:
            top = max(near_left, key=lambda i: risk[i])
            fired.append(Decision(Action.SLIGHT_RIGHT, say.say("side_left", obj=noun_of(top)),
                                  why, Severity.ADVISORY, "side_obstacle"))
        else:
            top = max(near_right, key=lambda i: risk[i])
            fired.append(Decision(Action.SLIGHT_LEFT, say.say("side_right", obj=noun_of(top)),
                                  why, Severity.ADVISORY, "side_obstacle"))

    # 10. soft proposals
    for key, p in props:
        if p.action in _SOFT:
            key_msg = {Action.CAUTION: "caution", Action.SLIGHT_LEFT: "slight_left",
                       Action.SLIGHT_RIGHT: "slight_right"}[p.action]
            fired.append(Decision(p.action, say.say(key_msg), (f"proposal {key}: {p.message or p.action.value}",
                                                                *p.reasons), Severity.ADVISORY, f"proposal:{key}"))
            break

    # 11. path clear
    if not fired:
        why = [f"{n} object(s), none blocking"]
        if ground is not None:
            why.append(f"ground[{ground.method}]: {ground.reason}")
        why += [f"proposal {k}: {p.action.value}" for k, p in props]
        return Decision(Action.FORWARD, say.say("path_clear"), tuple(why), Severity.INFO, "path_clear")

    best = fired[0]
    if len(fired) > 1:
        best = Decision(best.action, best.message,
                        best.reasons + tuple(f"also: {d.rule}" for d in fired[1:]), best.severity, best.rule)
    return best


_GO = "go"


def _dwell_key(action: Action) -> str:
    """Decisions that let the walker go on (forward, caution, a slight step) count as one kind."""
    from ..metrics.navigation import SAFE_ACTIONS

    return _GO if action in SAFE_ACTIONS else action.value


class DecisionStabiliser:
    """Hysteresis and dwell over the per-frame decisions (pure; the clock is the frame timestamp, s).

    * A more severe decision of severity WARNING or CRITICAL (a blocked path, a hazard) takes over at
      once, and so does the same action again (its message and reasons are refreshed).
    * Any other - milder, sideways, or advice (ADVISORY: caution, a slight step) while the way is
      open - takes over only once it has been proposed on every frame for ``dwell_s``, or for
      ``clear_dwell_s`` when a go-on decision (path clear, caution, a slight step) replaces a
      warning. Until then the held decision is returned with a ``held:`` reason naming the pending one.

    A go-on decision must itself have been proposed on every frame of its wait; another warning
    takes over once the held one has not been proposed for ``dwell_s`` (the latest one wins), so a
    flicker between two other decisions cannot keep a stale warning forever. The clock going
    backwards (a new source) resets the history.
    """

    def __init__(self, dwell_s: float, clear_dwell_s: float):
        self.dwell_s = float(dwell_s)
        self.clear_dwell_s = float(clear_dwell_s)
        self.reset()

    def reset(self) -> None:
        self.current: Decision | None = None
        self.pending: Decision | None = None
        self.pending_since = float("-inf")
        self.go_since: float | None = None
        self.last_now = float("-inf")

    def update(self, decision: Decision, now: float) -> Decision:
        """The decision to act on at time ``now`` given this frame's raw ``decision``."""
        if now < self.last_now:
            self.reset()
        self.last_now = float(now)
        cur = self.current
        urgent = decision.severity > cur.severity and decision.severity >= Severity.WARNING if cur else True
        if urgent or decision.action is cur.action:
            self.current, self.pending, self.go_since = decision, None, None
            return decision
        if self.pending is None:
            self.pending_since = float(now)  # first frame that proposed something else
        go = _dwell_key(decision.action) == _GO
        if not go:
            self.go_since = None
        elif self.go_since is None or self.pending is None:
            self.go_since = float(now)  # start of the current run of go-on proposals
        self.pending = cand = decision
        if go:  # a go-on decision must itself have held
            need = self.clear_dwell_s if _dwell_key(cur.action) != _GO else self.dwell_s
            held = now - self.go_since
        else:  # another warning: the held one has not been proposed for dwell_s
            need, held = self.dwell_s, now - self.pending_since
        if held + 1e-9 >= need:
            self.current, self.pending, self.go_since = cand, None, None
            return cand
        return Decision(cur.action, cur.message,
                        (*cur.reasons, f"held: {cand.rule} ({cand.action.value}) pending "
                                       f"{held:.2f} of {need:.2f} s"), cur.severity, cur.rule)
