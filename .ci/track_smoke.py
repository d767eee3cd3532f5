"""Checks an environment made by a plain `pip install "clearway[track]"`: one OpenCV, and ByteTrack works."""

import importlib.metadata as md

import cv2
import numpy as np

from clearway.tracking import Tracker
from clearway.types import Detections

names = {d.metadata["Name"].lower() for d in md.distributions()}
others = sorted(names & {"opencv-python", "opencv-python-headless", "opencv-contrib-python"})
assert not others, f"a second OpenCV distribution was installed: {others}"
assert hasattr(cv2, "ximgproc"), "cv2 is not the contrib build"
tracker = Tracker(min_frames=1)
ids = []
for i in range(4):
    box = np.array([[10 + i, 10, 50 + i, 90]], np.float32)
    tracked = tracker.update(Detections(box, np.array([0.9], np.float32), np.array([0]), {0: "person"}))
    ids.append(int(tracked.track_id[0]))
assert ids[-1] >= 0, ids
print(f'pip install "clearway[track]": one OpenCV ({cv2.__version__}), ByteTrack ids {ids}')
