"""Packed obstacle grid and the framed message sent over a serial line or UDP (wire version 2).

Bit order (stable since version 1): cell ``(r, c)`` is bit ``i = r * cols + c`` (row-major,
row 0 at the top); bit ``i`` lives in byte ``i // 8`` at bit position ``i % 8``
(**LSB first**). Unused high bits of the last byte are 0. A grid packs into
``ceil(rows * cols / 8)`` bytes (6 bytes for 6x8); the packed bytes are the little-endian
encoding of the integer ``sum(cell_i << i)``.

Message, version 2 (all multi-byte fields little-endian)::

    offset  size  field
    0       2     magic b"CW" (0x43 0x57)
    2       1     version (2)
    3       1     flags: bit 0 MAC present, bit 1 FAIL_SAFE (a safe stop: frame error, watchdog,
                  failed output), bit 2 FINAL (the sender is closing: last message of the stream);
                  bits 3-7 are 0
    4       1     rows (1..64)
    5       1     cols (1..64)
    6       1     decision code: 0 = none, Action in declaration order from 1 (FORWARD=1 ... STOP=7)
    7       1     reserved, 0
    8       4     stream id, uint32, random per sender (a run), never 0
    12      4     message counter, uint32: +1 on every message of the stream, repeats included
    16      4     frame index, uint32 (wraps modulo 2**32): the frame the grid comes from
    20      n     grid bits, n = ceil(rows * cols / 8)
    20+n    16    MAC, only when flag bit 0 is set: the first 16 bytes of
                  HMAC-SHA256(key, bytes 0 .. 19+n)
    end-2   2     CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of every byte before it

A 6x8 message is 28 bytes, 44 with the MAC. ``docs/clearway_grid.h`` decodes it in C.

Receiver rules (the C header and :class:`LinkReceiver` implement them): a message that fails
any check is dropped; cells outside the message's grid read as **occupied** (a 3x4 message
never reads as free space to 6x8 firmware); within one stream only a counter newer than the
last accepted one is accepted (repeats and replays are not); a receiver holding a key accepts
only messages whose MAC verifies. The counter is a serial number: "newer" means
``(counter - last) mod 2**32`` in ``1 .. 2**31 - 1``.
"""

from __future__ import annotations

import binascii
import hashlib
import hmac
import secrets
import struct
import threading
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..types import Action, ObstacleGrid
from .projection import check_grid_size

MAGIC = b"CW"
VERSION = 2
HEADER_SIZE = 20
CRC_SIZE = 2
MAC_SIZE = 16
MIN_KEY_BYTES = 16
FLAG_MAC = 0x01
FLAG_FAIL_SAFE = 0x02
FLAG_FINAL = 0x04
_KNOWN_FLAGS = FLAG_MAC | FLAG_FAIL_SAFE | FLAG_FINAL
_HEAD = struct.Struct("<2sBBBBBBIII")
_ACTIONS = list(Action)


def packed_size(rows: int, cols: int) -> int:
    """Bytes of a packed ``rows x cols`` grid: ``ceil(rows * cols / 8)``."""
    rows, cols = check_grid_size(rows, cols)
    return (rows * cols + 7) // 8


