"""One frame reader: the bench and the evaluations read files through ``clearway.io.sources``, so they get its
checks (decoder damage reported on the frame, the source size recorded, ``source.max_pixels``)."""

from __future__ import annotations

from itertools import islice

import cv2
import numpy as np

from clearway.bench import pipeline_bench as pb
from clearway.config import load_config
from clearway.eval.dispatch import label_frames
from clearway.eval.guidance import video_frames

from support.paths import shared_path


def _folder(tmp_path):
    img = np.random.default_rng(0).integers(0, 255, (120, 160, 3), np.uint8)
    assert cv2.imwrite(str(tmp_path / "a.jpg"), img)
    data = cv2.imencode(".jpg", img)[1].tobytes()
    (tmp_path / "b.jpg").write_bytes(data[: len(data) // 2])  # truncated: OpenCV fills the rest with grey
    return tmp_path


def _check(frames):
    assert [f.raw_size for f in frames] == [(160, 120), (160, 120)]
    assert frames[0].decode_error is None and frames[1].decode_error  # the damage reaches the health check
    assert frames[0].image.shape == (240, 320, 3)  # source.target_width


def test_bench_frames_come_from_io_sources(tmp_path):
    cfg = load_config(overrides={"source": {"target_width": 320}})
    _check(pb.source_frames(_folder(tmp_path), cfg))


def test_eval_label_frames_come_from_io_sources(tmp_path):
    cfg = load_config(overrides={"source": {"target_width": 320}})
    _check(list(label_frames([], str(_folder(tmp_path)), cfg)))


def test_guidance_video_frames_come_from_io_sources():
    video = shared_path("data", "video", "shakib75bd_test_video2.mp4")
    cfg = load_config(overrides={"source": {"target_width": 320, "skip": 2}})
    frames = list(islice(video_frames(video, cfg), 2))
    assert [f.index for f in frames] == [0, 2]
    assert frames[0].raw_size is not None and frames[0].image.shape[1] == 320
