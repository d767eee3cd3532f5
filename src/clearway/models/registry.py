"""The model registry: named entries with source URL(s), checksum, licence, input spec and labels.

Two kinds of entries:

* **public weights** users fetch (Ultralytics YOLOv8n/YOLO11n, SSD-MobileNet, MiDaS small,
  Depth Anything V2 small, FastDepth). ``sha256`` is given only where a checksum was
  established; ``sha256_source`` says where it came from. Entries without one are fetched
  unverified (the CLI says so) until a maintainer pins the hash.
* **fixture files** (``clearway-*`` names) — the exact files the test-suite uses, with the
  sha256 recorded in the fixture manifest (``shared/models/MODELS.md``), so ``resolve_model``
  finds and verifies them in the cache or in a ``CLEARWAY_MODEL_PATH`` folder.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import ModelError


@dataclass(frozen=True)
class ModelEntry:
    """One registry entry.

    Attributes:
        name: registry name (what config ``detector.model`` / ``depth.model`` accepts).
        family: decoder family (``yolo``, ``ssd``, ``fomo``, ``fastestdet``, ``yolox``,
            ``ultralytics``, or a depth family such as ``midas``).
        task: ``detect`` or ``depth``.
        filename: file name in the cache.
        urls: download sources, tried in order.
        sha256: expected checksum (lower-case hex), ``None`` = not pinned.
        sha256_source: where the checksum comes from (``"fixture manifest"``, ...).
        licence: licence of the weights.
        input: input spec in words (size, layout, colour order, value range).
        labels: label map: a shipped map name (``coco80``, ``coco91_ssd``), a file name looked up
            beside the model, or ``None`` (embedded in the model / not applicable).
        size: file size in bytes when known.
        notes: anything a user must know.
    """

    name: str
    family: str
    task: str
    filename: str
    urls: tuple[str, ...] = ()
    sha256: str | None = None
    sha256_source: str = ""
    licence: str = ""
    input: str = ""
    labels: str | None = None
    label_names: tuple[str, ...] = field(default_factory=tuple)
    size: int | None = None
    notes: str = ""

    def to_dict(self) -> dict[str, object]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def _gh(repo: str, commit: str, path: str) -> str:
    return f"https://raw.githubusercontent.com/{repo}/{commit}/{path}"


_ULTRA = "https://github.com/ultralytics/assets/releases/download/v8.3.0/"
_NXP = ("eronariodito/NXP-IMX8MPlus-Object-Detection", "292e5755fd8f63823e50141e72c34aece51cb67d")
_OPENMV = ("openmv/openmv", "cbbb877eda5c2b490ac4f52d17bfa32405c4ac97")

ENTRIES: tuple[ModelEntry, ...] = (
    # ------------------------------------------------------------------ public weights
    ModelEntry("yolov8n", "ultralytics", "detect", "yolov8n.pt", (_ULTRA + "yolov8n.pt",),
               licence="AGPL-3.0 (Ultralytics)", input="640x640 RGB letterbox, any size (PyTorch)",
               labels="coco80", notes="needs the ultralytics extra; export to ONNX/TFLite with `yolo export`. "
               "A third-party pin (f59b3d83...) exists for an unversioned asset URL; not verified here."),
    ModelEntry("yolo11n", "ultralytics", "detect", "yolo11n.pt", (_ULTRA + "yolo11n.pt",),
               licence="AGPL-3.0 (Ultralytics)", input="640x640 RGB letterbox (PyTorch)", labels="coco80",
               notes="needs the ultralytics extra"),
    ModelEntry("ssd-mobilenet-v1-coco-quant", "ssd", "detect", "ssd_mobilenet_v1_coco_quant.tflite",
               (_gh("emgucv/models", "437b7089d4a6b0dc5627c775d7f2b0f734132327",
                    "coco_ssd_mobilenet_v1_1.0_quant_2018_06_29/detect.tflite"),),
               sha256="e4b118e5e4531945de2e659742c7c590f7536f8d0ed26d135abcfe83b4779d13",
               sha256_source="fixture manifest (same bytes as TF Lite's coco_ssd_mobilenet_v1_1.0_quant_2018_06_29)",
               licence="Apache-2.0 (TensorFlow detection model)", input="300x300 RGB uint8, plain resize",
               labels="coco91_ssd", size=4183312),
    ModelEntry("ssd-mobilenet-v2-coco-quant", "ssd", "detect", "ssd_mobilenet_v2_coco_quant_postprocess.tflite",
               ("https://raw.githubusercontent.com/google-coral/test_data/master/"
                "ssd_mobilenet_v2_coco_quant_postprocess.tflite",),
               licence="Apache-2.0 (Coral test data)", input="300x300 RGB uint8, plain resize",
               labels="coco91_ssd", notes="checksum not pinned (branch URL); seed 000's Raspberry Pi tier model"),
    ModelEntry("midas-small", "midas", "depth", "midas_v21_small_256.onnx",
               ("https://github.com/isl-org/MiDaS/releases/download/v2_1/model-small.onnx",),
               licence="MIT (isl-org/MiDaS)", input="256x256 RGB, ImageNet mean/std",
               notes="relative inverse depth; checksum not published upstream"),
    ModelEntry("depth-anything-v2-small", "depth_anything", "depth", "depth_anything_v2_vits.onnx",
               ("https://github.com/fabio-sim/Depth-Anything-ONNX/releases/download/v2.0.0/depth_anything_v2_vits.onnx",),
               licence="Apache-2.0 (Depth Anything V2 Small)", input="518x518 RGB, ImageNet mean/std",
               notes="relative inverse depth; checksum not published upstream"),
    ModelEntry("fastdepth-224", "fastdepth", "depth", "fast_depth_224.tflite",
               (_gh("openmv/openmv", "49a017eafd3aebda9b6b827bd2a367ded1592efc", "lib/models/fast_depth_224.tflite"),),
               sha256="e8957602750f16ac130210868f4403b38b4042f0d10c00b89ec03fc3dc840125",
               sha256_source="fixture manifest", licence="unclear (openmv repo terms; no model licence)",
               input="224x224 RGB uint8, plain resize", size=1680480,
               notes="metric-ish depth in metres indoors (larger = farther)"),
    # ------------------------------------------------------------------ fixture files
    ModelEntry("clearway-yolov8n-int8-tflite", "yolo", "detect", "yolov8n_full_integer_quant.tflite",
               (_gh(*_NXP, "models/yolov8n_full_integer_quant.tflite"),),
               sha256="4d9909e64618161e6c2f00ad16ca53f31bfce7f46013594872a50b9124905c45",
               sha256_source="fixture manifest", licence="AGPL-3.0 (Ultralytics weights)",
               input="640x640x3 int8 NHWC RGB, letterbox 114", labels="coco80", size=3291442),
    ModelEntry("clearway-yolo11n-int8-tflite", "yolo", "detect", "yolo11n_full_integer_quant.tflite",
               (_gh(*_NXP, "models/yolo11n_full_integer_quant.tflite"),),
               sha256="3c6785f4e7266cf6f70c35a2f43b483169bc23be3a78002490e0d0b56e62da17",
               sha256_source="fixture manifest", licence="AGPL-3.0 (Ultralytics weights)",
               input="640x640x3 int8 NHWC RGB, letterbox 114", labels="coco80", size=3325744),
    ModelEntry("clearway-yolov8n-int8-onnx", "yolo", "detect", "yolov8n_int8.onnx",
               (_gh("Lamri-Meriem/edge-object-detection", "6f7f95f70dd52a7805a76a4a1d568af35d34608b",
                    "yolov8n_int8.onnx"),),
               sha256="83de8f0d2cd521e00ae2b138c340a03dece35b060b3898509bdc69afff417312",
               sha256_source="fixture manifest", licence="AGPL-3.0 (Ultralytics weights)",
               input="1x3x640x640 float32 NCHW RGB /255, letterbox 114", labels="coco80", size=3504119),
    ModelEntry("clearway-ssd-mobilenet-v1-quant", "ssd", "detect", "ssd_mobilenet_v1_coco_quant.tflite",
               (_gh("emgucv/models", "437b7089d4a6b0dc5627c775d7f2b0f734132327",
                    "coco_ssd_mobilenet_v1_1.0_quant_2018_06_29/detect.tflite"),),
               sha256="e4b118e5e4531945de2e659742c7c590f7536f8d0ed26d135abcfe83b4779d13",
               sha256_source="fixture manifest", licence="Apache-2.0",
               input="300x300 RGB uint8, plain resize", labels="coco91_ssd", size=4183312),
    ModelEntry("clearway-fastestdet", "fastestdet", "detect", "FastestDet.onnx",
               (_gh("dog-qiuqiu/FastestDet", "50473cd155cb088aa4a99e64ff6a4b3c24fa07e1",
                    "example/onnx-runtime/FastestDet.onnx"),),
               sha256="31cb14c017fce347cb4c846ec62fdf00d76bb3beecdf4be21e7116ac67feb880",
               sha256_source="fixture manifest", licence="BSD-3-Clause",
               input="1x3x352x352 float32 BGR /255, plain resize INTER_AREA", labels="coco80", size=998169),
    ModelEntry("clearway-yolox-nano", "yolox", "detect", "yolox_nano.onnx",
               (_gh("hamacom2004jp/iinfer", "c7f9a3c5216c6f8b3e8b35886f863dffa2dc0bf9", "models/yolox_nano.onnx"),),
               sha256="d39bee73564e338080378b0ad567fbb40e818b55bbfaf971de82a0267ed16b8a",
               sha256_source="fixture manifest", licence="Apache-2.0 (Megvii YOLOX weights)",
               input="1x3x416x416 float32 BGR 0-255, top-left letterbox 114", labels="coco80", size=3713911),
    ModelEntry("clearway-fomo-face", "fomo", "detect", "fomo_face_detection.tflite",
               (_gh(*_OPENMV, "lib/models/fomo_face_detection.tflite"),),
               sha256="fc3aec94b4b02dc6819db3e2d63bfd8055c9757fb350008538d4c1604aea4cb4",
               sha256_source="fixture manifest", licence="unclear (openmv repo terms)",
               input="96x96x3 int8 RGB", labels="fomo_face_detection_labels.txt",
               label_names=("background", "face"), size=57040),
    ModelEntry("clearway-fastdepth-224", "fastdepth", "depth", "fast_depth_224.tflite",
               (_gh("openmv/openmv", "49a017eafd3aebda9b6b827bd2a367ded1592efc", "lib/models/fast_depth_224.tflite"),),
               sha256="e8957602750f16ac130210868f4403b38b4042f0d10c00b89ec03fc3dc840125",
               sha256_source="fixture manifest", licence="unclear (openmv repo terms)",
               input="224x224 RGB uint8, plain resize", size=1680480),
)

REGISTRY: dict[str, ModelEntry] = {e.name: e for e in ENTRIES}


def get_entry(name: str) -> ModelEntry:
    """The entry called ``name``; a :class:`ModelError` lists the known names otherwise."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise ModelError(f"unknown model '{name}': not a file and not in the registry "
                         f"(known: {', '.join(sorted(REGISTRY))})") from None


def find_entry_by_filename(filename: str) -> ModelEntry | None:
    for e in ENTRIES:
        if e.filename == filename:
            return e
    return None