def message_size(rows: int, cols: int, mac: bool = False) -> int:
    """Bytes of a framed message for a ``rows x cols`` grid (``mac``: with the 16-byte MAC)."""
    return HEADER_SIZE + packed_size(rows, cols) + (MAC_SIZE if mac else 0) + CRC_SIZE


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor)."""
    return binascii.crc_hqx(data, 0xFFFF)


def mac_tag(key: bytes, data: bytes) -> bytes:
    """The message MAC: HMAC-SHA256(key, data) truncated to its first 16 bytes (RFC 2104 §5)."""
    return hmac.new(key, data, hashlib.sha256).digest()[:MAC_SIZE]


def parse_key(key: str | bytes | None) -> bytes | None:
    """A link key from hex text (or raw bytes); at least 16 bytes. ``None`` stays ``None``."""
    if key is None:
        return None
    if isinstance(key, str):
        try:
            key = bytes.fromhex(key.strip())
        except ValueError:
            raise InputError("the link key must be hexadecimal (e.g. `openssl rand -hex 32`)") from None
    if len(key) < MIN_KEY_BYTES:
        raise InputError(f"the link key must be at least {MIN_KEY_BYTES} bytes ({2 * MIN_KEY_BYTES} hex digits), "
                         f"got {len(key)}")
    return bytes(key)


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
    """A decoded grid message (see the module doc for the fields)."""

    version: int
    rows: int
    cols: int
    frame: int
    occupancy: np.ndarray
    decision: Action | None = None
    stream_id: int = 0
    counter: int = 0
    flags: int = 0

    @property
    def authenticated(self) -> bool:
        """Whether the message carried a MAC (it was verified when a key was given to the decoder)."""
        return bool(self.flags & FLAG_MAC)

    @property
    def fail_safe(self) -> bool:
        return bool(self.flags & FLAG_FAIL_SAFE)

    @property
    def final(self) -> bool:
        return bool(self.flags & FLAG_FINAL)

    def cell(self, row: int, col: int) -> bool:
        """Whether cell ``(row, col)`` is occupied; a cell outside this message's grid reads occupied."""
        if not (0 <= row < self.rows and 0 <= col < self.cols):
            return True
        return bool(self.occupancy[row, col])

    def occupancy_as(self, rows: int, cols: int) -> np.ndarray:
        """The grid read by a ``rows x cols`` receiver: cells beyond this message's grid are occupied."""
        out = np.ones((rows, cols), bool)
        r, c = min(rows, self.rows), min(cols, self.cols)
        out[:r, :c] = self.occupancy[:r, :c]
        return out


