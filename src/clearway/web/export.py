"""Downloads of the web app's upload mode: the annotated video as H.264 in MP4, and the JSONL.

Browsers play H.264 (``avc1``) MP4; OpenCV's pip wheels cannot encode it, so
the video is written with PyAV's ``libx264`` (PyAV comes with aiortc, in the
``web`` extra), ``yuv420p``, even frame sizes. The JSONL has one record per
frame, the same ``FrameResult.to_dict()`` as ``clearway run --jsonl``.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import OutputError, require
from ..io.outputs import SCHEMA_VERSION
from ..types import FrameResult


class H264Writer:
    """Write BGR frames into an H.264 MP4 (``libx264``, ``yuv420p``); the size is fixed by the first frame."""

    def __init__(self, path: str | Path, fps: float, crf: int = 23):
        self.path, self.fps, self.crf = Path(path), float(fps), int(crf)
        self._container: Any = None
        self._stream: Any = None
        self.frames = 0

    def _open(self, w: int, h: int) -> None:
        av = require("av", "web", "H.264 video download")
        self._container = av.open(str(self.path), mode="w", options={"movflags": "+faststart"})
        rate = Fraction(self.fps).limit_denominator(1001)
        self._stream = self._container.add_stream("libx264", rate=rate)
        self._stream.width, self._stream.height = w - w % 2, h - h % 2
        self._stream.pix_fmt = "yuv420p"
        self._stream.options = {"crf": str(self.crf), "preset": "veryfast"}

    def write(self, image_bgr: np.ndarray) -> None:
        import av

        if image_bgr.ndim == 2:
            image_bgr = np.repeat(image_bgr[:, :, None], 3, axis=2)
        if self._container is None:
            self._open(image_bgr.shape[1], image_bgr.shape[0])
        w, h = self._stream.width, self._stream.height
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image_bgr[:h, :w]), format="bgr24")
        try:
            for packet in self._stream.encode(frame):
                self._container.mux(packet)
        except av.error.FFmpegError as exc:
            raise OutputError(f"cannot encode H.264 into {self.path}: {exc}") from None
        self.frames += 1

    def close(self) -> None:
        if self._container is None:
            return
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()
        self._container = None


def video_codec(path: str | Path) -> str:
    """The codec name of the first video stream of ``path`` (``"h264"`` for H.264), read by PyAV."""
    av = require("av", "web", "reading a video's codec")
    with av.open(str(path)) as container:
        return container.streams.video[0].codec_context.name


def frame_record(result: FrameResult, source: str) -> dict[str, Any]:
    """One JSONL record (the schema of ``clearway run --jsonl``)."""
    return {"schema": SCHEMA_VERSION, "kind": "frame", "source": source, **result.to_dict()}
