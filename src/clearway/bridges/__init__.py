"""Bridges to the robot and drone ecosystems (optional extras, all off unless asked for).

* :mod:`.ros_schemas` – the ROS 2 message definitions (``ros2msg`` text) and topic names.
* :mod:`.ros_messages` – pure functions: one :class:`~clearway.types.FrameResult` -> ROS 2 messages (dicts).
* :mod:`.cdr` – CDR (de)serialisation of those dicts through ``mcap-ros2-support``.
* :mod:`.worker` – the bounded, never-blocking (or lossless) hand-over thread every bridge uses.
* :mod:`.process` – the worker process that builds, CDR-encodes and records / serves (MCAP, Foxglove) off
  the frame process.
* :mod:`.mcap_recorder` – ``--mcap out.mcap``: a ROS 2 MCAP file (extra ``ros``).
* :mod:`.foxglove_live` – ``--foxglove [HOST:PORT]``: the same topics live over the Foxglove WebSocket
  protocol (extra ``foxglove``).
* :mod:`.mavlink` – ``--mavlink udpout:HOST:PORT``: ``OBSTACLE_DISTANCE`` + ``HEARTBEAT`` (extra ``mavlink``).
* :mod:`.ros_node` – an rclpy node publishing the same topics, when a ROS 2 install is sourced.
* :mod:`.stage` – the outputs-group stage that feeds every configured bridge.
"""
