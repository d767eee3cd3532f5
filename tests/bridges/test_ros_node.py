"""The rclpy node bridge: runs only where a ROS 2 install is sourced; elsewhere it skips with the reason."""

from __future__ import annotations

import time

import pytest

from clearway.bridges.ros_node import rclpy_available
from clearway.config import Config
from clearway.errors import MissingExtraError

from support.bridges import make_result

REASON = rclpy_available()


@pytest.mark.skipif(REASON is None, reason="rclpy is importable here")
def test_without_rclpy_the_node_is_a_clear_error():
    from clearway.bridges.stage import build

    with pytest.raises(MissingExtraError, match="rclpy"):
        build(Config.model_validate({"bridges": {"ros_node": True}}))


@pytest.mark.skipif(REASON is not None, reason=REASON or "")
def test_node_publishes_the_topics_to_a_subscriber():  # pragma: no cover - needs a ROS 2 install
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rosidl_runtime_py.utilities import get_message

    from clearway.bridges.stage import build

    stage = build(Config.model_validate({"bridges": {"ros_node": True}}))
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("clearway_test", context=ctx)
    got = []
    node.create_subscription(get_message("std_msgs/msg/String"), "/clearway/decision", got.append, 10)
    node.create_subscription(get_message("nav_msgs/msg/OccupancyGrid"), "/clearway/grid", got.append, 10)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    deadline = time.monotonic() + 10
    i = 0
    while len(got) < 4 and time.monotonic() < deadline:
        stage(make_result(i, i / 10))
        i += 1
        executor.spin_once(timeout_sec=0.1)
    stage.close()
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    assert len(got) >= 4
