"""Frame sources: camera, video file, image folder/glob, stream URL, GStreamer pipeline, stereo.

``open_source(spec, config.source)`` checks the source *before* processing starts
(a path that does not exist, a file OpenCV cannot decode, an unreachable stream
all raise :class:`~clearway.errors.SourceError`) and returns a :class:`Source`:

* ``source.frames()`` yields :class:`~clearway.types.Frame` objects, resized to
  ``target_width`` (bicubic, aspect kept), every ``skip``-th frame, optionally grey.
* **Files** (video, images) are read in order on the caller's thread; nothing is
  dropped. ``Frame.timestamp`` is media time in seconds.
* **Live** sources (camera, URL, GStreamer) are read on their own thread with
  latest-frame semantics: a frame not consumed before the next one arrives is
  dropped and counted. ``Frame.timestamp`` is ``time.monotonic()`` at capture.
  A live source that fails is reopened with exponential backoff and the gap is
  recorded in ``source.stats.gaps`` (and reported through ``on_event``).
* ``source.stats`` counts frames read, yielded, skipped and dropped.

Spec strings: ``"0"`` (camera index), ``"walk.mp4"``, ``"frames/"``, ``"frames/*.png"``,
``"rtsp://host/stream"``, ``"http://host/video.mjpg"``, ``"file:///path/video.mp4"``,
``"v4l2src ! videoconvert ! appsink"`` (needs OpenCV built with GStreamer).
Stereo: ``right=`` a second spec (two files or two cameras, read in lock-step), or
``config.stereo_layout = "side_by_side"`` (left half / right half of each frame).
"""

from __future__ import annotations

import glob as _glob
import os
import queue
import re
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol
from urllib.parse import urlparse

import numpy as np

from ..config import SourceConfig, field_default
from ..errors import SourceError
from ..types import Frame
from .decode import DEFAULT_MAX_PIXELS, IMAGE_SUFFIXES, check_pixels, decode_image

STREAM_SCHEMES = ("rtsp", "rtsps", "rtmp", "http", "https", "udp", "tcp")
_DEFAULT_PORTS = {"rtsp": 554, "rtsps": 322, "rtmp": 1935, "http": 80, "https": 443}


class Reader(Protocol):
    """What a source reads from: ``cv2.VideoCapture`` has this interface."""

    def read(self) -> tuple[bool, np.ndarray | None]: ...

    def release(self) -> None: ...


@dataclass
class SourceStats:
    """Counters of one source. ``gaps`` lists live outages: ``{"start_s", "duration_s", "reason", "attempts"}``."""

    read: int = 0
    yielded: int = 0
    skipped: int = 0
    dropped: int = 0
    failed: int = 0
    reopens: int = 0
    gaps: list[dict[str, Any]] = field(default_factory=list)
    expected: int | None = None
    ended_early: bool = False
    error: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


# --------------------------------------------------------------------------- pre-processing


def resize_to_width(image: np.ndarray, width: int | None) -> np.ndarray:
    """Scale ``image`` to ``width`` pixels wide keeping the aspect ratio (bicubic); no-op if already that wide."""
    import cv2

    if width is None or image.shape[1] == width:
        return image
    height = max(2, round(image.shape[0] * width / image.shape[1]))
    return cv2.resize(image, (int(width), int(height)), interpolation=cv2.INTER_CUBIC)


def to_gray(image: np.ndarray) -> np.ndarray:
    import cv2

    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


def prepare_image(image: np.ndarray, target_width: int | None,
                  grayscale: bool = field_default(SourceConfig, "grayscale")) -> np.ndarray:
    """The pre-processing of every source frame: :func:`resize_to_width`, then :func:`to_gray` if ``grayscale``."""
    image = resize_to_width(image, target_width)
    return to_gray(image) if grayscale else image


