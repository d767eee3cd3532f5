"""CDR (de)serialisation of the message dicts of :mod:`.ros_messages` (``mcap-ros2-support``, extra ``ros``).

The encoders are generated once per type from the ``ros2msg`` text of :mod:`.ros_schemas`, so what is
written is exactly what the schema in the file says.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from typing import Any

from ..errors import require
from .ros_schemas import msgdef


@cache
def encoder(datatype: str, extra: str = "ros") -> Callable[[Any], bytes]:
    """``message dict -> CDR bytes`` for ``datatype`` (``pkg/msg/Type``)."""
    dynamic = require("mcap_ros2._dynamic", extra, "ROS 2 (CDR) message encoding")
    return dynamic.serialize_dynamic(datatype, msgdef(datatype))[datatype]


@cache
def decoder(datatype: str, extra: str = "ros") -> Callable[[bytes], Any]:
    """``CDR bytes -> message object`` (attributes named like the fields) for ``datatype``."""
    dynamic = require("mcap_ros2._dynamic", extra, "ROS 2 (CDR) message decoding")
    return dynamic.generate_dynamic(datatype, msgdef(datatype))[datatype]


def encode(datatype: str, message: dict[str, Any], extra: str = "ros") -> bytes:
    return bytes(encoder(datatype, extra)(message))