def _u32(value: int, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise InputError(f"{what} must be a non-negative integer, got {value!r}")
    return int(value) % 2**32


def encode_message(grid: ObstacleGrid | np.ndarray, frame: int, decision: Action | None = None, *,
                   stream_id: int = 1, counter: int | None = None, flags: int = 0,
                   key: bytes | None = None) -> bytes:
    """Frame a grid (and optional decision) as bytes; see the module doc for the layout.

    Args:
        grid: the occupancy grid (``ObstacleGrid`` or a 2-D bool array).
        frame: the frame index the grid comes from (wraps modulo 2**32).
        decision: the action, ``None`` = no decision.
        stream_id: the sender's stream id (1 .. 2**32-1); :class:`LinkEncoder` draws a random one.
        counter: the message counter (default: ``frame``); :class:`LinkEncoder` counts every message.
        flags: ``FLAG_FAIL_SAFE`` / ``FLAG_FINAL``; ``FLAG_MAC`` is set when ``key`` is given.
        key: shared key (>= 16 bytes): appends the truncated HMAC-SHA256.
    """
    occ = grid.occupancy if isinstance(grid, ObstacleGrid) else np.asarray(grid)
    payload = pack_grid(occ)
    frame = _u32(frame, "frame_counter")
    counter = frame if counter is None else _u32(counter, "counter")
    if not 1 <= int(stream_id) < 2**32:
        raise InputError(f"stream_id must be in 1..2**32-1, got {stream_id!r}")
    if flags & ~(FLAG_FAIL_SAFE | FLAG_FINAL):
        raise InputError(f"unknown message flags 0x{flags:02x}")
    if key is not None:
        key = parse_key(key)
        flags |= FLAG_MAC
    rows, cols = occ.shape
    body = _HEAD.pack(MAGIC, VERSION, flags, rows, cols, decision_code(decision), 0, int(stream_id), counter,
                      frame) + payload
    if key is not None:
        body += mac_tag(key, body)
    return body + struct.pack("<H", crc16(body))


def decode_message(data: bytes, key: bytes | None = None) -> WireMessage:
    """Parse and verify a message; raises :class:`InputError` naming what is wrong.

    With ``key`` a message is accepted only when it carries a MAC made with that key.
    """
    data = bytes(data)
    if len(data) < HEADER_SIZE + CRC_SIZE + 1:
        raise InputError(f"grid message too short: {len(data)} bytes")
    if data[:2] != MAGIC:
        raise InputError(f"bad grid message magic {data[:2]!r}, expected {MAGIC!r}")
    _, version, flags, rows, cols, code, reserved, stream_id, counter, frame = _HEAD.unpack_from(data)
    if version != VERSION:
        raise InputError(f"unsupported grid message version {version} (this decoder reads {VERSION})")
    check_grid_size(rows, cols)
    has_mac = bool(flags & FLAG_MAC)
    want = message_size(rows, cols, has_mac)
    if len(data) != want:
        raise InputError(f"{rows}x{cols} grid message must be {want} bytes, got {len(data)}")
    (crc,) = struct.unpack_from("<H", data, want - CRC_SIZE)
    if crc != crc16(data[: want - CRC_SIZE]):
        raise InputError(f"grid message checksum mismatch (got 0x{crc:04x}, computed 0x{crc16(data[:-2]):04x})")
    if flags & ~_KNOWN_FLAGS or reserved:
        raise InputError(f"grid message has unknown flags 0x{flags:02x} or reserved byte 0x{reserved:02x}")
    if stream_id == 0:
        raise InputError("grid message has stream id 0")
    grid_end = HEADER_SIZE + packed_size(rows, cols)
    if key is not None:
        if not has_mac:
            raise InputError("grid message has no MAC but this receiver requires one (foreign sender?)")
        if not hmac.compare_digest(data[grid_end: grid_end + MAC_SIZE], mac_tag(parse_key(key), data[:grid_end])):
            raise InputError("grid message MAC does not verify (foreign sender or wrong key)")
    occ = unpack_grid(data[HEADER_SIZE: grid_end], rows, cols)
    return WireMessage(version, rows, cols, frame, occ, decision_from_code(code), stream_id, counter, flags)


class LinkEncoder:
    """One sender's stream: a random stream id, a counter that rises on every message, optional key.

    Thread-safe (the frame loop and the watchdog both send). ``encode`` returns the bytes.
    """

    def __init__(self, key: str | bytes | None = None, stream_id: int | None = None):
        self.key = parse_key(key)
        self.stream_id = int(stream_id) if stream_id is not None else 1 + secrets.randbelow(2**32 - 1)
        if not 1 <= self.stream_id < 2**32:
            raise InputError(f"stream_id must be in 1..2**32-1, got {stream_id!r}")
        self._counter = secrets.randbelow(2**16)  # a fresh stream starts anywhere: no cross-run overlap
        self._lock = threading.Lock()

    def encode(self, grid: ObstacleGrid | np.ndarray, frame: int, decision: Action | None = None,
               flags: int = 0) -> bytes:
        with self._lock:
            self._counter = (self._counter + 1) % 2**32
            counter = self._counter
        return encode_message(grid, frame, decision, stream_id=self.stream_id, counter=counter, flags=flags,
                              key=self.key)


def counter_newer(counter: int, last: int) -> bool:
    """Serial-number comparison (RFC 1982, 32 bits): ``counter`` comes after ``last``."""
    return 0 < (counter - last) % 2**32 < 2**31


class LinkReceiver:
    """Receiver-side rules, as firmware should apply them (mirrors ``cw_link_accept`` in the C header).

    Follows one stream at a time. The first valid message picks the stream; within it only a
    newer counter is accepted (a repeat or replay is not). Another stream is taken over only
    when the followed one ended (``FINAL``) or has been silent for ``timeout_s``; a stream that
    was left is never taken back (the last ``remember`` ids are kept), so replaying an old
    run's FORWARD is rejected too. ``safe(now)`` says when the receiver must stop.
    """

    def __init__(self, key: str | bytes | None = None, timeout_s: float = 0.5, remember: int = 4):
        self.key = parse_key(key)
        self.timeout_s = timeout_s
        self.stream_id: int | None = None
        self.last_counter = 0
        self.last_time = float("-inf")
        self.ended = False
        self._left: list[int] = []
        self._remember = remember

    def accept(self, data: bytes, now: float) -> WireMessage | None:
        """The message if it passes every check and is new for the followed stream, else ``None``."""
        try:
            msg = decode_message(data, self.key)
        except InputError:
            return None
        if msg.stream_id == self.stream_id:
            if self.ended or not counter_newer(msg.counter, self.last_counter):
                return None
        else:
            if msg.stream_id in self._left:
                return None
            if self.stream_id is not None and not self.ended and now - self.last_time <= self.timeout_s:
                return None  # a second sender while ours is alive: foreign
            if self.stream_id is not None:
                self._left = [*self._left, self.stream_id][-self._remember:]
        self.stream_id, self.last_counter, self.last_time, self.ended = msg.stream_id, msg.counter, now, msg.final
        return msg

    def safe(self, now: float) -> bool:
        """Whether the receiver must stop: nothing valid for ``timeout_s``, or the stream ended."""
        return self.stream_id is None or self.ended or now - self.last_time > self.timeout_s
