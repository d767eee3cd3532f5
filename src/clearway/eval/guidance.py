"""``clearway eval guidance``: per-frame decisions against labelled guidance ground truth.

Label readers (each raises :class:`~clearway.errors.InputError` naming the file, and the line for
text formats) turn every source into :class:`GuidanceLabel` rows:

* :func:`read_walk_labels` - the walking video's CSV (``walk_labels.csv``, rubric in ``LABELS.md``):
  ``frame,time_s,centre_blocked,free_side,nearest,approx_distance_m,drop_ahead,notes``.
  ``centre_blocked = unsure`` frames are kept with ``unsafe = None`` and excluded (and counted) by
  the metrics; ``drop_ahead = unsure`` gives ``drop = None``.
* :func:`read_highway_stills` - a folder of forward road images whose ego lane is clear within
  stopping distance: every image is safe, free side ahead, no drop. The right answer is no STOP and
  no CAUTION (``stop_or_caution`` counts both).
* :func:`read_kitti_guidance` - KITTI object frames (``image_2/``, ``label_2/``): a frame is unsafe
  when an object's ground footprint (its 3-D box corners, rotated by ``ry``) overlaps the ego corridor
  ``|x| <= half_width_m`` and its nearest corner is nearer than ``stop_m``. Ego ``vehicle``: a lane,
  ``half_width_m`` = 1.8, ``stop_m`` = v*t_r + v^2/(2a) from the collision config (13.9 m/s, 1 s,
  6 m/s^2: 30.0 m); ego ``walker``: 0.6 m and 2 m. ``DontCare`` boxes are ignored. The road is flat:
  no drop.
* :func:`scene_guidance_labels` - a synthetic scene's ground truth (``safe``, ``direction``).

:func:`eval_guidance` scores a run (results keyed by frame index, e.g. :func:`~.runners.run_pipeline`
or a JSONL of ``clearway run``): the decision in force at a labelled frame is that of the latest
processed frame at or before it (what the walker hears with ``source.skip``). Metrics are those of
:mod:`clearway.metrics.guidance`; spoken messages are the decisions passed through the real
announcement gate and voice policy (:func:`clearway.speech.policy.spoken_messages`) with the
config's speech settings - what the speech stage says when its TTS keeps up.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..metrics import guidance as gm
from ..metrics.navigation import SAFE_ACTIONS
from ..types import Action, FrameResult
from .labels import IMAGE_SUFFIXES, read_kitti_labels
from .runners import EvalResult

WALK_COLUMNS = ("frame", "time_s", "centre_blocked", "free_side", "nearest", "approx_distance_m", "drop_ahead",
                "notes")
_YES_NO = {"yes": True, "no": False, "unsure": None}
_SIDES = ("ahead", "left", "right", "none", "unsure")
VEHICLE_CLASSES = frozenset({"Car", "Van", "Truck", "Tram", "Misc"})
WALKER_CLASSES = frozenset({"Pedestrian", "Person_sitting", "Cyclist"})


@dataclass(frozen=True)
class GuidanceLabel:
    """Ground truth of one frame or image.

    Attributes:
        frame: frame index (video) or position (image sets).
        unsafe: the way ahead is blocked; ``None`` = unsure (excluded from the rates).
        free_side: ``ahead | left | right | none``, ``None`` = not labelled / unsure.
        drop: a drop ahead; ``None`` = unsure.
        time_s: the frame's time, seconds (``None``: take the prediction's timestamp).
        distance_m: rough distance of the nearest obstacle ahead, metres (``inf`` = far, ``None`` = none).
        nearest: free-text nearest obstacle.
        image: the image file for image sets.
        note: why the label is what it is (KITTI: the blocking object).
    """

    frame: int
    unsafe: bool | None
    free_side: str | None = None
    drop: bool | None = False
    time_s: float | None = None
    distance_m: float | None = None
    nearest: str = ""
    image: Path | None = None
    note: str = ""


# --------------------------------------------------------------------------- readers


def read_walk_labels(path: str | Path, fps: float = 30.0) -> list[GuidanceLabel]:
    """Read the walking-video label CSV (see module doc); errors name ``file:line``."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"walk label file not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read as UTF-8 text ({exc})") from None
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        raise InputError(f"{path}: empty label file")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in WALK_COLUMNS[:7] if c not in header]
    if missing:
        raise InputError(f"{path}:1: missing column(s) {', '.join(missing)}; expected {','.join(WALK_COLUMNS)}")
    col = {c: header.index(c) for c in header}
    out: list[GuidanceLabel] = []
    seen: set[int] = set()
    for lineno, row in enumerate(rows[1:], 2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) < len(header) - ("notes" in header):
            raise InputError(f"{path}:{lineno}: {len(row)} fields, expected {len(header)}")

        def get(name: str, row: list[str] = row) -> str:
            i = col[name]
            return row[i].strip() if i < len(row) else ""

        try:
            frame = int(get("frame"))
        except ValueError:
            raise InputError(f"{path}:{lineno}: frame {get('frame')!r} is not an integer") from None
        if frame < 0:
            raise InputError(f"{path}:{lineno}: negative frame {frame}")
        if frame in seen:
            raise InputError(f"{path}:{lineno}: frame {frame} is labelled twice")
        seen.add(frame)
        try:
            t = float(get("time_s"))
        except ValueError:
            raise InputError(f"{path}:{lineno}: time_s {get('time_s')!r} is not a number") from None
        if not math.isfinite(t) or abs(t - frame / fps) > 1.0 / fps:
            raise InputError(f"{path}:{lineno}: time_s {t} does not match frame {frame} at {fps:g} fps "
                             f"({frame / fps:.2f} s)")
        blocked = get("centre_blocked").lower()
        if blocked not in _YES_NO:
            raise InputError(f"{path}:{lineno}: centre_blocked {blocked!r}; expected yes, no or unsure")
        side = get("free_side").lower()
        if side not in _SIDES:
            raise InputError(f"{path}:{lineno}: free_side {side!r}; expected one of {', '.join(_SIDES)}")
        drop = get("drop_ahead").lower()
        if drop not in _YES_NO:
            raise InputError(f"{path}:{lineno}: drop_ahead {drop!r}; expected yes, no or unsure")
        dist_s = get("approx_distance_m").lower()
        if dist_s in ("", "none", "-"):
            dist = None
        elif dist_s == "far":
            dist = math.inf
        else:
            try:
                dist = float(dist_s)
            except ValueError:
                raise InputError(f"{path}:{lineno}: approx_distance_m {dist_s!r}; expected metres or 'far'") from None
            if not dist > 0:
                raise InputError(f"{path}:{lineno}: approx_distance_m must be positive, got {dist_s}")
        out.append(GuidanceLabel(frame, _YES_NO[blocked], None if side == "unsure" else side, _YES_NO[drop], t, dist,
                                 get("nearest"), note=get("notes") if "notes" in col else ""))
    if not out:
        raise InputError(f"{path}: no label rows")
    return sorted(out, key=lambda lab: lab.frame)


