import socket
import threading
import time
from http.server import ThreadingHTTPServer

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clearway.config import SourceConfig
from clearway.errors import SourceError
from clearway.io.sources import Source, open_source, parse_spec, resize_to_width, split_side_by_side

from support.fake_stages import FakeLive
from support.media import mjpeg_handler, synthetic, write_avi
from support.paths import shared_path


def write_images(folder, n, w=160, h=120):
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        cv2.imwrite(str(folder / f"{i:04d}.png"), synthetic(i, w, h))
    return folder


def cfg(**kw):
    kw.setdefault("target_width", None)
    return SourceConfig(**kw)


@given(w=st.integers(16, 400), h=st.integers(2, 400), target=st.integers(16, 400))
@settings(max_examples=40, deadline=None)
def test_resize_keeps_aspect(w, h, target):
    out = resize_to_width(np.zeros((h, w, 3), np.uint8), target)
    assert out.shape[1] == target
    assert abs(out.shape[0] - h * target / w) <= 0.5 or out.shape[0] == 2


def test_resize_is_bicubic():
    img = synthetic(3, 200, 100)
    assert np.array_equal(resize_to_width(img, 64), cv2.resize(img, (64, 32), interpolation=cv2.INTER_CUBIC))
    assert resize_to_width(img, 200) is img


def test_video_file_in_order_nothing_dropped(tmp_path):
    path = write_avi(tmp_path / "v.avi", 12)
    with open_source(path, cfg()) as src:
        frames = list(src.frames())
    assert [f.index for f in frames] == list(range(12))
    assert frames[5].timestamp == pytest.approx(5 / 30)
    assert src.stats.dropped == 0 and src.stats.read == 12 and not src.stats.ended_early


def test_skip_resize_grayscale(tmp_path):
    path = write_avi(tmp_path / "v.avi", 10)
    with open_source(str(path), cfg(skip=3, target_width=80, grayscale=True)) as src:
        assert src.expected_frames == 4
        frames = list(src)
    assert [f.index for f in frames] == [0, 3, 6, 9]
    assert frames[0].image.shape == (60, 80)
    assert src.stats.skipped == 6


def test_shared_video_first_frames():
    video = shared_path("data", "video", "shakib75bd_test_video2.mp4")
    with open_source(video, SourceConfig()) as src:
        assert src.frame_count == 682 and src.fps == pytest.approx(30)
        it = src.frames()
        first = [next(it) for _ in range(3)]
    assert first[0].image.shape == (360, 640, 3)  # 854x480 -> 640 wide, aspect kept
    assert first[2].index == 2


def test_image_folder_glob_and_file_url(tmp_path):
    folder = write_images(tmp_path / "imgs", 5)
    (folder / "notes.txt").write_text("not an image")
    with open_source(folder, cfg()) as src:
        assert [f.index for f in src] == [0, 1, 2, 3, 4]
    with open_source(str(folder / "000[1-3].png"), cfg()) as src:
        assert len(list(src)) == 3
    with open_source(f"file://{folder / '0002.png'}", cfg()) as src:
        (frame,) = list(src)
        assert frame.source.endswith("0002.png")


def test_corrupt_image_in_folder_is_reported_and_skipped(tmp_path):
    folder = write_images(tmp_path / "imgs", 4)
    (folder / "0002.png").write_bytes(b"\x89PNG broken")
    events = []
    with open_source(folder, cfg(), on_event=events.append) as src:
        indices = [f.index for f in src]
    assert indices == [0, 1, 3]
    assert events and events[0]["kind"] == "source_error" and events[0]["frame"] == 2
    assert src.stats.failed == 1


def test_truncated_file_ends_early(tmp_path):
    path = write_avi(tmp_path / "v.avi", 40)
    data = path.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    with open_source(cut, cfg()) as src:
        n = len(list(src))
    assert 0 < n < 40
    assert src.stats.ended_early and "truncated" in src.stats.error


def test_stereo_pair_and_side_by_side(tmp_path):
    left = write_images(tmp_path / "l", 3)
    right = write_images(tmp_path / "r", 4)
    with open_source(left, cfg(), right=right) as src:
        frames = list(src)
    assert len(frames) == 3 and all(f.is_stereo for f in frames)
    assert src.frame_count == 3
    sbs = write_avi(tmp_path / "sbs.avi", 2, w=320, h=120)
    with open_source(sbs, cfg(stereo_layout="side_by_side")) as src:
        f = next(iter(src))
    assert f.image.shape == (120, 160, 3) and f.right.shape == (120, 160, 3)
    img = synthetic(1, 321, 10)
    left_half, r = split_side_by_side(img)
    assert left_half.shape == r.shape == (10, 160, 3) and np.array_equal(r, img[:, 160:320])


def test_stereo_size_mismatch(tmp_path):
    write_images(tmp_path / "l", 2)
    write_images(tmp_path / "r", 2, w=100)
    with pytest.raises(SourceError, match="differ in size"):
        open_source(tmp_path / "l", cfg(), right=tmp_path / "r")


def closed_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.mark.parametrize("make, match", [
    (lambda p: p / "missing.mp4", "not found"),
    (lambda p: (p / "x.mp4").write_text("hello") and p / "x.mp4", "cannot"),
    (lambda p: (p / "x.txt").write_text("hello") and p / "x.txt", "cannot"),
    (lambda p: (p / "empty").mkdir() or p / "empty", "no images"),
    (lambda p: str(p / "*.png"), "no images match"),
    (lambda p: f"http://127.0.0.1:{closed_port()}/video.mjpg", "unreachable"),
    (lambda p: f"rtsp://127.0.0.1:{closed_port()}/live", "unreachable"),
    (lambda p: "ftp://127.0.0.1/x.mp4", "unsupported URL scheme"),
    (lambda p: "videotestsrc ! appsink", "GStreamer"),
])
def test_bad_sources_fail_before_processing(tmp_path, make, match):
    t0 = time.monotonic()
    with pytest.raises(SourceError, match=match):
        open_source(make(tmp_path), cfg())
    assert time.monotonic() - t0 < 5


