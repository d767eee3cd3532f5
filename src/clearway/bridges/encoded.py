"""One frame's ROS 2 messages, CDR-encoded once and handed to every ROS-speaking bridge."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from ..config import BridgesConfig, field_default
from ..types import FrameResult
from . import cdr
from .ros_messages import Camera, encode_jpeg, frame_messages
from .ros_schemas import TOPIC_BY_KEY, Topic


@dataclass
class EncodedFrame:
    """``messages``: ``(topic, CDR bytes)`` in :data:`~.ros_schemas.TOPICS` order; ``stamp_ns``: Unix ns."""

    index: int
    stamp_ns: int
    messages: list[tuple[Topic, bytes]] = field(default_factory=list)


def encode_frame(result: FrameResult, stamp_ns: int, *, frame_id: str, grid_frame_id: str, hfov_deg: float,
                 image: bool = field_default(BridgesConfig, "image"),
                 jpeg_quality: int = field_default(BridgesConfig, "jpeg_quality"),
                 grid_shape: tuple[int, int] | None = None,
                 extra: str = "ros", pause: Callable[[], None] | None = None) -> EncodedFrame:
    """Build and CDR-encode every topic of ``result`` (the JPEG only when ``image``; an all-unknown
    ``grid_shape`` grid when the frame has none). ``pause`` runs between messages: the bridges thread
    passes ``time.sleep(0)`` there to hand the GIL back to the frame loop between the (pure-Python) CDR
    encodings instead of holding it for the whole frame."""
    jpeg = encode_jpeg(result.frame.image, jpeg_quality) if image else None
    msgs = frame_messages(result, stamp_ns, frame_id=frame_id, grid_frame_id=grid_frame_id,
                          camera=Camera.for_result(result, hfov_deg), jpeg=jpeg, grid_shape=grid_shape)
    out = EncodedFrame(result.frame.index, stamp_ns)
    for key, msg in msgs.items():
        topic = TOPIC_BY_KEY[key]
        out.messages.append((topic, cdr.encode(topic.datatype, msg, extra)))
        if pause is not None:
            pause()
    return out
