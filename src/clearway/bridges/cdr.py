"""CDR (de)serialisation of the message dicts of :mod:`.ros_messages` (extra ``ros``).

Encoding goes through ``rosbags``' generated serialisers: each type of :mod:`.ros_schemas` is
registered in a ``rosbags`` type store from its ``ros2msg`` text (so what is written is exactly what
the schema in the file says), and a converter compiled once per type turns a message dict into the
store's message objects (numeric arrays become numpy arrays, written in one copy). The bytes are
identical to ``mcap-ros2-support``'s dynamic serialiser (``tests/bridges/test_golden.py``), at about
0.55x its CPU for a frame with a dozen detections (docs/robotics.md). Decoding stays with ``mcap-ros2-support``,
the reader the MCAP tools use.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable
from functools import cache
from typing import Any

import numpy as np

from ..errors import require
from .ros_schemas import TOPICS, msgdef, split_msgdef

_NUMPY = {"bool": np.bool_, "byte": np.uint8, "char": np.uint8, "uint8": np.uint8, "int8": np.int8,
          "uint16": np.uint16, "int16": np.int16, "uint32": np.uint32, "int32": np.int32,
          "uint64": np.uint64, "int64": np.int64, "float32": np.float32, "float64": np.float64}


def typestore(schemas: Iterable[tuple[str, str]], extra: str = "ros") -> Any:
    """A ``rosbags`` type store with every type of ``schemas`` = ``(pkg/msg/Type, ros2msg text as
    written to an MCAP file)`` registered, nested ``MSG:`` sections included."""
    typesys = require("rosbags.typesys", extra, "ROS 2 (CDR) message encoding")
    store = typesys.get_typestore(typesys.Stores.EMPTY)
    types: dict[str, Any] = {}
    for datatype, text in schemas:
        for name, own in split_msgdef(datatype, text).items():
            types.update(typesys.get_types_from_msg(own, name))
    store.register(types)
    return store


@cache
def _store(extra: str = "ros") -> Any:
    """The type store of every published type, from the schemas written to the file."""
    return typestore(((t.datatype, msgdef(t.datatype)) for t in TOPICS), extra)


@cache
def _converter(datatype: str, extra: str = "ros") -> Callable[[dict[str, Any]], Any]:
    """``message dict -> rosbags message object`` for ``datatype``, built once from the type's fields."""
    from rosbags.interfaces import Nodetype

    store = _store(extra)
    cls = store.types[datatype]
    order = [name for name, _ in store.fielddefs[datatype][1]]
    if [f.name for f in dataclasses.fields(cls)][: len(order)] != order:  # the converter passes them by position
        raise RuntimeError(f"rosbags' {datatype} class does not take its fields in the schema's order")
    steps: list[tuple[str, Callable[[Any], Any] | None]] = []
    for name, (kind, sub) in store.fielddefs[datatype][1]:
        if kind == Nodetype.NAME:  # a nested message
            steps.append((name, _converter(sub, extra)))
        elif kind == Nodetype.BASE:  # a primitive or a string: as given
            steps.append((name, None))
        else:  # a fixed array or a sequence
            (elem_kind, elem), _size = sub
            if elem_kind == Nodetype.NAME:
                conv = _converter(elem, extra)
                steps.append((name, lambda v, c=conv: [c(x) for x in v]))
            elif elem_kind == Nodetype.BASE and elem[0] in _NUMPY:
                dtype = _NUMPY[elem[0]]
                steps.append((name, lambda v, d=dtype: np.frombuffer(v, d) if isinstance(v, (bytes, bytearray))
                              else np.asarray(v, d)))
            else:  # strings
                steps.append((name, list))

    def convert(message: dict[str, Any]) -> Any:  # positional: the fields in the type's order
        return cls(*[message[name] if conv is None else conv(message[name]) for name, conv in steps])

    return convert


@cache
def encoder(datatype: str, extra: str = "ros") -> Callable[[dict[str, Any]], bytes]:
    """``message dict -> CDR bytes`` (little-endian, with the 4-byte encapsulation header) for ``datatype``."""
    store, convert = _store(extra), _converter(datatype, extra)

    def encode_one(message: dict[str, Any]) -> bytes:
        return store.serialize_cdr(convert(message), datatype).tobytes()

    return encode_one


@cache
def decoder(datatype: str, extra: str = "ros") -> Callable[[bytes], Any]:
    """``CDR bytes -> message object`` (attributes named like the fields) for ``datatype``."""
    dynamic = require("mcap_ros2._dynamic", extra, "ROS 2 (CDR) message decoding")
    return dynamic.generate_dynamic(datatype, msgdef(datatype))[datatype]


def encode(datatype: str, message: dict[str, Any], extra: str = "ros") -> bytes:
    return encoder(datatype, extra)(message)
