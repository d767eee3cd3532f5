"""Small media built on the fly: numbered frames, MJPG videos, an MJPEG HTTP stream, constant-output ONNX models."""

from __future__ import annotations

import time
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler

import cv2
import numpy as np
import onnx
from onnx import TensorProto, helper


def synthetic(i, w=160, h=120):
    """Frame ``i`` (BGR uint8, ``h`` x ``w``): blue channel ``7 i mod 256`` and the number ``i`` in white."""
    img = np.zeros((h, w, 3), np.uint8)
    img[:, :, 0] = (i * 7) % 256
    cv2.putText(img, str(i), (10, h // 2), cv2.FONT_HERSHEY_SIMPLEX, 1.2, (255, 255, 255), 2)
    return img


def mjpeg_handler(frame: Callable[[int], np.ndarray] = synthetic, frames_per_connection: int = 15,
                  interval_s: float = 0.01) -> type[BaseHTTPRequestHandler]:
    """An HTTP handler serving ``multipart/x-mixed-replace`` JPEG frames ``frame(0..n-1)``, one every
    ``interval_s``; then the connection ends, so a live source has to reconnect."""

    class MjpegHandler(BaseHTTPRequestHandler):
        def log_message(self, *args):
            pass

        def do_GET(self):
            self.send_response(200)
            self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
            self.end_headers()
            for i in range(frames_per_connection):
                jpg = cv2.imencode(".jpg", frame(i))[1].tobytes()
                try:
                    self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n"
                                     % len(jpg) + jpg + b"\r\n")
                except OSError:
                    return
                time.sleep(interval_s)

    return MjpegHandler


def write_avi(path, n, w=160, h=120):
    """An MJPG AVI at 30 fps of the frames ``synthetic(0..n-1)``; returns ``path``."""
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (w, h))
    for i in range(n):
        wr.write(synthetic(i, w, h))
    wr.release()
    return path


def video_info(path):
    """``(frame count, (width, height))`` of a video read back with OpenCV; asserts that it plays."""
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened(), f"{path} does not play"
    n = 0
    while cap.read()[0]:
        n += 1
    return n, (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))


def onnx_model(path, in_shape, outputs):
    """An ONNX model with one image input and constant outputs ``{name: array}``."""
    inp = helper.make_tensor_value_info("images", TensorProto.FLOAT, in_shape)
    nodes, outs = [], []
    for name, arr in outputs.items():
        arr = np.asarray(arr, np.float32)
        nodes.append(helper.make_node("Constant", [], [name], value=helper.make_tensor(
            name + "_v", TensorProto.FLOAT, arr.shape, arr.ravel().tolist())))
        outs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, list(arr.shape)))
    graph = helper.make_graph(nodes, "g", [inp], outs)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, str(path))
    return path
