"""Checked image decoding: size from the header before decoding, damage reported, never silent.

* :func:`header_size` reads ``(width, height)`` from the first bytes of a PNG, JPEG, BMP, GIF,
  WebP, TIFF or PNM file without decoding pixels, so a 40000 x 40000 PNG of 1 MB is refused before
  OpenCV allocates 4.8 GB (``source.max_pixels``, default 40 Mpx).
* :func:`decode_image` decodes with OpenCV and reports damage OpenCV fills in silently: a JPEG
  without its end-of-image marker (libjpeg's "Premature end of JPEG file", grey-filled), a PNG
  without its ``IEND`` chunk. The image is returned with the reason, so the frame-health check can
  make it "unusable" (STOP) instead of guiding on grey.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from ..errors import SourceError

DEFAULT_MAX_PIXELS = 40_000_000
#: Image files every folder reader accepts (``clearway run``, eval, datasets, bench, calibrate):
#: what OpenCV decodes and :func:`header_size` sizes. Lower-case; compare with ``path.suffix.lower()``.
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm")


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    i, n = 2, len(data)
    while i + 9 < n:
        if data[i] != 0xFF:
            i += 1
            continue
        marker = data[i + 1]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7 or marker == 0xFF:
            i += 1 if marker == 0xFF else 2
            continue
        length = struct.unpack(">H", data[i + 2:i + 4])[0]
        if marker in (0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF):
            h, w = struct.unpack(">HH", data[i + 5:i + 9])
            return w, h
        i += 2 + length
    return None


def _tiff_size(data: bytes) -> tuple[int, int] | None:
    end = "<" if data[:2] == b"II" else ">"
    try:
        (ifd,) = struct.unpack(end + "I", data[4:8])
        (count,) = struct.unpack(end + "H", data[ifd:ifd + 2])
        w = h = None
        for k in range(count):
            entry = data[ifd + 2 + 12 * k: ifd + 14 + 12 * k]
            tag, typ = struct.unpack(end + "HH", entry[:4])
            value = struct.unpack(end + ("H" if typ == 3 else "I"), entry[8:10] if typ == 3 else entry[8:12])[0]
            if tag == 256:
                w = value
            elif tag == 257:
                h = value
        return (w, h) if w and h else None
    except struct.error:
        return None


def header_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` from an image file's header bytes, ``None`` for an unknown format."""
    try:
        if data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR":
            return struct.unpack(">II", data[16:24])
        if data[:2] == b"\xff\xd8":
            return _jpeg_size(data)
        if data[:2] == b"BM":
            w, h = struct.unpack("<ii", data[18:26])
            return abs(w), abs(h)
        if data[:6] in (b"GIF87a", b"GIF89a"):
            return struct.unpack("<HH", data[6:10])
        if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
            chunk = data[12:16]
            if chunk == b"VP8X":
                w = 1 + int.from_bytes(data[24:27], "little")
                h = 1 + int.from_bytes(data[27:30], "little")
                return w, h
            if chunk == b"VP8L":
                b = int.from_bytes(data[21:25], "little")
                return 1 + (b & 0x3FFF), 1 + ((b >> 14) & 0x3FFF)
            if chunk == b"VP8 ":
                w, h = struct.unpack("<HH", data[26:30])
                return w & 0x3FFF, h & 0x3FFF
        if data[:4] in (b"II*\x00", b"MM\x00*"):
            return _tiff_size(data)
        if data[:1] == b"P" and data[1:2] in b"123456":
            fields = data[2:256].split(b"#")[0].split()
            return int(fields[0]), int(fields[1])
    except (struct.error, ValueError, IndexError):
        return None
    return None


def check_pixels(size: tuple[int, int] | None, max_pixels: int, name: str) -> None:
    """Raise :class:`SourceError` when ``size`` (w, h) has more than ``max_pixels`` pixels."""
    if size is not None and size[0] * size[1] > max_pixels:
        raise SourceError(f"{name} is {size[0]}x{size[1]} = {size[0] * size[1] / 1e6:.1f} Mpx, above the limit of "
                          f"{max_pixels / 1e6:.1f} Mpx (source.max_pixels); it was not decoded")


def damage(data: bytes) -> str | None:
    """What is missing from a JPEG/PNG file whose decoder would fill in silently, else ``None``."""
    if data[:2] == b"\xff\xd8":
        tail = data.rstrip(b"\x00")[-2:]
        if tail != b"\xff\xd9":
            return "truncated JPEG (no end-of-image marker; 'Premature end of JPEG file')"
    elif data[:8] == b"\x89PNG\r\n\x1a\n" and b"IEND" not in data[-16:]:
        return "truncated PNG (no IEND chunk)"
    return None


def decode_image(path: str | Path, max_pixels: int = DEFAULT_MAX_PIXELS,
                 flags: int | None = None) -> tuple[np.ndarray, str | None]:
    """Decode an image file: ``(image, damage or None)``; raises :class:`SourceError` when it cannot.

    The size is checked against ``max_pixels`` from the header before any pixel is decoded.
    """
    import cv2

    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SourceError(f"cannot read image {path}: {exc.strerror or exc}") from None
    check_pixels(header_size(data), max_pixels, f"image {path}")
    try:
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR if flags is None else flags)
    except cv2.error as exc:
        raise SourceError(f"cannot decode image {path}: {str(exc).strip().splitlines()[-1]}") from None
    broken = damage(data)
    if image is None and broken is not None:
        # imdecode gives up on a truncated JPEG where imread fills the rest grey: keep the frame, with the
        # damage named, so frame health makes it a STOP with the reason instead of a silent gap
        image = cv2.imread(str(path), cv2.IMREAD_COLOR if flags is None else flags)
    if image is None:
        raise SourceError(f"cannot decode image {path} (not an image, or damaged{': ' + broken if broken else ''})")
    return image, broken
