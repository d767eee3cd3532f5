"""``--mcap out.mcap``: a ROS 2 MCAP recording (profile ``ros2``, ``ros2msg`` schemas, CDR messages).

Foxglove opens the file as it is; ``ros2 bag play out.mcap`` (rosbag2 with the MCAP storage plugin,
Iron and later, or Humble with ``-s mcap``) plays it. Every message's log and publish time is its
frame's stamp (Unix ns). Chunks are zstd-compressed (``bridges.mcap_compression``); the file is
indexed and valid only after :meth:`McapRecorder.close` (the run loop closes it on every exit path,
Ctrl-C included). Channels carry the ``offered_qos_profiles`` metadata the ``ros2`` profile asks for.
"""

from __future__ import annotations

import os
from typing import Any

from ..errors import OutputError, require
from .encoded import EncodedFrame
from .ros_schemas import TOPICS, Topic, msgdef, offered_qos_profiles


class McapRecorder:
    """Write :class:`~.encoded.EncodedFrame` messages to one MCAP file."""

    name = "mcap"

    def __init__(self, path: str | os.PathLike[str], *, prefix: str = "/clearway", compression: str = "zstd",
                 metadata: dict[str, str] | None = None):
        from ..io.outputs import check_writable

        mcap_writer = require("mcap.writer", "ros", "the MCAP recording (--mcap)")
        require("mcap_ros2", "ros", "the MCAP recording (--mcap)")
        self.path = check_writable(path, "MCAP")
        self.prefix = prefix
        kinds = {"zstd": mcap_writer.CompressionType.ZSTD, "lz4": mcap_writer.CompressionType.LZ4,
                 "none": mcap_writer.CompressionType.NONE}
        try:
            self._fh = open(self.path, "wb")  # closed in close()
        except OSError as exc:
            raise OutputError(f"cannot write MCAP output {self.path}: {exc.strerror or exc}") from None
        self._writer = mcap_writer.Writer(self._fh, compression=kinds[compression])
        self._writer.start(profile="ros2", library="clearway")
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self.messages = 0
        self.frames = 0
        for topic in TOPICS:
            self._channel(topic)
        if metadata:
            self._writer.add_metadata("clearway", {str(k): str(v) for k, v in metadata.items()})

    def _channel(self, topic: Topic) -> int:
        if topic.key not in self._channels:
            schema_id = self._writer.register_schema(topic.datatype, "ros2msg", msgdef(topic.datatype).encode())
            self._channels[topic.key] = self._writer.register_channel(
                topic=topic.name(self.prefix), message_encoding="cdr", schema_id=schema_id,
                metadata={"offered_qos_profiles": offered_qos_profiles(topic.reliable)})
            self._sequence[topic.key] = 0
        return self._channels[topic.key]

    def publish(self, frame: EncodedFrame) -> None:
        if self._writer is None:
            raise OutputError(f"MCAP output {self.path} is closed")
        for topic, data in frame.messages:
            channel = self._channel(topic)
            seq = self._sequence[topic.key]
            self._sequence[topic.key] = seq + 1
            self._writer.add_message(channel_id=channel, log_time=frame.stamp_ns,
                                     publish_time=frame.stamp_ns, sequence=seq, data=data)
            self.messages += 1
        self.frames += 1

    def stats(self) -> dict[str, Any]:
        return {"path": str(self.path), "frames": self.frames, "messages": self.messages}

    def close(self) -> None:
        """Write the summary and index, close the file (idempotent)."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            try:
                writer.finish()
            finally:
                self._fh.close()
