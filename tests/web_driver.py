"""Drives the clearway web app in a real headless Chromium (run inside the test's network namespace).

Usage: python web_driver.py URL IMAGE Y4M OUTDIR  -> prints one JSON line of observations.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync",
    "--use-fake-ui-for-media-stream", "--use-fake-device-for-media-stream",
    "--allow-loopback-in-peer-connection", "--disable-features=WebRtcHideLocalIpsWithMdns",
]


def wait_text(page, text: str, timeout_s: float) -> bool:
    try:
        page.get_by_text(text, exact=False).first.wait_for(timeout=timeout_s * 1000)
        return True
    except Exception:
        return False


def main(url: str, image: str, y4m: str, outdir: str) -> dict:
    out: dict = {}
    shots = Path(outdir)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", headless=True,
                                    args=[*CHROMIUM_ARGS, f"--use-file-for-fake-video-capture={y4m}"])
        ctx = browser.new_context(permissions=["camera"], viewport={"width": 1400, "height": 1000})
        page = ctx.new_page()
        page.goto(url, wait_until="domcontentloaded")
        out["title"] = wait_text(page, "clearway", 60)

        # ---- upload mode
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
        time.sleep(2)  # let the page finish rendering before the screenshot
        page.screenshot(path=str(shots / "web_upload.png"), full_page=True)
        out["decision_text_upload"] = page.get_by_text("Decision:").first.inner_text() if out["upload_decision"] else ""
        # sidebar change: grid rows -> 3, the next processed frame must use it
        rows = page.get_by_label("Grid rows")
        rows.fill("3")
        rows.press("Enter")
        out["upload_grid_3x8"] = wait_text(page, "Grid 3×8", 60)

        # ---- live mode
        page.get_by_text("Live camera", exact=True).click()
        frame = page.frame_locator("iframe[title*='streamlit_webrtc']").first
        frame.get_by_role("button", name="START").click(timeout=60000)
        video_ok = False
        t_end = time.time() + 60
        while time.time() < t_end and not video_ok:
            time.sleep(1)
            try:
                dims = frame.locator("video").evaluate_all("vs => vs.map(v => [v.videoWidth, v.currentTime])")
                video_ok = any(w > 0 and t > 0.5 for w, t in dims)
            except Exception:
                pass
        out["live_video"] = video_ok
        out["live_decision"] = wait_text(page, "Decision:", 60)
        out["live_processed"] = wait_text(page, "processed", 10)
        time.sleep(2)
        page.screenshot(path=str(shots / "web_live.png"), full_page=True)
        caption = page.get_by_text("processed").first.inner_text() if out["live_processed"] else ""
        out["live_caption"] = caption
        browser.close()
    return out


if __name__ == "__main__":
    print(json.dumps(main(*sys.argv[1:5])), flush=True)
