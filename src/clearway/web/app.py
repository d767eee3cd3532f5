"""The clearway Streamlit app (seed 002 §3, Stage 8). Start it with ``clearway web``.

Two modes share one pipeline implementation (:class:`~clearway.pipeline.Pipeline`):

* **Live camera**: the browser camera through streamlit-webrtc; frames go through
  :class:`~clearway.web.live.LiveProcessor` (worker thread, stale frames dropped)
  and come back annotated. A fragment refreshes the decision, the grid, the counters
  and the spoken message every ``web.refresh_s``; when no frame has been processed
  for ``web.stale_after_s`` the page shows and speaks "perception stale → STOP".
* **Upload**: an image or a short video (limits checked on the header, before
  decoding), processed frame by frame with a progress bar; the annotated result,
  the grid, the decision, the timings, and downloads of the annotated H.264 MP4
  and the JSONL.

Every browser session has its own pipeline (:mod:`clearway.web.sessions`, at most
``web.max_sessions``); models are chosen only among those the server offers
(:mod:`clearway.web.model_choices`). Failures are shown as messages, never as
tracebacks (those go to the server log).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import streamlit as st

from clearway.config import PRESETS, Config, WebConfig, deep_merge, load_config, parse_override
from clearway.errors import ClearwayError
from clearway.pipeline import Pipeline
from clearway.types import Frame, FrameResult
from clearway.web import render
from clearway.web.controls import SPEECH_BACKENDS, TARGET_WIDTHS, WebSettings, settings_to_config
from clearway.web.model_choices import ModelChoices, model_choices
from clearway.web.sessions import SessionRegistry, SessionSlot
from clearway.web.speech import BrowserSpeech, browser_speech
from clearway.web.uploads import check_image, plan_video

IMAGE_TYPES = ["jpg", "jpeg", "png", "bmp", "webp"]
VIDEO_TYPES = ["mp4", "avi", "mov", "mkv", "webm"]
log = logging.getLogger("clearway.web")


def _args() -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="clearway web (app)")
    p.add_argument("--preset", default=None)
    p.add_argument("--config", default=None)
    p.add_argument("--set", dest="overrides", action="append", default=[])
    p.add_argument("--loopback-ice", default="auto", choices=["auto", "on", "off"])
    p.add_argument("--dtls-cap", default="auto", choices=["auto", "on", "off"])
    return p.parse_known_args(sys.argv[1:])[0]


def _base_overrides(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if args.config:
        from clearway.config import read_config_file

        out = deep_merge(out, read_config_file(args.config))
    for item in args.overrides:
        out = deep_merge(out, parse_override(item))
    out.pop("preset", None)
    return out


@dataclass
class Server:
    """What the server was started with, shared by every session (read-only)."""

    args: argparse.Namespace
    base_overrides: dict[str, Any]
    start: Config
    detectors: ModelChoices
    depth_models: ModelChoices
    sessions: SessionRegistry

    @property
    def web(self) -> WebConfig:
        return self.start.web


def _session_active(session_id: str) -> bool:
    from streamlit.runtime import Runtime

    try:
        return Runtime.instance().is_active_session(session_id)
    except Exception:  # no runtime (bare mode): only the idle rule
        return True


@st.cache_resource(show_spinner=False)
def _server() -> Server:
    args = _args()
    base = _base_overrides(args)
    start = load_config(preset=args.preset, overrides=base)
    startup = [start.detector.model, start.depth.model]
    for name in PRESETS:  # the presets' own models are offered too
        try:
            cfg = load_config(preset=name)
            startup += [cfg.detector.model, cfg.depth.model]
        except ClearwayError:
            pass
    dirs = list(start.web.model_dirs)
    return Server(args, base, start, model_choices("detect", startup, dirs), model_choices("depth", startup, dirs),
                  SessionRegistry(start.web.max_sessions, start.web.session_idle_s, _session_active))


def _session_id() -> str:
    from streamlit.runtime.scriptrunner import get_script_run_ctx

    ctx = get_script_run_ctx()
    return ctx.session_id if ctx is not None else "bare"


def _select(sb: Any, label: str, options: list[str], value: str, key: str) -> str:
    return sb.selectbox(label, options, index=options.index(value) if value in options else 0, key=key)


def sidebar(server: Server, defaults: WebSettings) -> WebSettings:
    sb = st.sidebar
    sb.header("Settings")
    presets = ["(none)", *PRESETS]
    preset = _select(sb, "Preset", presets, defaults.preset or "(none)", "preset")
    model = _select(sb, "Detector model", server.detectors.options(), server.detectors.label_of(defaults.model),
                    "model")
    det_on = sb.checkbox("Object detection", defaults.detector_enabled, key="detector_enabled")
    width = sb.selectbox("Target width (px, 0 = camera)", TARGET_WIDTHS,
                         index=TARGET_WIDTHS.index(defaults.target_width) if defaults.target_width in TARGET_WIDTHS
                         else 3, key="target_width")
    skip = sb.number_input("Process every n-th frame", 1, 30, defaults.skip, key="skip")
    conf = sb.slider("Confidence threshold", 0.05, 0.95, float(defaults.conf), 0.05, key="conf")
    classes = sb.text_input("Class filter (comma separated, empty = all)", ", ".join(defaults.classes),
                            key="classes")
    depth_on = sb.checkbox("Monocular depth", defaults.depth_enabled, key="depth_enabled")
    depth_model = _select(sb, "Depth model", server.depth_models.options(),
                          server.depth_models.label_of(defaults.depth_model), "depth_model")
    c1, c2 = sb.columns(2)
    rows = c1.number_input("Grid rows", 1, 64, defaults.rows, key="rows")
    cols = c2.number_input("Grid cols", 1, 64, defaults.cols, key="cols")
    smoothing = sb.number_input("Smoothing N", 1, 30, defaults.smoothing_n, key="smoothing_n")
    backend = sb.selectbox("Speech backend", SPEECH_BACKENDS, index=SPEECH_BACKENDS.index(defaults.speech_backend),
                           key="speech_backend")
    delay = sb.slider("Repeat delay (s)", 0.0, 15.0, float(defaults.repeat_delay_s), 0.5, key="repeat_delay_s")
    return WebSettings(
        preset=None if preset == "(none)" else preset, detector_enabled=det_on,
        model=server.detectors.resolve(model), target_width=int(width), skip=int(skip), conf=float(conf),
        classes=[c.strip() for c in classes.split(",") if c.strip()], depth_enabled=depth_on,
        depth_model=server.depth_models.resolve(depth_model), rows=int(rows), cols=int(cols),
        smoothing_n=int(smoothing), speech_backend=backend, repeat_delay_s=float(delay),
    )


# ---------------------------------------------------------------------------------------------- shared panels


def show_result(result: FrameResult, annotated: np.ndarray, speech: BrowserSpeech | None) -> None:
    left, right = st.columns([3, 2])
    left.image(annotated, channels="BGR", caption=f"frame {result.frame.index}", width="stretch")
    with right:
        st.markdown(f"### Decision: {render.decision_text(result)}", help="the navigation decision of this frame")
        if result.grid is not None:
            st.markdown(f"**Grid {result.grid.rows}×{result.grid.cols}** (smoothed)")
            st.code(render.grid_text(result.grid), language=None)
        inset = render.dense_map(result)
        if inset is not None:
            st.image(inset, channels="BGR", caption=inset_caption(result), width="stretch")
        if result.errors:
            st.warning("; ".join(f"{e.stage}: {e.message}" for e in result.errors))
        if speech is not None:
            speech.render()
    timings_panel(result.timings)


def inset_caption(result: FrameResult) -> str:
    return "disparity" if result.disparity is not None else "depth (nearness)"


def timings_panel(timings: dict[str, float]) -> None:
    with st.expander("Stage timings", expanded=True):
        st.dataframe([{"stage": k, "ms": round(v, 2)} for k, v in timings.items()], hide_index=True,
                     width="stretch")


# ---------------------------------------------------------------------------------------------- upload mode


def _pipeline(slot: SessionSlot, config: Config, config_json: str) -> Pipeline:
    return slot.get("pipeline", config_json, lambda: Pipeline.from_config(config))


def upload_mode(server: Server, slot: SessionSlot, config: Config, config_json: str, speech: BrowserSpeech) -> None:
    up = st.file_uploader("Image or short video", type=IMAGE_TYPES + VIDEO_TYPES, key="upload")
    if up is None:
        st.info(f"Upload an image (jpg, png, …, up to {server.web.max_image_pixels / 1e6:.0f} megapixels) or a "
                f"short video (mp4, …; the first {server.web.max_video_frames} frames are processed).")
        return
    suffix = Path(up.name).suffix.lower().lstrip(".")
    if suffix in IMAGE_TYPES:
        upload_image(server, slot, config, config_json, up, speech)
    else:
        upload_video(server, slot, config, config_json, up, suffix)


def upload_image(server: Server, slot: SessionSlot, config: Config, config_json: str, up: Any,
                 speech: BrowserSpeech) -> None:
    data = up.getvalue()
    check_image(data, up.name, server.web.max_image_pixels)  # header only, before decoding
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        st.error(f"Unsupported or corrupt image file: {up.name}")
        return
    pipeline = _pipeline(slot, config, config_json)
    pipeline.reset()
    result = pipeline.process(Frame(render.prepare(image, pipeline.config.source), index=0, source=up.name))
    key = (up.file_id, config_json)
    if st.session_state.get("spoken_for") != key:  # speak once per image and config, not on every rerun
        st.session_state["spoken_for"] = key
        speech.policy.reset()
        if speech.offer(result.decision):
            speech.wait_idle(10.0)
    show_result(result, render.annotated(result), speech)


@dataclass
class VideoRun:
    """A processed upload, kept in the session so the frame slider does not process it again."""

    name: str
    frames: list[bytes]  # annotated frames, JPEG
    rows: list[dict[str, Any]]  # frame, decision, total ms
    grids: list[str]
    grid_shapes: list[str]
    timings: list[dict[str, float]]
    mp4: bytes
    jsonl: bytes
    note: str


def upload_video(server: Server, slot: SessionSlot, config: Config, config_json: str, up: Any, suffix: str) -> None:
    key = (up.file_id, config_json)
    run: VideoRun | None = st.session_state.get("video_run")
    if run is None or st.session_state.get("video_key") != key:
        st.session_state.pop("video_run", None)
        run = process_video(server, slot, config, config_json, up, suffix)
        if run is None:
            return
        st.session_state["video_run"], st.session_state["video_key"] = run, key
    if run.note:
        st.info(run.note)
    n = len(run.frames)
    idx = st.slider("Frame", 0, n - 1, n - 1, key="video_frame") if n > 1 else 0
    left, right = st.columns([3, 2])
    left.image(run.frames[idx], caption=f"frame {idx}", width="stretch")
    with right:
        st.markdown(f"### Decision: {run.rows[idx]['decision']}")
        if run.grids[idx]:
            st.markdown(f"**Grid {run.grid_shapes[idx]}** (smoothed)")
            st.code(run.grids[idx], language=None)
        stem = Path(run.name).stem
        st.download_button("Download annotated video (H.264 MP4)", run.mp4, f"{stem}_clearway.mp4", "video/mp4",
                           key="dl_mp4")
        st.download_button("Download JSONL (one record per frame)", run.jsonl, f"{stem}_clearway.jsonl",
                           "application/x-ndjson", key="dl_jsonl")
    timings_panel(run.timings[idx])
    st.dataframe(run.rows, hide_index=True, width="stretch")


def process_video(server: Server, slot: SessionSlot, config: Config, config_json: str, up: Any,
                  suffix: str) -> VideoRun | None:
    from clearway.io.outputs import JsonlSink
    from clearway.web.export import H264Writer, frame_record

    web = server.web
    with tempfile.TemporaryDirectory(prefix="clearway-web-") as tmp:
        src = Path(tmp) / f"upload.{suffix}"
        src.write_bytes(up.getvalue())
        cap = cv2.VideoCapture(str(src))
        try:
            if not cap.isOpened():
                st.error(f"Cannot read video file: {up.name}")
                return None
            plan = plan_video(cap, up.name, web.max_video_pixels, web.max_video_frames)  # before any decoding
            pipeline = _pipeline(slot, config, config_json)
            pipeline.reset()
            writer = H264Writer(Path(tmp) / "out.mp4", plan.fps)
            sink = JsonlSink(Path(tmp) / "out.jsonl")
            frames, rows, grids, shapes, timings = [], [], [], [], []
            bar = st.progress(0.0, text=f"processing {up.name}…")
            t0 = time.monotonic()
            try:
                while len(frames) < plan.frames_to_process:
                    ok, image = cap.read()
                    if not ok:
                        break
                    i = len(frames)
                    r = pipeline.process(Frame(render.prepare(image, pipeline.config.source), index=i,
                                               timestamp=i / plan.fps, source=up.name))
                    annotated = render.annotated(r)
                    writer.write(annotated)
                    sink.write(frame_record(r, up.name))
                    frames.append(cv2.imencode(".jpg", annotated, [cv2.IMWRITE_JPEG_QUALITY, 85])[1].tobytes())
                    rows.append({"frame": i, "decision": render.decision_text(r),
                                 "total ms": round(r.timings.get("total", 0.0), 1)})
                    grids.append(render.grid_text(r.grid) if r.grid is not None else "")
                    shapes.append(f"{r.grid.rows}×{r.grid.cols}" if r.grid is not None else "")
                    timings.append(dict(r.timings))
                    done = i + 1
                    rate = done / max(time.monotonic() - t0, 1e-6)
                    eta = (plan.frames_to_process - done) / rate
                    bar.progress(min(1.0, done / plan.frames_to_process),
                                 text=f"frame {done} / {plan.frames_to_process} · {rate:.1f} frames/s · "
                                      f"about {eta:.0f} s left")
            finally:
                writer.close()
                sink.close()
            bar.empty()
            if not frames:
                st.error(f"No frames could be read from {up.name}")
                return None
            note = ""
            if plan.frames_in_file > len(frames):
                note = (f"Processed the first {len(frames)} of {plan.frames_in_file} frames "
                        f"(web.max_video_frames = {web.max_video_frames}).")
            return VideoRun(up.name, frames, rows, grids, shapes, timings, (Path(tmp) / "out.mp4").read_bytes(),
                            (Path(tmp) / "out.jsonl").read_bytes(), note)
        finally:
            cap.release()


# ---------------------------------------------------------------------------------------------- live mode


def _live_processor(slot: SessionSlot, config: Config, config_json: str, speech: BrowserSpeech):
    from clearway.web.live import LiveProcessor

    proc = slot.peek("live")
    if proc is None:
        proc = slot.get("live", "live", lambda: LiveProcessor(
            config, render.annotated, pipeline_factory=Pipeline.from_config,
            prepare=lambda img, cfg: render.prepare(img, cfg.source)))
        proc.config_key = config_json
        holder = st.session_state.setdefault("live_speech", {})
        proc.on_result(lambda r: holder["speech"].offer(r.decision))  # every processed frame, worker thread
    elif proc.config_key != config_json:
        proc.update_config(config)
        proc.config_key = config_json
    st.session_state["live_speech"]["speech"] = speech  # the sidebar may have swapped the backend
    return proc


def live_panel(server: Server, proc: Any, speech: BrowserSpeech) -> None:
    """The live status: decision (or perception stale -> STOP), counters, grid and stage times."""
    server.sessions.slot(_session_id())  # this session is alive
    view = proc.view(server.web.stale_after_s)
    if view.stale:
        speech.offer(view.decision)
        st.error(f"perception stale → STOP ({view.reason.removeprefix('perception stale: ')})")
    if view.decision is None:
        st.write("Waiting for the first processed frame…")
    else:
        st.markdown(f"### Decision: {view.decision.action.value.upper()}: {view.decision.message}")
        st.caption(f"severity {view.decision.severity.name.lower()} · rule {view.decision.rule or '-'}")
    age = "-" if view.age_s is None else f"{view.age_s:.1f} s"
    st.caption(f"processed {view.processed} · dropped {view.dropped} · failed {view.failed} · "
               f"{view.fps:.1f} FPS · last processed frame {age} ago")
    if view.last_error:
        st.warning(view.last_error)
    result = view.result
    if result is not None and result.grid is not None and not view.stale:
        st.markdown(f"**Grid {result.grid.rows}×{result.grid.cols}** (smoothed)")
        st.code(render.grid_text(result.grid), language=None)
    if result is not None:
        st.caption("stage ms: " + " · ".join(f"{k} {v:.0f}" for k, v in result.timings.items()))


def live_mode(server: Server, slot: SessionSlot, config: Config, config_json: str, speech: BrowserSpeech) -> None:
    from streamlit_webrtc import WebRtcMode, webrtc_streamer

    from clearway.web import webrtc_compat

    webrtc_compat.apply(server.args.loopback_ice, dtls_cap=server.args.dtls_cap)
    proc = _live_processor(slot, config, config_json, speech)

    def callback(frame):
        import av

        out = proc.submit(frame.to_ndarray(format="bgr24"))
        return av.VideoFrame.from_ndarray(out, format="bgr24")

    ctx = webrtc_streamer(
        key="clearway-live", mode=WebRtcMode.SENDRECV, video_frame_callback=callback,
        rtc_configuration={"iceServers": []}, media_stream_constraints={"video": True, "audio": False},
        async_processing=True,
    )
    if not ctx.state.playing:
        st.session_state["live_playing"] = False
        st.info("Press START and allow the camera. If the browser blocks the camera, "
                "check its site permissions (camera access is needed for live mode).")
        return
    if not st.session_state.get("live_playing"):
        st.session_state["live_playing"] = True
        proc.restart_clock()  # staleness counts from START, not from when the page was opened
    # One script run refreshes the page while the stream plays (a state change of the component
    # reruns the script and ends this loop). Not a fragment: streamlit-webrtc counts script runs and
    # resets (stops) a stream whose component was not rendered in the previous run.
    panel, voice = st.empty(), st.empty()
    shown: int | None = -1
    while ctx.state.playing:
        with panel.container():
            live_panel(server, proc, speech)
        cur = speech.current
        if (cur and cur.seq) != shown:  # a new utterance replaces the audio element (and plays)
            with voice.container():
                speech.render()
            shown = cur and cur.seq
        time.sleep(server.web.refresh_s)


# ---------------------------------------------------------------------------------------------- page


def page() -> None:
    server = _server()
    slot = server.sessions.slot(_session_id())
    settings = sidebar(server, WebSettings.from_config(server.start))
    config = settings_to_config(settings, server.base_overrides)
    config_json = json.dumps(config.to_dict(), sort_keys=True)
    speech = browser_speech(config.speech.backend, config.speech.repeat_delay_s)
    slot.get("speech", str(id(speech)), lambda: speech)  # closed with the session
    if speech.unavailable:
        st.sidebar.caption(f"Speech: {speech.unavailable}")
    mode = st.radio("Mode", ["Live camera", "Upload"], horizontal=True, key="mode")
    if mode == "Upload":
        upload_mode(server, slot, config, config_json, speech)
    else:
        live_mode(server, slot, config, config_json, speech)


def main() -> None:
    from streamlit.errors import FragmentHandledException

    st.set_page_config(page_title="clearway", layout="wide")
    st.title("clearway — live obstacle guidance")
    try:
        page()
    except ClearwayError as exc:
        st.error(str(exc))
    except FragmentHandledException:
        raise
    except Exception as exc:  # never a traceback (with source paths) in the page
        log.exception("clearway web: unexpected error")
        st.error(f"Internal error ({type(exc).__name__}); the details are in the server log.")


main()
