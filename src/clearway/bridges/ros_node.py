"""An rclpy node publishing the same topics (when a ROS 2 install is sourced; ``bridges.ros_node = true``).

The node (``clearway``, own rclpy context) publishes the CDR bytes of :mod:`.encoded` as they are
(``Publisher.publish(bytes)``), so ROS 2 subscribers, RViz and ``ros2 bag record`` see exactly the
recorded messages. A topic whose package is not installed (e.g. ``vision_msgs`` or
``foxglove_msgs``) is left out with a warning; QoS is ``depth`` keep-last, best effort for the
image and reliable for the rest.
"""

from __future__ import annotations

import sys
from typing import Any

from ..errors import MissingExtraError, OutputError
from .encoded import EncodedFrame
from .ros_schemas import TOPICS


def rclpy_available() -> str | None:
    """``None`` when rclpy imports, else the reason it does not."""
    try:
        import rclpy  # noqa: F401
        from rosidl_runtime_py.utilities import get_message  # noqa: F401
    except ImportError as exc:
        return f"rclpy is not importable ({exc}); source a ROS 2 install (e.g. /opt/ros/humble/setup.bash)"
    return None


class RosNodeBridge:
    """Publish :class:`~.encoded.EncodedFrame` messages on a ROS 2 node."""

    name = "ros_node"

    def __init__(self, *, prefix: str = "/clearway", node_name: str = "clearway", depth: int = 5):
        reason = rclpy_available()
        if reason is not None:
            raise MissingExtraError(f"the ROS 2 node bridge needs {reason}")
        import rclpy
        from rclpy.context import Context
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosidl_runtime_py.utilities import get_message

        self._context = Context()
        rclpy.init(context=self._context)
        try:
            self._node = rclpy.create_node(node_name, context=self._context)
        except Exception as exc:
            rclpy.shutdown(context=self._context)
            raise OutputError(f"cannot create the ROS 2 node '{node_name}': {exc}") from None
        self._publishers: dict[str, Any] = {}
        self.missing: list[str] = []
        for t in TOPICS:
            try:
                msg_type = get_message(t.datatype)
            except (ModuleNotFoundError, AttributeError, ValueError):
                self.missing.append(t.datatype)
                continue
            reliability = ReliabilityPolicy.RELIABLE if t.reliable else ReliabilityPolicy.BEST_EFFORT
            self._publishers[t.key] = self._node.create_publisher(
                msg_type, t.name(prefix), QoSProfile(depth=depth, reliability=reliability))
        if self.missing:
            print(f"clearway: ROS 2 node: not publishing {', '.join(self.missing)} (package not installed)",
                  file=sys.stderr)
        self.messages = 0
        self.frames = 0

    def publish(self, frame: EncodedFrame) -> None:
        for topic, data in frame.messages:
            pub = self._publishers.get(topic.key)
            if pub is not None:
                pub.publish(data)
                self.messages += 1
        self.frames += 1

    def stats(self) -> dict[str, Any]:
        return {"frames": self.frames, "messages": self.messages, "missing": self.missing}

    def close(self) -> None:
        if self._node is not None:
            import rclpy

            node, self._node = self._node, None
            node.destroy_node()
            rclpy.shutdown(context=self._context)