def test_parse_spec_kinds(tmp_path):
    assert parse_spec("0").kind == "camera" and parse_spec(2).target == 2
    assert parse_spec("rtsp://cam.local/s").live
    write_avi(tmp_path / "v.avi", 1)
    assert parse_spec(str(tmp_path / "v.avi")).kind == "video"


def test_live_latest_frame_drops_stale_frames():
    src = Source(lambda: FakeLive(period=0.002), live=True, name="fake", target_width=None)
    got = []
    for f in src.frames():
        got.append(f.index)
        time.sleep(0.02)  # a slow consumer
        if len(got) == 8:
            break
    src.close()
    assert got == sorted(got) and len(set(got)) == 8
    assert src.stats.dropped > 10  # frames captured while the consumer was busy
    assert src.stats.read >= src.stats.yielded + src.stats.dropped


def test_live_reopens_with_backoff_and_records_gap():
    counter = {"opens": 0}
    events = []
    src = Source(lambda: FakeLive(fail_after=5, counter=counter), live=True, name="fake", target_width=None,
                 on_event=events.append)
    n = 0
    for _ in src.frames():
        n += 1
        if n == 12:
            break
    src.close()
    assert counter["opens"] >= 3 and src.stats.reopens >= 2
    gap = src.stats.gaps[0]
    assert "camera unplugged" in gap["reason"] and gap["duration_s"] >= 0.05 and gap["attempts"] == 1
    assert src.stats.gaps[1]["duration_s"] >= 0.1  # failing again at once: the backoff grew
    assert events[0]["kind"] == "source_gap"


def test_live_without_reopen_ends():
    src = Source(lambda: FakeLive(fail_after=3), live=True, name="fake", target_width=None, reopen=False)
    frames = list(src.frames())
    assert 1 <= len(frames) <= 3 and "camera unplugged" in src.stats.error
    src.close()


def test_close_stops_reader_thread():
    src = Source(lambda: FakeLive(), live=True, name="fake", target_width=None)
    it = src.frames()
    next(it)
    src.close()
    assert not any(t.name == "clearway-source-fake" and t.is_alive() for t in threading.enumerate())
    assert len(list(it)) <= 1  # at most the frame already captured; then the iterator ends


def test_http_mjpeg_stream_on_loopback_reconnects():
    server = ThreadingHTTPServer(("127.0.0.1", 0), mjpeg_handler())
    threading.Thread(target=server.serve_forever, daemon=True).start()
    url = f"http://127.0.0.1:{server.server_address[1]}/video.mjpg"
    try:
        events = []
        with open_source(url, cfg(target_width=80), on_event=events.append) as src:
            assert src.live
            frames = []
            for f in src.frames():
                frames.append(f)
                if len(frames) == 20:  # more than one connection serves: the source reconnected
                    break
        assert frames[0].image.shape == (60, 80, 3) and frames[0].source == url
        assert [f.index for f in frames] == sorted(f.index for f in frames)
        assert src.stats.reopens >= 1 and events[0]["kind"] == "source_gap"
    finally:
        server.shutdown()
        server.server_close()


def test_live_stereo_pair_of_cameras():
    from clearway.io.sources import PairReader

    src = Source(lambda: PairReader(FakeLive(), FakeLive()), live=True, name="cam0+cam1", target_width=80,
                 stereo_layout="pair")
    it = src.frames()
    frames = [next(it) for _ in range(3)]
    src.close()
    assert all(f.is_stereo and f.image.shape == f.right.shape == (60, 80, 3) for f in frames)


@pytest.mark.parametrize("value", ["none", "off", 0])
def test_target_width_none_keeps_size(value):
    from clearway.config import load_config

    assert load_config(overrides=[f"source.target_width={value}"]).source.target_width is None


class _CountingReader:
    """A file-like reader of ``n`` numbered frames that records which thread decoded each."""

    def __init__(self, n: int, fail_at: int | None = None):
        self.n, self.fail_at, self.i, self.threads = n, fail_at, 0, []

    def read(self):
        self.threads.append(threading.get_ident())
        if self.fail_at is not None and self.i == self.fail_at:
            from clearway.errors import SourceError

            raise SourceError("disk read error")
        if self.i >= self.n:
            return False, None
        img = np.full((8, 8, 3), self.i % 256, np.uint8)
        self.i += 1
        return True, img

    def release(self):
        pass


@pytest.mark.parametrize("prefetch", [0, 4])
def test_file_prefetch_keeps_order_and_decodes_off_thread(prefetch):
    reader = _CountingReader(40)
    src = Source(lambda: reader, name="fake", target_width=None, frame_count=40, prefetch=prefetch)
    frames = list(src.frames())
    src.close()
    assert [f.index for f in frames] == list(range(40))  # in order, nothing dropped
    assert [int(f.image[0, 0, 0]) for f in frames] == list(range(40))
    off_thread = any(t != threading.get_ident() for t in reader.threads)
    assert off_thread == (prefetch > 0)


def test_file_prefetch_forwards_reader_errors():
    from clearway.errors import SourceError

    src = Source(lambda: _CountingReader(40, fail_at=5), name="fake", target_width=None, frame_count=40)
    got = []
    with pytest.raises(SourceError, match="disk read error"):
        for f in src.frames():
            got.append(f.index)
    src.close()
    assert got == [0, 1, 2, 3, 4]
