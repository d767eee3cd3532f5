"""Drives the clearway web app in a real headless Chromium (run inside the test's network namespace).

Usage:
    python web_driver.py live URL Y4M OUTDIR SECONDS   -> one JSON line of timed observations
    python web_driver.py upload URL IMAGE VIDEO OUTDIR [DOWNLOADS] -> one JSON line of observations

Live mode: Chromium's fake camera plays a Y4M whose frames carry a frame counter (a strip of
black/white blocks, see :func:`counter_js`). A script injected into every frame wraps
``getUserMedia``: it keeps a hidden preview of the camera track (what is being sent) and reads the
counter from it and from the app's returned (processed) video on every displayed frame, so the test
can tell which camera frame the page is showing and how long it took to come back.
"""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--autoplay-policy=no-user-gesture-required",
    "--use-fake-ui-for-media-stream", "--use-fake-device-for-media-stream",
    "--allow-loopback-in-peer-connection", "--disable-features=WebRtcHideLocalIpsWithMdns",
]

# Counter strip geometry, as fractions of a 640x360 frame (tests/e2e/test_web_browser.py draws it).
STRIP = {"x0": 100 / 640, "bw": 20 / 640, "yc": 40 / 360, "bits": 10}

COUNTER_JS = """
(() => {
  if (window.__cw || !navigator.mediaDevices) return;
  const S = __STRIP__;
  const cw = window.__cw = {local: {}, remote: [], localFrames: 0, remoteFrames: 0, errors: 0};
  const canvas = document.createElement('canvas');
  const g = canvas.getContext('2d', {willReadFrequently: true});
  function decode(v) {
    const w = v.videoWidth, h = v.videoHeight;
    if (!w || !h) return null;
    const n = 2 + 2 * S.bits, half = Math.max(1, Math.round(S.bw * w * 0.2));
    const sx = Math.floor(S.x0 * w), sw = Math.ceil(n * S.bw * w), sy = Math.round(S.yc * h) - half;
    canvas.width = sw; canvas.height = 2 * half;
    g.drawImage(v, sx, sy, sw, 2 * half, 0, 0, sw, 2 * half);   // only the strip's row of blocks
    const bits = [];
    for (let i = 0; i < n; i++) {
      const x = Math.round((S.x0 + (i + 0.5) * S.bw) * w) - sx;
      const d = g.getImageData(x - half, 0, 2 * half, 2 * half).data;
      let s = 0;
      for (let k = 0; k < d.length; k += 4) s += 0.299 * d[k] + 0.587 * d[k + 1] + 0.114 * d[k + 2];
      bits.push(s / (d.length / 4) > 110 ? 1 : 0);
    }
    if (bits[0] !== 1 || bits[1] !== 0) return null;          // sync blocks: white, black
    let value = 0;
    for (let i = 0; i < S.bits; i++) {
      if (bits[2 + i] === bits[2 + S.bits + i]) return null;  // each bit is followed later by its complement
      value = value * 2 + bits[2 + i];
    }
    return value;
  }
  const bar = document.createElement('canvas');
  const gb = bar.getContext('2d', {willReadFrequently: true});
  function overlayColour(v) {            // mean colour of the text pixels in the decision bar (bottom 24 px)
    const w = v.videoWidth, h = v.videoHeight, bh = Math.max(4, Math.round(24 * h / 360));
    bar.width = Math.round(w / 2); bar.height = bh;
    gb.drawImage(v, 0, h - bh, bar.width, bh, 0, 0, bar.width, bh);
    const d = gb.getImageData(0, 0, bar.width, bh).data;
    let r = 0, g = 0, b = 0, k = 0;
    for (let i = 0; i < d.length; i += 4) {
      if (Math.max(d[i], d[i + 1], d[i + 2]) > 120) { r += d[i]; g += d[i + 1]; b += d[i + 2]; k++; }
    }
    return k ? [Math.round(r / k), Math.round(g / k), Math.round(b / k), k] : null;
  }
  function watch(v, onValue) {
    const step = () => {
      try { const n = decode(v); if (n !== null) onValue(n, performance.now()); else cw.errors++; }
      catch (e) { cw.errors++; }
      v.requestVideoFrameCallback(step);
    };
    v.requestVideoFrameCallback(step);
  }
  if (window.RTCPeerConnection) {
    const PC = window.RTCPeerConnection;
    cw.pcs = [];
    window.RTCPeerConnection = function (...a) { const pc = new PC(...a); cw.pcs.push(pc); return pc; };
    window.RTCPeerConnection.prototype = PC.prototype;
    cw.dtls = async () => {
      const out = [];
      for (const pc of cw.pcs) {
        (await pc.getStats()).forEach(r => { if (r.type === 'transport') out.push([r.dtlsState, r.tlsVersion]); });
      }
      return out;
    };
  }
  const original = navigator.mediaDevices.getUserMedia.bind(navigator.mediaDevices);
  navigator.mediaDevices.getUserMedia = async (c) => {
    const stream = await original(c);
    const preview = document.createElement('video');
    preview.muted = true; preview.playsInline = true; preview.srcObject = stream;
    preview.style.cssText = 'position:fixed;left:-10000px;width:64px;height:36px';
    document.body.appendChild(preview);
    preview.play();
    cw.stream = stream;
    watch(preview, (n, t) => { cw.localFrames++; cw.local[n] = t; });
    const seen = new Set();
    const scan = () => {
      for (const v of document.querySelectorAll('video')) {
        if (v === preview || seen.has(v) || v.srcObject === stream) continue;
        seen.add(v);
        watch(v, (n, t) => {
          cw.remoteFrames++;
          const last = cw.remote.length ? cw.remote[cw.remote.length - 1] : null;
          if (last && last[0] === n) return;                   // the same processed frame repeated
          const tl = cw.local[n];
          cw.remote.push([n, t, (tl !== undefined && t - tl >= 0 && t - tl < 10000) ? t - tl : null,
                          overlayColour(v)]);
        });
      }
      setTimeout(scan, 500);
    };
    scan();
    return stream;
  };
})();
""".replace("__STRIP__", json.dumps(STRIP))

