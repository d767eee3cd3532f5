"""Multi-object tracking (ByteTrack, seed 004 §4) through Roboflow's ``trackers`` / ``supervision``.

``Tracker.update(detections)`` returns the same detections with ``track_id`` filled
(``-1`` for detections the tracker did not confirm this frame). The tracker is
``trackers.ByteTrackTracker`` (where ByteTrack lives since supervision 0.30) or, with an older
supervision, ``supervision.ByteTrack``; both are imported lazily (extra ``track``).
"""

from __future__ import annotations

import numpy as np

from .errors import require
from .types import Detections


class Tracker:
    """ByteTrack over :class:`~clearway.types.Detections` (pixel ``xyxy``).

    Args:
        activation: minimum confidence to start a track.
        lost_buffer: frames a lost track is kept (rides out occlusion / flicker).
        match_iou: minimum IoU-based matching threshold between tracks and detections.
        frame_rate: source frame rate (scales ``lost_buffer``).
        min_frames: consecutive frames before a track counts as confirmed.
    """

    def __init__(self, activation: float = 0.25, lost_buffer: int = 30, match_iou: float = 0.8,
                 frame_rate: float = 30, min_frames: int = 1):
        self._sv = require("supervision", "track", "ByteTrack tracking")
        if hasattr(self._sv, "ByteTrack"):
            self._factory = self._sv.ByteTrack
            self._args = dict(track_activation_threshold=activation, lost_track_buffer=lost_buffer,
                              minimum_matching_threshold=match_iou, frame_rate=round(frame_rate),
                              minimum_consecutive_frames=min_frames)
        else:
            trackers = require("trackers", "track", "ByteTrack tracking (supervision >= 0.30 moved it there)")
            self._factory = trackers.ByteTrackTracker
            self._args = dict(track_activation_threshold=activation, lost_track_buffer=lost_buffer,
                              minimum_iou_threshold=1 - match_iou, frame_rate=float(frame_rate),
                              minimum_consecutive_frames=min_frames, high_conf_det_threshold=max(activation, 0.5))
        self.reset()

    def reset(self) -> None:
        self._tracker = self._factory(**self._args)

    def _step(self, sdets):
        if hasattr(self._tracker, "update_with_detections"):
            return self._tracker.update_with_detections(sdets)
        return self._tracker.update(sdets)

    def update(self, dets: Detections) -> Detections:
        sv = self._sv
        n = len(dets)
        track_id = np.full(n, -1, np.int64)
        if n:
            sdets = sv.Detections(xyxy=dets.xyxy.astype(np.float32), confidence=dets.confidence.astype(np.float32),
                                  class_id=dets.class_id.astype(int), data={"_idx": np.arange(n)})
        else:
            sdets = sv.Detections.empty()
        tracked = self._step(sdets)
        if n and len(tracked) and tracked.tracker_id is not None:
            idx = tracked.data.get("_idx")
            if idx is not None:
                tid = np.asarray(tracked.tracker_id, np.int64)
                track_id[np.asarray(idx, int)] = np.where(tid >= 0, tid, -1)
        return Detections(dets.xyxy, dets.confidence, dets.class_id, dets.names, track_id=track_id,
                          distance_m=dets.distance_m, data=dict(dets.data))
