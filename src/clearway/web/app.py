"""The clearway Streamlit app (seed 002 §3, Stage 8). Start it with ``clearway web``.

Two modes share one pipeline implementation (:class:`~clearway.pipeline.Pipeline`):

* **Live camera**: the browser camera through streamlit-webrtc; frames go through
  :class:`~clearway.web.live.LiveProcessor` (worker thread, stale frames dropped)
  and come back annotated; the decision is spoken in the browser under the voice policy.
* **Upload**: an image or a short video, processed frame by frame, with the
  annotated result, the grid, the depth/disparity map, the decision and the timings.

The sidebar changes the config live; failures are shown as messages, never as tracebacks.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import streamlit as st

from clearway.config import PRESETS, deep_merge, load_config, parse_override
from clearway.errors import ClearwayError
from clearway.pipeline import Pipeline
from clearway.types import Frame, FrameResult
from clearway.web import render
from clearway.web.controls import SPEECH_BACKENDS, TARGET_WIDTHS, WebSettings, settings_to_config
from clearway.web.speech import BrowserSpeech, browser_speech

IMAGE_TYPES = ["jpg", "jpeg", "png", "bmp", "webp"]
VIDEO_TYPES = ["mp4", "avi", "mov", "mkv", "webm"]
MAX_VIDEO_FRAMES = 300


def _args() -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="clearway web (app)")
    p.add_argument("--preset", default=None)
    p.add_argument("--config", default=None)
    p.add_argument("--set", dest="overrides", action="append", default=[])
    p.add_argument("--loopback-ice", default="auto", choices=["auto", "on", "off"])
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


def sidebar(defaults: WebSettings) -> WebSettings:
    sb = st.sidebar
    sb.header("Settings")
    presets = ["(none)", *PRESETS]
    preset = sb.selectbox("Preset", presets, index=presets.index(defaults.preset or "(none)"), key="preset")
    model = sb.text_input("Detector model (registry name or path)", defaults.model or "", key="model")
    det_on = sb.checkbox("Object detection", defaults.detector_enabled, key="detector_enabled")
    width = sb.selectbox("Target width (px, 0 = camera)", TARGET_WIDTHS,
                         index=TARGET_WIDTHS.index(defaults.target_width) if defaults.target_width in TARGET_WIDTHS
                         else 3, key="target_width")
    skip = sb.number_input("Process every n-th frame", 1, 30, defaults.skip, key="skip")
    conf = sb.slider("Confidence threshold", 0.05, 0.95, float(defaults.conf), 0.05, key="conf")
    classes = sb.text_input("Class filter (comma separated, empty = all)", ", ".join(defaults.classes),
                            key="classes")
    depth_on = sb.checkbox("Monocular depth", defaults.depth_enabled, key="depth_enabled")
    depth_model = sb.text_input("Depth model", defaults.depth_model or "fastdepth", key="depth_model")
    c1, c2 = sb.columns(2)
    rows = c1.number_input("Grid rows", 1, 64, defaults.rows, key="rows")
    cols = c2.number_input("Grid cols", 1, 64, defaults.cols, key="cols")
    smoothing = sb.number_input("Smoothing N", 1, 30, defaults.smoothing_n, key="smoothing_n")
    backend = sb.selectbox("Speech backend", SPEECH_BACKENDS, index=SPEECH_BACKENDS.index(defaults.speech_backend),
                           key="speech_backend")
    delay = sb.slider("Repeat delay (s)", 0.0, 15.0, float(defaults.repeat_delay_s), 0.5, key="repeat_delay_s")
    return WebSettings(
        preset=None if preset == "(none)" else preset, detector_enabled=det_on, model=model.strip() or None,
        target_width=int(width), skip=int(skip), conf=float(conf),
        classes=[c.strip() for c in classes.split(",") if c.strip()], depth_enabled=depth_on,
        depth_model=depth_model.strip() or None, rows=int(rows), cols=int(cols), smoothing_n=int(smoothing),
        speech_backend=backend, repeat_delay_s=float(delay),
    )


@st.cache_resource(show_spinner="Loading models…", max_entries=4)
def _pipeline(config_json: str) -> Pipeline:
    from clearway.config import config_from_dict

    return Pipeline.from_config(config_from_dict(json.loads(config_json)))


def show_result(result: FrameResult, annotated: np.ndarray, speech: BrowserSpeech | None) -> None:
    left, right = st.columns([3, 2])
    left.image(annotated, channels="BGR", caption=f"frame {result.frame.index}", use_container_width=True)
    with right:
        st.markdown(f"### Decision: {render.decision_text(result)}", help="the navigation decision of this frame")
        if result.grid is not None:
            st.markdown(f"**Grid {result.grid.rows}×{result.grid.cols}** (smoothed)")
            st.code(render.grid_text(result.grid), language=None)
        inset = render.dense_map(result)
        if inset is not None:
            st.image(inset, channels="BGR", caption=inset_caption(result), use_container_width=True)
        if result.errors:
            st.warning("; ".join(f"{e.stage}: {e.message}" for e in result.errors))
    timings_panel(result)
    if speech is not None:
        speech.maybe_play(result)


def inset_caption(result: FrameResult) -> str:
    return "disparity" if result.disparity is not None else "depth (nearness)"


def timings_panel(result: FrameResult, fps: float | None = None) -> None:
    with st.expander("Stage timings", expanded=True):
        rows = [{"stage": k, "ms": round(v, 2)} for k, v in result.timings.items()]
        if fps is not None:
            st.metric("Processed FPS", f"{fps:.1f}")
        st.dataframe(rows, hide_index=True, use_container_width=True)


def upload_mode(config_json: str, speech: BrowserSpeech) -> None:
    up = st.file_uploader("Image or short video", type=IMAGE_TYPES + VIDEO_TYPES, key="upload")
    if up is None:
        st.info("Upload an image (jpg, png, …) or a short video (mp4, …).")
        return
    pipeline = _pipeline(config_json)
    suffix = Path(up.name).suffix.lower().lstrip(".")
    data = up.getvalue()
    if suffix in IMAGE_TYPES:
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if image is None:
            st.error(f"Unsupported or corrupt image file: {up.name}")
            return
        pipeline.reset()
        result = pipeline.process(Frame(render.prepare(image, pipeline.config.source), index=0, source=up.name))
        show_result(result, render.annotated(result), speech)
        return
    with tempfile.NamedTemporaryFile(suffix="." + suffix) as tmp:
        tmp.write(data)
        tmp.flush()
        cap = cv2.VideoCapture(tmp.name)
        if not cap.isOpened():
            st.error(f"Cannot read video file: {up.name}")
            return
        fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
        pipeline.reset()
        results, frames = [], []
        bar = st.progress(0.0, text="processing…")
        total = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) or MAX_VIDEO_FRAMES
        while len(results) < MAX_VIDEO_FRAMES:
            ok, image = cap.read()
            if not ok:
                break
            r = pipeline.process(Frame(render.prepare(image, pipeline.config.source), index=len(results),
                                       timestamp=len(results) / fps, source=up.name))
            results.append(r)
            frames.append(render.annotated(r))
            bar.progress(min(1.0, len(results) / max(total, 1)), text=f"frame {len(results)}")
        cap.release()
    bar.empty()
    if not results:
        st.error(f"No frames could be read from {up.name}")
        return
    idx = st.slider("Frame", 0, len(results) - 1, len(results) - 1, key="video_frame") if len(results) > 1 else 0
    show_result(results[idx], frames[idx], speech)
    st.dataframe([{"frame": r.frame.index, "decision": render.decision_text(r),
                   "total ms": round(r.timings.get("total", 0.0), 1)} for r in results],
                 hide_index=True, use_container_width=True)


def live_mode(config, config_json: str, speech: BrowserSpeech, loopback: str) -> None:
    from streamlit_webrtc import WebRtcMode, webrtc_streamer

    from clearway.web import webrtc_compat
    from clearway.web.live import LiveProcessor

    webrtc_compat.apply(loopback)
    proc: LiveProcessor | None = st.session_state.get("live_processor")
    if proc is None:
        try:
            proc = LiveProcessor(config, render.annotated,
                                 pipeline_factory=Pipeline.from_config,
                                 prepare=lambda img, cfg: render.prepare(img, cfg.source))
        except ClearwayError as exc:
            st.error(f"Cannot start the pipeline: {exc}")
            return
        st.session_state["live_processor"] = proc
        st.session_state["live_config"] = config_json
    elif st.session_state.get("live_config") != config_json:
        proc.update_config(config)
        st.session_state["live_config"] = config_json

    def callback(frame):
        import av

        out = proc.submit(frame.to_ndarray(format="bgr24"))
        return av.VideoFrame.from_ndarray(out, format="bgr24")

    ctx = webrtc_streamer(
        key="clearway-live", mode=WebRtcMode.SENDRECV, video_frame_callback=callback,
        rtc_configuration={"iceServers": []}, media_stream_constraints={"video": True, "audio": False},
        async_processing=True,
    )
    status = st.empty()
    audio = st.empty()
    if not ctx.state.playing:
        status.info("Press START and allow the camera. If the browser blocks the camera, "
                    "check its site permissions (camera access is needed for live mode).")
        return
    while ctx.state.playing:
        result = proc.latest_result
        with status.container():
            if result is None:
                st.write("Waiting for the first processed frame…")
            else:
                st.markdown(f"### Decision: {render.decision_text(result)}")
                st.caption(f"processed {proc.stats.processed} · dropped {proc.stats.dropped} · "
                           f"{proc.stats.fps:.1f} FPS · grid {result.grid.rows if result.grid else '-'}×"
                           f"{result.grid.cols if result.grid else '-'}")
                if proc.stats.last_error:
                    st.warning(proc.stats.last_error)
                timings_panel(result, proc.stats.fps)
        if result is not None:
            with audio.container():
                speech.maybe_play(result)
        time.sleep(0.5)


def main() -> None:
    st.set_page_config(page_title="clearway", layout="wide")
    st.title("clearway — live obstacle guidance")
    args = _args()
    try:
        base_overrides = _base_overrides(args)
        start = load_config(preset=args.preset, overrides=base_overrides)
    except ClearwayError as exc:
        st.error(f"Invalid start-up configuration: {exc}")
        return
    settings = sidebar(WebSettings.from_config(start))
    try:
        config = settings_to_config(settings, base_overrides)
    except ClearwayError as exc:
        st.error(str(exc))
        return
    config_json = json.dumps(config.to_dict(), sort_keys=True)
    speech = browser_speech(config.speech.backend, config.speech.repeat_delay_s)
    if speech.unavailable:
        st.sidebar.caption(f"Speech: {speech.unavailable}")
    mode = st.radio("Mode", ["Live camera", "Upload"], horizontal=True, key="mode")
    try:
        if mode == "Upload":
            upload_mode(config_json, speech)
        else:
            live_mode(config, config_json, speech, args.loopback_ice)
    except ClearwayError as exc:
        st.error(str(exc))


main()
