"""Every word the decision engine says, in one place (translate by adding a language).

Style of seed 002 §3.6 / Stage 6: short sentences, object first, then the
situation, then the instruction - "Person ahead. Center blocked. Turn left."
Templates use ``str.format`` fields: ``{obj}`` (a spoken class noun, capitalised)
and ``{metres}`` (a rounded distance).
"""

from __future__ import annotations

from collections.abc import Mapping

from ..config import ReasoningConfig, field_default

VOCABULARY: dict[str, dict[str, Mapping[str, str]]] = {
    "en": {
        "templates": {
            "ahead": "{obj} ahead.",
            "ahead_metres": "{obj} ahead, {metres} metres.",
            "center_blocked": "Center blocked.",
            "turn_left": "Turn left.",
            "turn_right": "Turn right.",
            "stop": "Stop.",
            "all_blocked": "Both sides blocked. Stop.",
            "ground_hazard": "Stop. Drop ahead.",
            "drop_caution": "Careful. Drop ahead, {metres} metres.",
            "collision": "Stop. {obj} ahead.",
            "collision_metres": "Stop. {obj} ahead, {metres} metres.",
            "collision_caution": "Careful. {obj} ahead.",
            "path_blocked": "Path blocked. Stop.",
            "obstacle_turn_left": "Obstacle ahead. Turn left.",
            "obstacle_turn_right": "Obstacle ahead. Turn right.",
            "caution": "Obstacle ahead. Go slowly.",
            "unknown_distance": "{obj} ahead. Distance unknown. Go slowly.",
            "side_left": "{obj} close on your left. Step slightly right.",
            "side_right": "{obj} close on your right. Step slightly left.",
            "side_both": "Obstacles close on both sides. Go slowly.",
            "slight_left": "Step slightly left.",
            "slight_right": "Step slightly right.",
            "path_clear": "Path clear.",
        },
        "nouns": {
            "person": "Person", "pedestrian": "Person", "people": "People", "car": "Car", "truck": "Truck",
            "bus": "Bus", "van": "Van", "bicycle": "Bicycle", "cyclist": "Cyclist", "motorcycle": "Motorbike",
            "motorbike": "Motorbike", "dog": "Dog", "cat": "Cat", "chair": "Chair", "bench": "Bench",
            "traffic light": "Traffic light", "stop sign": "Stop sign", "fire hydrant": "Fire hydrant",
            "pole": "Pole", "train": "Train", "tram": "Tram",
        },
        "fallback_noun": "Obstacle",
    },
    "de": {
        "templates": {
            "ahead": "{obj} voraus.",
            "ahead_metres": "{obj} voraus, {metres} Meter.",
            "center_blocked": "Mitte blockiert.",
            "turn_left": "Links abbiegen.",
            "turn_right": "Rechts abbiegen.",
            "stop": "Stopp.",
            "all_blocked": "Beide Seiten blockiert. Stopp.",
            "ground_hazard": "Stopp. Stufe voraus.",
            "drop_caution": "Vorsicht. Stufe voraus, {metres} Meter.",
            "collision": "Stopp. {obj} voraus.",
            "collision_metres": "Stopp. {obj} voraus, {metres} Meter.",
            "collision_caution": "Vorsicht. {obj} voraus.",
            "path_blocked": "Weg blockiert. Stopp.",
            "obstacle_turn_left": "Hindernis voraus. Links abbiegen.",
            "obstacle_turn_right": "Hindernis voraus. Rechts abbiegen.",
            "caution": "Hindernis voraus. Langsam gehen.",
            "unknown_distance": "{obj} voraus. Entfernung unbekannt. Langsam gehen.",
            "side_left": "{obj} dicht links. Etwas nach rechts.",
            "side_right": "{obj} dicht rechts. Etwas nach links.",
            "side_both": "Hindernisse dicht auf beiden Seiten. Langsam gehen.",
            "slight_left": "Etwas nach links.",
            "slight_right": "Etwas nach rechts.",
            "path_clear": "Weg frei.",
        },
        "nouns": {"person": "Person", "pedestrian": "Person", "car": "Auto", "truck": "Lastwagen", "bus": "Bus",
                  "bicycle": "Fahrrad", "cyclist": "Radfahrer", "dog": "Hund", "chair": "Stuhl"},
        "fallback_noun": "Hindernis",
    },
}


def _key(class_name: object) -> str:
    return str(class_name).strip().lower().replace("_", " ")


class Messages:
    """Templates and nouns of one language (``KeyError``-free: unknown classes get the fallback noun).

    A preset's vocabulary narrows what is said: ``names`` maps a class to its spoken noun (over the
    language's own), ``allowed`` (``None`` = all) lists the classes spoken by name - any other is the
    fallback noun ("Obstacle"), so a walker never hears a detector's "giraffe" for a wall - and a
    detection below ``min_conf`` is also just an obstacle (its class is a guess).
    """

    def __init__(self, language: str = field_default(ReasoningConfig, "language"),
                 names: Mapping[str, str] | None = None,
                 allowed: list[str] | tuple[str, ...] | None = None, min_conf: float = 0.0):
        base = VOCABULARY["en"]
        vocab = VOCABULARY.get(language.split("-")[0].lower(), base)
        self.language = language
        self.templates = {**base["templates"], **vocab["templates"]}
        self.nouns = dict(vocab["nouns"])
        for k, v in (names or {}).items():
            v = str(v).strip()
            self.nouns[_key(k)] = v[:1].upper() + v[1:]
        self.allowed = None if allowed is None else frozenset(_key(c) for c in allowed)
        self.min_conf = float(min_conf)
        self.fallback = str(vocab["fallback_noun"])

    def noun(self, class_name: str, confidence: float | None = None) -> str:
        """The spoken noun of a class; ids without a name (``class_7``), classes outside the allow-list
        and detections below ``min_conf`` become the fallback noun."""
        name = _key(class_name)
        if self.allowed is not None and name not in self.allowed:
            return self.fallback
        if confidence is not None and confidence == confidence and confidence < self.min_conf:
            return self.fallback
        if name in self.nouns:
            return self.nouns[name]
        if not name or name.startswith("class "):
            return self.fallback
        return name[:1].upper() + name[1:]

    def say(self, *keys: str, **fields: object) -> str:
        """Join the templates ``keys`` into one sentence, filling ``fields``."""
        return " ".join(self.templates[k].format(**fields) for k in keys)


def metres(distance_m: float) -> str:
    """Distance as spoken: whole metres from 2 m on, one decimal below."""
    return f"{distance_m:.0f}" if distance_m >= 2 else f"{distance_m:.1f}"