def split_side_by_side(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left and right halves of a side-by-side stereo frame (odd widths drop the last column)."""
    half = image.shape[1] // 2
    return image[:, :half], image[:, half : 2 * half]


# --------------------------------------------------------------------------- readers


class ImageSequenceReader:
    """Reads a sorted list of image files like a video; an unreadable file raises :class:`SourceError`.

    Sizes are checked against ``max_pixels`` from the file header before decoding; ``damage`` holds
    what the decoder silently filled in for the last image (a truncated JPEG/PNG), else ``None``.
    """

    def __init__(self, paths: list[Path], fps: float = 30.0, max_pixels: int = DEFAULT_MAX_PIXELS):
        self.paths = paths
        self.fps = fps
        self.max_pixels = max_pixels
        self.damage: str | None = None
        self._i = 0

    @property
    def frame_count(self) -> int:
        return len(self.paths)

    def read(self) -> tuple[bool, np.ndarray | None]:
        import cv2

        if self._i >= len(self.paths):
            return False, None
        path = self.paths[self._i]
        self._i += 1
        self.damage = None
        image, self.damage = decode_image(path, self.max_pixels, cv2.IMREAD_COLOR)
        return True, image

    def release(self) -> None:
        self._i = len(self.paths)


class PairReader:
    """Reads two readers in lock-step; ``read()`` returns ``(ok, (left, right))``."""

    def __init__(self, left: Reader, right: Reader):
        self.left, self.right = left, right

    def read(self) -> tuple[bool, Any]:
        ok_l, img_l = self.left.read()
        ok_r, img_r = self.right.read()
        if not (ok_l and ok_r):
            return False, None
        return True, (img_l, img_r)

    def release(self) -> None:
        self.left.release()
        self.right.release()


def _capture(target: int | str, api: int | None = None, open_timeout_ms: int = 5000) -> Any:
    import cv2

    params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, open_timeout_ms, cv2.CAP_PROP_READ_TIMEOUT_MSEC, open_timeout_ms]
    cap = cv2.VideoCapture(target, api if api is not None else cv2.CAP_ANY, params)
    return cap


# --------------------------------------------------------------------------- spec parsing


@dataclass(frozen=True)
class SourceSpec:
    """A parsed source string: ``kind`` is camera, video, images, stream or gstreamer."""

    kind: str
    target: Any
    name: str

    @property
    def live(self) -> bool:
        return self.kind in ("camera", "stream", "gstreamer")


def parse_spec(spec: str | int | os.PathLike[str]) -> SourceSpec:
    """Classify a source string and check what can be checked without opening it."""
    if isinstance(spec, int) or (isinstance(spec, str) and spec.strip().isdigit()):
        index = int(spec)
        return SourceSpec("camera", index, f"camera:{index}")
    text = os.fspath(spec).strip()
    if not text:
        raise SourceError("empty source")
    if "!" in text and "://" not in text:
        return SourceSpec("gstreamer", text, "gstreamer")
    parsed = urlparse(text)
    if parsed.scheme == "file":
        text = parsed.path
    elif parsed.scheme in STREAM_SCHEMES:
        if not parsed.hostname:
            raise SourceError(f"stream URL without a host: {text}")
        return SourceSpec("stream", text, text)
    elif len(parsed.scheme) > 1 and "://" in text:
        raise SourceError(f"unsupported URL scheme '{parsed.scheme}' in {text}; use one of {', '.join(STREAM_SCHEMES)}")
    if any(ch in text for ch in "*?["):
        paths = sorted(Path(p) for p in _glob.glob(text) if p.lower().endswith(IMAGE_SUFFIXES))
        if not paths:
            raise SourceError(f"no images match {text}")
        return SourceSpec("images", paths, text)
    path = Path(text).expanduser()
    if not path.exists():
        raise SourceError(f"source not found: {path}")
    if path.is_dir():
        paths = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not paths:
            raise SourceError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in folder {path}")
        return SourceSpec("images", paths, str(path))
    if path.suffix.lower() in IMAGE_SUFFIXES:
        return SourceSpec("images", [path], str(path))
    return SourceSpec("video", path, str(path))


def _check_reachable(url: str, timeout_s: float = 2.0) -> None:
    """Fail fast with a clear message when a stream's host:port does not accept connections."""
    parsed = urlparse(url)
    if parsed.scheme not in _DEFAULT_PORTS:
        return
    port = parsed.port or _DEFAULT_PORTS[parsed.scheme]
    try:
        with socket.create_connection((parsed.hostname, port), timeout=timeout_s):
            pass
    except OSError as exc:
        raise SourceError(f"stream {url} is unreachable ({parsed.hostname}:{port}: {exc})") from None


def _check_capture_size(cap: Any, name: str, max_pixels: int) -> None:
    """Refuse a video/camera whose frame size (from the container / driver) exceeds ``max_pixels``."""
    try:
        w, h = int(cap.get(3)), int(cap.get(4))  # CAP_PROP_FRAME_WIDTH / HEIGHT
    except Exception:
        return
    if w > 0 and h > 0:
        try:
            check_pixels((w, h), max_pixels, name)
        except SourceError:
            cap.release()
            raise


def reader_factory(spec: SourceSpec, open_timeout_s: float = 5.0,
                   max_pixels: int = DEFAULT_MAX_PIXELS) -> Callable[[], Reader]:
    """A function that opens a fresh reader for ``spec`` (called again to reopen a live source)."""
    import cv2

    def open_video() -> Reader:
        cap = _capture(str(spec.target), open_timeout_ms=int(open_timeout_s * 1e3))
        if not cap.isOpened():
            raise SourceError(f"cannot open {spec.target} as a video (not a video file, or an unsupported codec)")
        _check_capture_size(cap, f"video {spec.target}", max_pixels)
        return cap

    def open_camera() -> Reader:
        cap = _capture(spec.target, open_timeout_ms=int(open_timeout_s * 1e3))
        if not cap.isOpened():
            raise SourceError(f"cannot open camera {spec.target}")
        return cap

    def open_stream() -> Reader:
        _check_reachable(spec.target, min(open_timeout_s, 2.0))
        cap = _capture(spec.target, cv2.CAP_FFMPEG, open_timeout_ms=int(open_timeout_s * 1e3))
        if not cap.isOpened():
            raise SourceError(f"cannot open stream {spec.target}")
        return cap

    def open_gstreamer() -> Reader:
        if not re.search(r"GStreamer:\s+YES", cv2.getBuildInformation()):
            raise SourceError("this OpenCV build has no GStreamer support; install an OpenCV built with GStreamer")
        cap = cv2.VideoCapture(spec.target, cv2.CAP_GSTREAMER)
        if not cap.isOpened():
            raise SourceError(f"cannot open GStreamer pipeline: {spec.target}")
        return cap

    def open_images() -> Reader:
        return ImageSequenceReader(list(spec.target), max_pixels=max_pixels)

    return {"video": open_video, "camera": open_camera, "stream": open_stream,
            "gstreamer": open_gstreamer, "images": open_images}[spec.kind]


# --------------------------------------------------------------------------- Source


@dataclass
class _Failure:
    """An exception raised on the prefetch thread, re-raised in the consumer."""

    exc: BaseException


class Source:
    """A frame source; use :func:`open_source` to make one.

    Args:
        open_reader: opens a fresh :class:`Reader` (called once, and again to reopen a live source).
        live: read on a background thread with latest-frame semantics and reopen on failure.
        name: shown in logs and ``Frame.source``.
        target_width, skip, grayscale, stereo_layout: pre-processing, as in :class:`~clearway.config.SourceConfig`.
        reopen, max_backoff_s: reopen a failing live source, waiting 0.05 s doubling up to ``max_backoff_s``
            (the doubling carries over reopens until the source has run for 5 s).
        fps: media frame rate for file timestamps (read from the file when known).
        prefetch: frames a file source decodes ahead on its reader thread (0 = in the caller's thread).
        on_event: called with a dict for a gap or a reopen (from the reader thread).
    """

    def __init__(self, open_reader: Callable[[], Reader], *, live: bool = False, name: str = "",
                 target_width: int | None = field_default(SourceConfig, "target_width"),
                 skip: int = field_default(SourceConfig, "skip"),
                 grayscale: bool = field_default(SourceConfig, "grayscale"),
                 stereo_layout: str = field_default(SourceConfig, "stereo_layout"),
                 reopen: bool = field_default(SourceConfig, "reopen"),
                 max_backoff_s: float = field_default(SourceConfig, "reopen_max_backoff_s"),
                 fps: float | None = None, frame_count: int | None = None,
                 prefetch: int = field_default(SourceConfig, "prefetch"),
                 on_event: Callable[[dict[str, Any]], None] | None = None):
        self._open_reader = open_reader
        self.live = live
        self.name = name
        self.target_width = target_width
        self.skip = max(1, int(skip))
        self.grayscale = grayscale
        self.stereo_layout = stereo_layout
        self.reopen = reopen
        self.max_backoff_s = max_backoff_s
        self.on_event = on_event
        self.prefetch = max(0, int(prefetch))
        self.stats = SourceStats()
        self._closed = threading.Event()
        self._reader: Reader | None = open_reader()  # raises SourceError before any processing
        self.fps = fps or self._reader_prop("fps", 5) or 30.0
        self.frame_count = frame_count if frame_count is not None else self._reader_prop("frame_count", 7)
        if self.frame_count is not None and self.frame_count <= 0:
            self.frame_count = None
        self.stats.expected = None if live else self.frame_count
        self._cond = threading.Condition()
        self._latest: tuple[int, float, Any] | None = None
        self._finished = False
        self._thread: threading.Thread | None = None
        self._t0 = time.monotonic()
        self._next_delay = 0.05
        self._reopened_at = self._t0

    def _reader_prop(self, attr: str, cv_prop: int) -> float | None:
        reader = self._reader
        if hasattr(reader, attr):
            return getattr(reader, attr)
        get = getattr(reader, "get", None)
        if callable(get):
            try:
                value = float(get(cv_prop))
            except Exception:
                return None
            if attr == "frame_count":
                return int(value) if value > 0 else None
            return value if value > 0 else None
        return None

    # ------------------------------------------------------------------ frames

    @property
    def expected_frames(self) -> int | None:
        """How many frames :meth:`frames` will yield for a file (``None`` when unknown or live)."""
        if self.live or self.frame_count is None:
            return None
        return (self.frame_count + self.skip - 1) // self.skip

    def _damage(self) -> str | None:
        reader = self._reader
        if isinstance(reader, PairReader):
            reader = reader.left
        return getattr(reader, "damage", None)

    def _make_frame(self, index: int, timestamp: float, raw: Any, damage: str | None = None) -> Frame:
        if isinstance(raw, tuple):
            left, right = raw
        elif self.stereo_layout == "side_by_side":
            left, right = split_side_by_side(raw)
        else:
            left, right = raw, None
        raw_size = None if left is None else (int(left.shape[1]), int(left.shape[0]))
        left = prepare_image(left, self.target_width, self.grayscale)
        if right is not None:
            right = prepare_image(right, self.target_width, self.grayscale)
        return Frame(left, index=index, timestamp=timestamp, right=right, source=self.name, raw_size=raw_size,
                     decode_error=damage, live=self.live)

    def frames(self) -> Iterator[Frame]:
        """Yield frames until the source ends or :meth:`close` is called.

        Files are decoded on a reader thread up to ``prefetch`` frames ahead (in order, nothing
        dropped), so decoding overlaps with processing; ``prefetch = 0`` reads in the caller's thread.
        """
        if self.live:
            return self._live_frames()
        return self._prefetched(self._file_frames()) if self.prefetch > 0 else self._file_frames()

    def _prefetched(self, frames: Iterator[Frame]) -> Iterator[Frame]:
        items: queue.Queue = queue.Queue(maxsize=self.prefetch)
        stop = threading.Event()
        end = object()

        def put(item: Any) -> bool:
            while not (stop.is_set() or self._closed.is_set()):
                try:
                    items.put(item, timeout=0.05)
                    return True
                except queue.Full:
                    continue
            return False

        def produce() -> None:
            try:
                for frame in frames:
                    if not put(frame):
                        return
                put(end)
            except BaseException as exc:  # handed to the consumer, raised there
                put(_Failure(exc))

        self._thread = threading.Thread(target=produce, name=f"clearway-prefetch-{self.name}", daemon=True)
        self._thread.start()
        try:
            while True:
                try:
                    item = items.get(timeout=0.1)
                except queue.Empty:
                    if not self._thread.is_alive() and items.empty():
                        return
                    continue
                if item is end:
                    return
                if isinstance(item, _Failure):
                    raise item.exc
                yield item
        finally:
            stop.set()

    def _file_frames(self) -> Iterator[Frame]:
        index = 0
        while not self._closed.is_set() and self._reader is not None:
            try:
                ok, raw = self._reader.read()
            except SourceError as exc:
                if not isinstance(self._reader, ImageSequenceReader):
                    self.stats.error = str(exc)
                    raise
                # one unreadable image in a folder: record it and go on with the next one
                self.stats.failed += 1
                self._emit({"kind": "source_error", "frame": index, "message": str(exc)})
                index += 1
                continue
            if not ok or raw is None:
                # containers' frame counts can be estimates: allow a 1 % (>= 2 frames) shortfall
                if self.frame_count is not None and index < self.frame_count - max(2, self.frame_count // 100):
                    self.stats.ended_early = True
                    self.stats.error = (f"{self.name} ended at frame {index} of {self.frame_count} "
                                        "(file truncated or corrupt)")
                break
            self.stats.read += 1
            if index % self.skip:
                self.stats.skipped += 1
                index += 1
                continue
            frame = self._make_frame(index, index / self.fps, raw, self._damage())
            index += 1
            self.stats.yielded += 1
            yield frame

    # ------------------------------------------------------------------ live

    def _emit(self, event: dict[str, Any]) -> None:
        if self.on_event is not None:
            try:
                self.on_event(event)
            except Exception:  # a broken logger must not kill the reader
                pass

    def _reopen(self, reason: str) -> bool:
        """Reopen after a failure, with backoff; record the gap. False when closed or reopening is off."""
        start = time.monotonic()
        if self._reader is not None:
            try:
                self._reader.release()
            except Exception:
                pass
            self._reader = None
        if not self.reopen:
            self.stats.error = reason
            return False
        delay, attempts = self._next_delay, 0
        while not self._closed.is_set():
            if self._closed.wait(delay):
                break
            attempts += 1
            try:
                self._reader = self._open_reader()
            except Exception:
                delay = min(delay * 2, self.max_backoff_s)
                continue
            gap = {"start_s": round(start - self._t0, 3), "duration_s": round(time.monotonic() - start, 3),
                   "reason": reason, "attempts": attempts}
            # a source that keeps failing right after reopening waits longer each time (no log flood)
            self._next_delay = min(delay * 2, self.max_backoff_s)
            self._reopened_at = time.monotonic()
            self.stats.reopens += 1
            self.stats.gaps.append(gap)
            self._emit({"kind": "source_gap", **gap})
            return True
        return False

    def _reader_loop(self) -> None:
        index = 0
        try:
            while not self._closed.is_set():
                try:
                    ok, raw = self._reader.read() if self._reader is not None else (False, None)
                    reason = "read failed (source disconnected or ended)"
                except Exception as exc:
                    ok, raw, reason = False, None, f"{type(exc).__name__}: {exc}"
                if not ok or raw is None:
                    if self._closed.is_set() or not self._reopen(reason):
                        break
                    continue
                self.stats.read += 1
                if self._next_delay > 0.05 and time.monotonic() - self._reopened_at > 5.0:
                    self._next_delay = 0.05  # stable again for 5 s: start the backoff afresh
                i = index
                index += 1
                if i % self.skip:
                    self.stats.skipped += 1
                    continue
                with self._cond:
                    if self._latest is not None:
                        self.stats.dropped += 1
                    self._latest = (i, time.monotonic(), raw)
                    self._cond.notify_all()
        finally:
            with self._cond:
                self._finished = True
                self._cond.notify_all()

    def _live_frames(self) -> Iterator[Frame]:
        if self._thread is None:
            self._thread = threading.Thread(target=self._reader_loop, name=f"clearway-source-{self.name}",
                                             daemon=True)
            self._thread.start()
        while True:
            with self._cond:
                while self._latest is None and not self._finished and not self._closed.is_set():
                    self._cond.wait(0.1)
                if self._latest is None:
                    return
                index, ts, raw = self._latest
                self._latest = None
            self.stats.yielded += 1
            yield self._make_frame(index, ts, raw)

    # ------------------------------------------------------------------ lifecycle

    def interrupt(self) -> None:
        """Make :meth:`frames` end soon (safe from a signal handler or another thread)."""
        self._closed.set()

    def close(self) -> None:
        """Stop reading and release the device or file (idempotent)."""
        self._closed.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        reader, self._reader = self._reader, None
        if reader is not None:
            try:
                reader.release()
            except Exception:
                pass

    def __enter__(self) -> Source:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __iter__(self) -> Iterator[Frame]:
        return self.frames()


def open_source(spec: str | int | os.PathLike[str], config: Any = None, *, right: str | int | None = None,
                on_event: Callable[[dict[str, Any]], None] | None = None) -> Source:
    """Open and check a source before processing; see the module docstring for ``spec`` strings.

    Args:
        spec: the (left) source.
        config: a :class:`~clearway.config.SourceConfig` (defaults when ``None``).
        right: the right camera/file of a stereo pair (read in lock-step with ``spec``).
        on_event: receives live-source gap events.

    Raises:
        SourceError: the source does not exist, is not a video/image, is unreachable, or
            its first frame cannot be read.
    """
    from ..config import SourceConfig

    cfg = config if config is not None else SourceConfig()
    left = parse_spec(spec)
    layout = cfg.stereo_layout
    if right is not None:
        right_spec = parse_spec(right)
        if right_spec.live != left.live:
            raise SourceError("a stereo pair needs two files or two live sources, not one of each")
        open_l = reader_factory(left, max_pixels=cfg.max_pixels)
        open_r = reader_factory(right_spec, max_pixels=cfg.max_pixels)

        def open_reader() -> Reader:
            reader_l = open_l()
            try:
                return PairReader(reader_l, open_r())
            except Exception:
                reader_l.release()
                raise

        name, live, layout = f"{left.name}+{right_spec.name}", left.live, "pair"
    else:
        if layout == "pair":
            raise SourceError("source.stereo_layout = 'pair' needs a right source (--right)")
        open_reader, name, live = reader_factory(left, max_pixels=cfg.max_pixels), left.name, left.live
    source = Source(open_reader, live=live, name=name, target_width=cfg.target_width, skip=cfg.skip,
                    grayscale=cfg.grayscale, stereo_layout=layout, reopen=cfg.reopen,
                    max_backoff_s=cfg.reopen_max_backoff_s, prefetch=cfg.prefetch, on_event=on_event)
    if not live:
        _probe_first_frame(source, open_reader)
    if isinstance(source._reader, PairReader):
        source.frame_count = _min_count(source._reader)
        source.stats.expected = None if live else source.frame_count
    return source


def _min_count(pair: PairReader) -> int | None:
    counts = []
    for r in (pair.left, pair.right):
        n = getattr(r, "frame_count", None)
        if n is None and hasattr(r, "get"):
            n = int(r.get(7)) or None
        counts.append(n)
    return None if None in counts else min(counts)


def _probe_first_frame(source: Source, open_reader: Callable[[], Reader]) -> None:
    """Read the first decodable frame of a file to catch undecodable files, then rewind by reopening.

    In an image folder a bad file is skipped here as it is later in the run (recorded as a
    ``source_error``): the folder is refused only when no file in it decodes.
    """
    reader = source._reader
    errors: list[str] = []
    ok, raw = False, None
    while True:
        try:
            ok, raw = reader.read()
            break
        except SourceError as exc:
            errors.append(str(exc))
            if not isinstance(reader, ImageSequenceReader) and not (
                    isinstance(reader, PairReader) and isinstance(reader.left, ImageSequenceReader)):
                break
    if not ok or raw is None:
        source.close()
        if len(errors) == 1 and "source.max_pixels" in errors[0]:
            raise SourceError(errors[0])  # the size limit says everything
        why = f": {errors[0]}" + (f" (and {len(errors) - 1} more)" if len(errors) > 1 else "") if errors else ""
        raise SourceError(f"cannot read a frame from {source.name} (not a video or image, or an unsupported "
                          f"codec){why}")
    if isinstance(raw, tuple) and raw[0].shape[:2] != raw[1].shape[:2]:
        source.close()
        raise SourceError(f"stereo pair {source.name}: left {raw[0].shape[1]}x{raw[0].shape[0]} and right "
                          f"{raw[1].shape[1]}x{raw[1].shape[0]} differ in size")
    reader.release()
    source._reader = open_reader()