def _images(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def read_highway_stills(folder: str | Path) -> list[GuidanceLabel]:
    """Every image of ``folder``: safe, free side ahead, no drop (see module doc)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"highway stills folder not found: {folder}")
    images = _images(folder)
    if not images:
        raise InputError(f"{folder}: no images ({', '.join(IMAGE_SUFFIXES)})")
    return [GuidanceLabel(i, False, "ahead", False, image=p, nearest="none in the ego lane")
            for i, p in enumerate(images)]


def stopping_distance_m(speed_mps: float, reaction_s: float = 1.0, decel_mps2: float = 6.0) -> float:
    """``v * t_r + v^2 / (2 a)``: the distance needed to stop from ``speed_mps`` (seed 004 d_safe), metres."""
    return speed_mps * reaction_s + speed_mps ** 2 / (2.0 * decel_mps2)


def footprint(obj: Any) -> np.ndarray:
    """``4 x 2`` ground corners ``(x, z)`` of a KITTI 3-D box (camera frame, metres)."""
    _, w, length = obj.hwl
    x, _, z = obj.location
    c, s = math.cos(obj.rotation_y), math.sin(obj.rotation_y)
    dx = np.array([1, 1, -1, -1]) * length / 2
    dz = np.array([1, -1, -1, 1]) * w / 2
    return np.stack([x + c * dx + s * dz, z - s * dx + c * dz], axis=1)


def kitti_blocking(objects: Sequence[Any], half_width_m: float, stop_m: float) -> list[Any]:
    """The objects whose footprint overlaps ``|x| <= half_width_m`` nearer than ``stop_m`` (in front)."""
    out = []
    for o in objects:
        if o.type == "DontCare":
            continue
        fp = footprint(o)
        near = fp[:, 1].min()
        if fp[:, 0].min() <= half_width_m and fp[:, 0].max() >= -half_width_m and 0 < near <= stop_m:
            out.append(o)
    return out


def read_kitti_guidance(root: str | Path, ego: str = "vehicle", speed_mps: float = 13.9, reaction_s: float = 1.0,
                        decel_mps2: float = 6.0) -> list[GuidanceLabel]:
    """Guidance labels of KITTI object frames (``root/image_2``, ``root/label_2``), see module doc."""
    root = Path(root)
    img_dir, lab_dir = root / "image_2", root / "label_2"
    if not img_dir.is_dir():
        raise InputError(f"{root}: no image_2/ folder (KITTI object layout)")
    if not lab_dir.is_dir():
        raise InputError(f"{root}: no label_2/ folder: guidance labels are derived from KITTI 3-D labels")
    if ego == "vehicle":
        half, stop = 1.8, stopping_distance_m(speed_mps, reaction_s, decel_mps2)
    elif ego == "walker":
        half, stop = 0.6, 2.0
    else:
        raise InputError(f"unknown ego {ego!r}; use vehicle or walker")
    out = []
    for i, img in enumerate(_images(img_dir)):
        lab = lab_dir / (img.stem + ".txt")
        if not lab.is_file():
            raise InputError(f"{img}: no label file {lab}")
        objs = read_kitti_labels(lab)
        block = kitti_blocking(objs, half, stop)
        nearest = min(block, key=lambda o: footprint(o)[:, 1].min()) if block else None
        dist = float(footprint(nearest)[:, 1].min()) if nearest is not None else None
        note = (f"{nearest.type} at z={dist:.1f} m, x={nearest.location[0]:+.1f} m in |x|<={half} m, "
                f"stop {stop:.1f} m" if nearest is not None else f"corridor |x|<={half} m clear to {stop:.1f} m")
        out.append(GuidanceLabel(i, bool(block), None, False, distance_m=dist,
                                 nearest=nearest.type if nearest is not None else "none", image=img, note=note))
    if not out:
        raise InputError(f"{img_dir}: no images")
    return out


_SIDE_OF_DIRECTION = {"forward": "ahead", "turn_left": "left", "turn_right": "right", "stop": "none"}


def scene_guidance_labels(scene: Any) -> list[GuidanceLabel]:
    """Guidance labels from a :class:`clearway.synthetic.Scene`'s navigation ground truth."""
    drop = "dropoff" in str(getattr(scene, "name", ""))  # the scenario with a descending step: not flat
    return [GuidanceLabel(fr.navigation.frame, not fr.navigation.safe,
                          _SIDE_OF_DIRECTION.get(fr.navigation.direction), None if drop else False)
            for fr in scene.frames]


# --------------------------------------------------------------------------- runner


def _drop_alarm(r: FrameResult) -> bool:
    d = r.decision
    if d is not None and d.rule in ("ground_hazard", "drop_caution"):
        return True
    return any(w.kind == "ground_drop" for w in r.warnings)


def _speech_objects(speech: Any) -> tuple[Any, Any]:
    from ..speech.policy import AnnouncementGate, VoicePolicy

    if speech is None:
        from ..config import SpeechConfig

        speech = SpeechConfig()
    return (AnnouncementGate(speech.hold_s, speech.clear_hold_s, speech.reminder_s),
            VoicePolicy(speech.repeat_delay_s, speech.similarity, speech.interrupt_critical))


def eval_guidance(labels: Sequence[GuidanceLabel], results: Mapping[int, FrameResult], data: str = "labels",
                  speech: Any = None, sequence: bool = True, name: str | None = None) -> EvalResult:
    """Score decisions against guidance labels (see module doc). ``sequence=False`` for independent
    images: no stability, speech or delay figures. A frame without a decision counts as STOP."""

    if not labels:
        raise InputError(f"{data}: no labels")
    order = sorted(results)
    if not order:
        raise InputError(f"{data}: no predictions")
    idx = np.asarray(order)
    res = [results[i] for i in order]
    acts = [r.decision.action if r.decision is not None else Action.STOP for r in res]
    times = [float(r.frame.timestamp) for r in res]
    matched = []
    for lab in labels:
        k = int(np.searchsorted(idx, lab.frame, side="right")) - 1
        if k < 0 or (not sequence and idx[k] != lab.frame):
            raise InputError(f"{data}: no prediction at or before labelled frame {lab.frame}")
        matched.append(k)
    lab_times = [lab.time_s if lab.time_s is not None else times[k] for lab, k in zip(labels, matched)]
    lab_acts = [acts[k] for k in matched]
    spoken: list[tuple[float, str]] = []
    if sequence:
        # deterministic: the decisions through the real announcement gate and voice policy (the speech
        # stage's own records also depend on the TTS worker keeping up with the wall clock)
        from ..speech.policy import spoken_messages

        gate, policy = _speech_objects(speech)
        spoken = spoken_messages([r.decision for r in res], times, gate, policy)
        speech_source = "the decisions through the announcement gate and voice policy"
        submitted = sum("speech" in r.extras for r in res)
        if submitted:
            speech_source += f" (the run's speech stage submitted {submitted})"
    scores = gm.guidance_scores([lab.unsafe for lab in labels], [lab.free_side for lab in labels], lab_acts,
                                lab_times if sequence else None, times if sequence else None,
                                acts if sequence else None, len(spoken))
    metrics: dict[str, Any] = scores.to_dict()
    metrics["confusion"] = {k: getattr(scores.confusion, k) for k in ("tp", "fp", "tn", "fn")}
    flat = [i for i, lab in enumerate(labels) if lab.drop is False]
    metrics["drop_alarms_on_flat"] = sum(_drop_alarm(res[matched[i]]) for i in flat)
    metrics["flat_frames"] = len(flat)
    metrics["drop_alarm_frames"] = sum(_drop_alarm(r) for r in res)
    metrics["stop_or_caution_on_safe"] = sum(labels[i].unsafe is False and lab_acts[i] in (Action.STOP, Action.CAUTION)
                                             for i in range(len(labels)))
    metrics["safe_frames"] = sum(lab.unsafe is False for lab in labels)
    if not sequence:
        for k in ("changes_per_10s", "spoken_messages", "spoken_per_min", "duration_s", "episodes",
                  "missed_episodes", "mean_delay_s", "max_delay_s"):
            metrics[k] = None
    items = []
    for lab, k, t in zip(labels, matched, lab_times):
        r = res[k]
        d = r.decision
        items.append({"frame": lab.frame, "time_s": round(t, 3), "unsafe": lab.unsafe, "free_side": lab.free_side,
                      "drop": lab.drop, "image": str(lab.image) if lab.image else None,
                      "predicted_frame": int(idx[k]), "action": acts[k].value,
                      "predicted_safe": acts[k] in SAFE_ACTIONS, "rule": d.rule if d else None,
                      "message": d.message if d else None, "drop_alarm": _drop_alarm(r), "note": lab.note})
    series = {"times": times, "actions": [a.value for a in acts],
              "raw_actions": [str(r.extras.get("raw_decision", {}).get("action", a.value)) for r, a in zip(res, acts)],
              "label_times": lab_times, "label_unsafe": [lab.unsafe for lab in labels],
              "spoken": spoken, "sequence": sequence}
    notes = [f"{scores.excluded_unsure} unsure frame(s) excluded" if scores.excluded_unsure else "no unsure frames"]
    if sequence:
        notes.append(f"spoken messages: {speech_source}")
    no_dec = sum(r.decision is None for r in res)
    if no_dec:
        notes.append(f"{no_dec} frame(s) had no decision and count as STOP")
    return EvalResult("guidance", name or data, metrics, items, series, notes)


# --------------------------------------------------------------------------- data sets and runs


def detect_set(data: str | Path) -> str:
    """``walk`` (a label CSV), ``scene`` (synthetic scene folder), ``kitti`` (image_2 + label_2) or ``stills``."""
    p = Path(data)
    if p.is_file():
        if p.suffix.lower() != ".csv":
            raise InputError(f"{p}: guidance labels are a .csv (walk), a scene folder, a KITTI folder or images")
        return "walk"
    if not p.is_dir():
        raise InputError(f"guidance data not found: {p}")
    if (p / "scene.json").is_file():
        return "scene"
    if (p / "image_2").is_dir():
        return "kitti"
    return "stills"


def _prepare(img: np.ndarray, config: Any) -> np.ndarray:
    from ..io.sources import prepare_image

    return prepare_image(img, config.source.target_width, config.source.grayscale)


def video_frames(path: str | Path, config: Any):
    """Frames of a video (``clearway.io.open_source`` with ``config.source``): media timestamps, every
    ``source.skip``-th frame, index = position; a file without a decodable frame is a ``SourceError``."""
    from ..io.sources import open_source

    with open_source(path, config.source) as source:
        yield from source.frames()


def run_images(config: Any, labels: Sequence[GuidanceLabel], progress: bool = True) -> dict[int, FrameResult]:
    """Run the pipeline on each labelled image as its own one-frame clip (state reset in between)."""
    from ..pipeline import Pipeline
    from ..types import Frame
    from .labels import read_image
    from .runners import _progress

    out = {}
    with Pipeline.from_config(config) as pipe:
        for lab in _progress(labels, "images", len(labels), progress):
            pipe.reset()
            img = read_image(lab.image)
            out[lab.frame] = pipe.process(Frame(_prepare(img, config), index=lab.frame, timestamp=0.0,
                                                source=str(lab.image)))
    return out


def run_guidance(data: str | Path, config: Any, source: str | Path | None = None,
                 predictions: str | Path | None = None, progress: bool = True, ego: str = "vehicle"
                 ) -> EvalResult:
    """Read the labels of ``data`` (:func:`detect_set`), get decisions (``predictions`` JSONL, or run
    ``config``'s pipeline on ``source`` / the set's images / the scene) and score them."""
    from . import runners

    kind = detect_set(data)
    name = f"{data} ({kind})"
    if kind == "scene":
        from ..synthetic import read_scene

        scene = read_scene(data)
        labels = scene_guidance_labels(scene)
        if predictions is not None:
            results = runners.read_results_jsonl(predictions)
        else:
            cfg = runners.scene_config(config, scene, data)
            results = runners.run_pipeline(cfg, scene.stereo_frames(), progress, len(labels))
        return eval_guidance(labels, results, str(data), config.speech, True, name)
    if kind == "walk":
        labels = read_walk_labels(data)
        if predictions is not None:
            results = runners.read_results_jsonl(predictions)
        elif source is not None:
            results = runners.run_pipeline(config, video_frames(source, config), progress)
        else:
            raise InputError(f"{data}: the walk labels need the video (--source VIDEO) or --predictions RUN.jsonl")
        return eval_guidance(labels, results, str(data), config.speech, True, name)
    if kind == "kitti":
        c = config.collision
        labels = read_kitti_guidance(data, ego, c.speed_mps if c.speed_mps > 0 else 13.9, c.reaction_s, c.decel_mps2)
    else:
        labels = read_highway_stills(data)
    results = runners.read_results_jsonl(predictions) if predictions is not None else run_images(config, labels,
                                                                                                  progress)
    return eval_guidance(labels, results, str(data), config.speech, False, name)
