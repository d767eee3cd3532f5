"""Packed obstacle grid and the framed message sent over a serial line or UDP.

Bit order (stable, version 1): cell ``(r, c)`` is bit ``i = r * cols + c`` (row-major,
row 0 at the top); bit ``i`` lives in byte ``i // 8`` at bit position ``i % 8``
(**LSB first**). Unused high bits of the last byte are 0. A grid packs into
``ceil(rows * cols / 8)`` bytes (6 bytes for 6x8); the packed bytes are the little-endian
encoding of the integer ``sum(cell_i << i)``.

Message (all multi-byte fields little-endian)::

    offset  size  field
    0       2     magic b"CW" (0x43 0x57)
    2       1     version (1)
    3       1     rows (1..64)
    4       1     cols (1..64)
    5       1     decision code: 0 = none, Action in declaration order from 1 (FORWARD=1 ... STOP=7)
    6       4     frame counter, uint32 (wraps modulo 2**32)
    10      n     grid bits, n = ceil(rows * cols / 8)
    10+n    2     CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of bytes 0 .. 9+n

A 6x8 message is 18 bytes. ``docs/clearway_grid.h`` decodes it in C.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..types import Action, ObstacleGrid
from .projection import check_grid_size

MAGIC = b"CW"
VERSION = 1
HEADER_SIZE = 10
CRC_SIZE = 2
_ACTIONS = list(Action)


def packed_size(rows: int, cols: int) -> int:
    """Bytes of a packed ``rows x cols`` grid: ``ceil(rows * cols / 8)``."""
    rows, cols = check_grid_size(rows, cols)
    return (rows * cols + 7) // 8


def message_size(rows: int, cols: int) -> int:
    """Bytes of a framed message for a ``rows x cols`` grid."""
    return HEADER_SIZE + packed_size(rows, cols) + CRC_SIZE


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor)."""
    return binascii.crc_hqx(data, 0xFFFF)


def decision_code(decision: Action | None) -> int:
    """0 for ``None``, else 1 + the index of the action in :class:`~clearway.types.Action`."""
    return 0 if decision is None else _ACTIONS.index(Action(decision)) + 1


def decision_from_code(code: int) -> Action | None:
    if code == 0:
        return None
    if not 1 <= code <= len(_ACTIONS):
        raise InputError(f"unknown decision code {code} (expected 0..{len(_ACTIONS)})")
    return _ACTIONS[code - 1]


def pack_grid(occupancy: np.ndarray) -> bytes:
    """Pack a ``rows x cols`` bool grid into ``ceil(rows*cols/8)`` bytes (row-major, LSB first)."""
    occ = np.asarray(occupancy)
    if occ.ndim != 2:
        raise InputError(f"occupancy must be a 2-D grid, got shape {occ.shape}")
    check_grid_size(*occ.shape)
    return np.packbits(occ.astype(bool, copy=False), bitorder="little").tobytes()


def unpack_grid(data: bytes, rows: int, cols: int) -> np.ndarray:
    """Inverse of :func:`pack_grid`; raises :class:`InputError` on a wrong length or set padding bits."""
    n = packed_size(rows, cols)
    data = bytes(data)
    if len(data) != n:
        raise InputError(f"packed {rows}x{cols} grid needs {n} bytes, got {len(data)}")
    bits = np.unpackbits(np.frombuffer(data, np.uint8), bitorder="little")
    if bits[rows * cols:].any():
        raise InputError("packed grid has padding bits set (corrupt data?)")
    return bits[: rows * cols].reshape(rows, cols).astype(bool)


@dataclass
class WireMessage:
    """A decoded grid message."""

    version: int
    rows: int
    cols: int
    frame_counter: int
    occupancy: np.ndarray
    decision: Action | None = None

    def to_grid(self) -> ObstacleGrid:
        return ObstacleGrid(self.occupancy)


def encode_message(grid: ObstacleGrid, frame_counter: int, decision: Action | None = None) -> bytes:
    """Frame a grid (and optional decision) as bytes; see the module doc for the layout."""
    occ = grid.occupancy if isinstance(grid, ObstacleGrid) else np.asarray(grid)
    payload = pack_grid(occ)
    if isinstance(frame_counter, bool) or not isinstance(frame_counter, (int, np.integer)) or frame_counter < 0:
        raise InputError(f"frame_counter must be a non-negative integer, got {frame_counter!r}")
    rows, cols = occ.shape
    head = MAGIC + struct.pack("<BBBBI", VERSION, rows, cols, decision_code(decision), int(frame_counter) % 2**32)
    body = head + payload
    return body + struct.pack("<H", crc16(body))


def decode_message(data: bytes) -> WireMessage:
    """Parse and verify a message; raises :class:`InputError` naming what is wrong."""
    data = bytes(data)
    if len(data) < HEADER_SIZE + CRC_SIZE + 1:
        raise InputError(f"grid message too short: {len(data)} bytes")
    if data[:2] != MAGIC:
        raise InputError(f"bad grid message magic {data[:2]!r}, expected {MAGIC!r}")
    version, rows, cols, code, counter = struct.unpack_from("<BBBBI", data, 2)
    if version != VERSION:
        raise InputError(f"unsupported grid message version {version} (this decoder reads {VERSION})")
    check_grid_size(rows, cols)
    want = message_size(rows, cols)
    if len(data) != want:
        raise InputError(f"{rows}x{cols} grid message must be {want} bytes, got {len(data)}")
    (crc,) = struct.unpack_from("<H", data, want - CRC_SIZE)
    if crc != crc16(data[: want - CRC_SIZE]):
        raise InputError(f"grid message checksum mismatch (got 0x{crc:04x}, computed 0x{crc16(data[:-2]):04x})")
    occ = unpack_grid(data[HEADER_SIZE: want - CRC_SIZE], rows, cols)
    return WireMessage(version, rows, cols, counter, occ, decision_from_code(code))
