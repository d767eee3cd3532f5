"""Upload limits of the web app, checked on the file's header before anything is decoded.

An image's size comes from its header (Pillow reads only the header on
``open``); a video's frame size and frame count from its container (OpenCV's
``CAP_PROP_*``, no frame decoded). Too large a file is refused with an
:class:`UploadError` naming the file, its size and the limit's config key.
"""

from __future__ import annotations

import io
from dataclasses import dataclass

from ..errors import InputError


class UploadError(InputError):
    """An upload the server refuses (too large, unreadable)."""


@dataclass(frozen=True)
class VideoPlan:
    """What will be read of an uploaded video."""

    width: int
    height: int
    fps: float
    frames_in_file: int  # as the container says; 0 = unknown
    frames_to_process: int  # at most web.max_video_frames


def image_size(data: bytes, name: str) -> tuple[int, int] | None:
    """``(width, height)`` from the image header; ``None`` when Pillow itself calls it a decompression bomb.

    :class:`UploadError` when it is no image Pillow knows.
    """
    from PIL import Image

    try:
        with Image.open(io.BytesIO(data)) as im:  # reads the header only
            return int(im.width), int(im.height)
    except Image.DecompressionBombError:  # over twice Pillow's own limit (about 179 MP)
        return None
    except Exception as exc:  # Pillow raises several types for garbage
        raise UploadError(f"{name}: not a readable image ({type(exc).__name__})") from None


def check_image(data: bytes, name: str, max_pixels: int) -> tuple[int, int]:
    """The image's ``(width, height)`` when it is within ``max_pixels`` decoded pixels."""
    size = image_size(data, name)
    if size is None:
        raise UploadError(f"{name}: the image is larger than this server decodes "
                          f"({max_pixels / 1e6:.1f} MP, web.max_image_pixels)")
    w, h = size
    if w * h > max_pixels:
        raise UploadError(f"{name}: {w}×{h} = {w * h / 1e6:.1f} megapixels is more than this server decodes "
                          f"({max_pixels / 1e6:.1f} MP, web.max_image_pixels)")
    return w, h


def plan_video(cap, name: str, max_pixels: int, max_frames: int) -> VideoPlan:
    """Check an opened ``cv2.VideoCapture`` against the limits before its first frame is decoded."""
    import cv2

    w = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH) or 0)
    h = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT) or 0)
    if w <= 0 or h <= 0:
        raise UploadError(f"{name}: the video has no frame size in its header")
    if w * h > max_pixels:
        raise UploadError(f"{name}: {w}×{h} frames ({w * h / 1e6:.1f} MP) are larger than this server decodes "
                          f"({max_pixels / 1e6:.1f} MP per frame, web.max_video_pixels)")
    fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
    fps = fps if 0 < fps < 1000 else 30.0
    count = max(0, int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0))
    todo = min(count, max_frames) if count else max_frames
    return VideoPlan(w, h, fps, count, todo)