EXCEPTION = '[data-testid="stException"]'


def wait_text(page, text: str, timeout_s: float) -> bool:
    try:
        page.get_by_text(text, exact=False).first.wait_for(timeout=timeout_s * 1000)
        return True
    except Exception:
        return False


def _launch(p, y4m: str | None = None):
    args = list(CHROMIUM_ARGS)
    if y4m:
        args.append(f"--use-file-for-fake-video-capture={y4m}")
    browser = p.chromium.launch(executable_path="/usr/bin/chromium", headless=True, args=args)
    ctx = browser.new_context(permissions=["camera"], viewport={"width": 1400, "height": 1500},
                              accept_downloads=True)
    ctx.add_init_script(COUNTER_JS)
    return browser, ctx


def _texts(page, selector: str) -> list[str]:
    try:
        return page.locator(selector).all_inner_texts()
    except Exception:
        return []


def _decision(page) -> str | None:
    for t in _texts(page, '[data-testid="stMarkdownContainer"] h3'):
        if t.startswith("Decision:"):
            return t[len("Decision:"):].strip()
    return None


def _counters(page) -> dict:
    for t in _texts(page, '[data-testid="stCaptionContainer"]'):
        m = re.search(r"processed (\d+) · dropped (\d+)", t)
        if m:
            return {"processed": int(m.group(1)), "dropped": int(m.group(2)), "caption": t}
    return {}


def _severity(page) -> str | None:
    for t in _texts(page, '[data-testid="stCaptionContainer"]'):
        m = re.match(r"severity (\w+)", t)
        if m:
            return m.group(1)
    return None


def _spoken(page) -> list[str]:
    return [t for t in _texts(page, '[data-testid="stCaptionContainer"]') if t.startswith("🔊")]


def _cw_state(page, full: bool = False) -> dict | None:
    remote = "window.__cw.remote" if full else "window.__cw.remote.slice(-1)"
    for f in page.frames:
        try:
            st = f.evaluate("() => window.__cw && window.__cw.stream ? "
                            f"{{remote: {remote}, count: window.__cw.remote.length, "
                            "localFrames: window.__cw.localFrames, "
                            "remoteFrames: window.__cw.remoteFrames, errors: window.__cw.errors} : null")
        except Exception:
            continue
        if st:
            return st
    return None


