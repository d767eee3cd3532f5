"""Environment facts for ``clearway info``: versions, runtimes, execution providers, extras.

Optional packages are detected with ``importlib.util.find_spec`` (not imported),
except the inference runtimes, whose providers must be asked for.
"""

from __future__ import annotations

import importlib.metadata as md
import importlib.util
import platform
import shutil
import sys
from typing import Any

EXTRAS: dict[str, tuple[str, ...]] = {
    "tflite": ("ai_edge_litert", "tflite_runtime"),
    "torch": ("torch",),
    "ultralytics": ("ultralytics",),
    "track": ("supervision",),
    "web": ("streamlit", "streamlit_webrtc"),
    "tts": ("pyttsx3", "gtts"),
    "eval": ("matplotlib", "faster_coco_eval"),
    "dev": ("pytest", "hypothesis", "ruff"),
    "ros": ("mcap_ros2",),
    "foxglove": ("foxglove",),
    "mavlink": ("pymavlink",),
}


def _version(dist: str) -> str | None:
    try:
        return md.version(dist)
    except md.PackageNotFoundError:
        return None


def _has(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def environment() -> dict[str, Any]:
    """A JSON-ready description of this machine's clearway capabilities."""
    from . import __version__

    info: dict[str, Any] = {
        "clearway": __version__,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "machine": platform.machine(),
        "numpy": _version("numpy"),
    }
    try:
        import cv2

        build = cv2.getBuildInformation()
        gst = next((ln.split(":", 1)[1].strip() for ln in build.splitlines() if "GStreamer" in ln), "NO")
        info["opencv"] = {
            "version": cv2.__version__,
            "gstreamer": gst.upper().startswith("YES"),
            "contrib_ximgproc": hasattr(cv2, "ximgproc"),
            "threads": cv2.getNumThreads(),
        }
    except ImportError:
        info["opencv"] = None
    try:
        import onnxruntime as ort

        info["onnxruntime"] = {"version": ort.__version__, "providers": ort.get_available_providers()}
    except ImportError:
        info["onnxruntime"] = None
    litert = None
    for mod, dist in (("ai_edge_litert", "ai-edge-litert"), ("tflite_runtime", "tflite-runtime")):
        if _has(mod):
            litert = {"module": mod, "version": _version(dist)}
            break
    info["litert"] = litert
    info["extras"] = {name: any(_has(m) for m in mods) for name, mods in EXTRAS.items()}
    info["espeak_ng"] = shutil.which("espeak-ng") or shutil.which("espeak")
    return info