def live(url: str, y4m: str, outdir: str, seconds: str) -> dict:
    duration = float(seconds)
    out: dict = {"samples": [], "exceptions": []}
    shots = Path(outdir)
    with sync_playwright() as p:
        browser, ctx = _launch(p, y4m)
        page = ctx.new_page()
        page.goto(url, wait_until="domcontentloaded")
        out["title"] = wait_text(page, "clearway", 60)
        page.get_by_text("Live camera", exact=True).click()
        frame = page.frame_locator("iframe[title*='streamlit_webrtc']").first
        frame.get_by_role("button", name="START").click(timeout=60000)
        out["first_decision"] = wait_text(page, "Decision:", 90)
        t0 = time.monotonic()
        shot_at = t0 + min(20.0, duration / 2)
        while time.monotonic() - t0 < duration:
            sample = {"t": round(time.monotonic() - t0, 2), "decision": _decision(page),
                      "severity": _severity(page), **_counters(page),
                      "spoken": _spoken(page), "stale": bool(_texts(page, "text=perception stale"))}
            sample.pop("caption", None)
            exc = _texts(page, EXCEPTION)
            if exc:
                out["exceptions"].extend(e[:500] for e in exc if e[:500] not in out["exceptions"])
            state = _cw_state(page)
            if state and state["remote"]:
                sample["shown"] = state["remote"][-1][0]
                sample["overlay"] = state["remote"][-1][3]
                sample["count"] = state["count"]
            out["samples"].append(sample)
            fresh = sample["decision"] and not sample["stale"] and "Perception lost" not in sample["decision"]
            if shot_at and time.monotonic() > shot_at and (fresh or time.monotonic() > shot_at + 25):
                page.screenshot(path=str(shots / "web_live.png"), full_page=True)
                shot_at = None
            time.sleep(0.5)
        out["camera"] = _cw_state(page, full=True)
        out["dtls"] = None
        for f in page.frames:
            try:
                out["dtls"] = f.evaluate(
                    "async () => window.__cw && window.__cw.stream ? await window.__cw.dtls() : null")
            except Exception:
                continue
            if out["dtls"]:
                break
        out["audio_elements"] = page.locator("audio").count()
        out["last_caption"] = _counters(page).get("caption", "")
        browser.close()
    return out


def upload(url: str, image: str, video: str, outdir: str, downloads: str | None = None) -> dict:
    out: dict = {"exceptions": []}
    shots = Path(outdir)
    saved = Path(downloads or outdir)
    with sync_playwright() as p:
        browser, ctx = _launch(p)
        page = ctx.new_page()
        page.goto(url, wait_until="domcontentloaded")
        out["title"] = wait_text(page, "clearway", 60)
        page.get_by_text("Upload", exact=True).click()
        page.locator("input[type=file]").first.set_input_files(image)
        out["upload_decision"] = wait_text(page, "Decision:", 90)
        out["upload_timings"] = wait_text(page, "Stage timings", 10)
        out["upload_grid_6x8"] = wait_text(page, "Grid 6×8", 10)
        try:
            page.locator('[data-testid="stImage"] img').first.wait_for(timeout=30000)
            out["upload_image"] = True
        except Exception:
            out["upload_image"] = False
        out["decision_image"] = _decision(page)
        # sidebar change: grid rows -> 3, the next processed frame must use it
        rows = page.get_by_label("Grid rows")
        rows.fill("3")
        rows.press("Enter")
        out["upload_grid_3x8"] = wait_text(page, "Grid 3×8", 60)
        rows.fill("6")
        rows.press("Enter")
        wait_text(page, "Grid 6×8", 60)
        # a video: progress while processing, then the annotated MP4 and the JSONL for download
        page.locator("input[type=file]").first.set_input_files(video)
        progress_seen = False
        t_end = time.time() + 240
        while time.time() < t_end:
            if page.locator('[data-testid="stProgress"]').count():
                progress_seen = True
            if page.get_by_text("Download annotated video").count():
                break
            time.sleep(0.2)
        out["video_progress"] = progress_seen
        out["video_decision"] = wait_text(page, "Decision:", 10)
        page.screenshot(path=str(shots / "web_upload.png"), full_page=True)
        for label, key in (("Download annotated video", "mp4"), ("Download JSONL", "jsonl")):
            try:
                with page.expect_download(timeout=30000) as info:
                    page.get_by_text(label).first.click()
                path = saved / f"download.{key}"
                info.value.save_as(str(path))
                out[f"download_{key}"] = str(path)
            except Exception as exc:
                out[f"download_{key}"] = None
                out[f"download_{key}_error"] = str(exc)[:300]
        out["exceptions"] = _texts(page, EXCEPTION)
        browser.close()
    return out


if __name__ == "__main__":
    mode, *rest = sys.argv[1:]
    result = live(*rest) if mode == "live" else upload(*rest)
    print(json.dumps(result), flush=True)
