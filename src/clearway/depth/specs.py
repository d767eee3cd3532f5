"""What each monocular depth model expects and returns — the only place these facts live.

A :class:`DepthModelSpec` fixes a model family's input size, colour order,
normalisation and output convention. :func:`recognise_spec` picks the spec of a
loaded model from an explicit name, else its file name, else its tensor
signature; :func:`check_input_shape` / :func:`squeeze_output` reject a model
whose tensors disagree with its spec (:class:`~clearway.errors.ModelError`).

Output conventions:

* ``"depth"``: the value grows with distance (FastDepth: roughly metres indoors).
* ``"inverse_depth"``: the value grows with nearness (MiDaS, Depth Anything: relative,
  affine-invariant inverse depth, no unit).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from ..errors import ConfigError, ModelError

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True)
class DepthModelSpec:
    """Pre/post-processing facts of one depth model family.

    Attributes:
        name: spec name used in config (``depth.spec``) and in ``DepthMap.source``.
        input_size: default ``(height, width)`` of the network input, pixels.
        colour: channel order the network wants (``"rgb"`` or ``"bgr"``).
        mean, std: per-channel normalisation applied to pixels scaled to ``[0, 1]``:
            ``x = (pixel / 255 - mean) / std``.
        output: ``"depth"`` (grows with distance) or ``"inverse_depth"`` (grows with nearness).
        metric: True when the output is metres (kept as ``DepthMap.metric_m``).
        multiple_of: input sides must be a multiple of this (ViT patch size), ``None`` = exactly
            ``input_size`` only.
        allowed_sizes: extra accepted square sides besides ``input_size`` (e.g. 392 for DA-V2).
        name_hints: lower-case substrings of file names that identify the family.
        layout: default tensor layout when the model's input shape does not tell (``"nchw"``/``"nhwc"``).
        downscale: how a larger frame is resampled to the network size: ``"area"`` (box filter,
            ``cv2.INTER_AREA``) or ``"linear"`` (``cv2.INTER_LINEAR``, about 10x cheaper). Smaller
            frames are always upscaled bilinearly.
    """

    name: str
    input_size: tuple[int, int]
    colour: Literal["rgb", "bgr"]
    mean: tuple[float, float, float]
    std: tuple[float, float, float]
    output: Literal["depth", "inverse_depth"]
    metric: bool
    multiple_of: int | None = None
    allowed_sizes: tuple[int, ...] = ()
    name_hints: tuple[str, ...] = ()
    layout: Literal["nchw", "nhwc"] = "nchw"
    downscale: Literal["area", "linear"] = "area"

    def accepts_size(self, h: int, w: int) -> bool:
        """Whether a fixed network input of ``h x w`` pixels is valid for this family."""
        if (h, w) == tuple(self.input_size):
            return True
        if self.multiple_of:
            return h % self.multiple_of == 0 and w % self.multiple_of == 0 and h >= 2 * self.multiple_of
        return h == w and h in self.allowed_sizes


FASTDEPTH = DepthModelSpec(
    name="fastdepth",
    input_size=(224, 224),
    colour="rgb",
    mean=(0.0, 0.0, 0.0),
    std=(1.0, 1.0, 1.0),
    output="depth",
    metric=True,  # trained on NYU-Depth-v2: roughly metres indoors, relative outdoors
    name_hints=("fast_depth", "fastdepth", "fast-depth"),
    layout="nhwc",
    # trained and evaluated on nearest-neighbour resizes of NYU frames (dwofk/fast-depth,
    # dataloaders/nyu.py + transforms.py), never on box-filtered ones; the bilinear resize costs
    # 0.13 ms against INTER_AREA's 1.3 ms and scores the same on the shared GT (docs/depth.md)
    downscale="linear",
)

MIDAS_SMALL = DepthModelSpec(
    name="midas_small",
    input_size=(256, 256),
    colour="rgb",
    mean=IMAGENET_MEAN,
    std=IMAGENET_STD,
    output="inverse_depth",
    metric=False,
    name_hints=("midas",),
)

DEPTH_ANYTHING_V2_SMALL = DepthModelSpec(
    name="depth_anything_v2_small",
    input_size=(518, 518),
    colour="rgb",
    mean=IMAGENET_MEAN,
    std=IMAGENET_STD,
    output="inverse_depth",
    metric=False,
    multiple_of=14,  # ViT-S/14: 518 (default) or 392 and other multiples of 14
    allowed_sizes=(392,),
    name_hints=("depth_anything", "depth-anything", "depthanything", "dav2", "da_v2", "da2"),
)

SPECS: dict[str, DepthModelSpec] = {s.name: s for s in (FASTDEPTH, MIDAS_SMALL, DEPTH_ANYTHING_V2_SMALL)}


def get_spec(name: str) -> DepthModelSpec:
    """The spec called ``name`` (:class:`ConfigError` listing the known ones otherwise)."""
    key = name.strip().lower().replace("-", "_")
    aliases = {"midas": "midas_small", "midas_v21_small": "midas_small", "depth_anything": "depth_anything_v2_small",
               "depth_anything_v2": "depth_anything_v2_small", "fast_depth": "fastdepth"}
    key = aliases.get(key, key)
    if key not in SPECS:
        raise ConfigError(f"unknown depth model spec '{name}'; known: {', '.join(SPECS)}")
    return SPECS[key]


def input_layout(shape: Sequence[int], default: str = "nchw") -> str:
    """``"nchw"`` or ``"nhwc"`` from a 4-D input shape (``-1`` = dynamic)."""
    if len(shape) != 4:
        raise ModelError(f"depth model input must be 4-D (batch, ...), got shape {list(shape)}")
    if shape[1] == 3:
        return "nchw"
    if shape[3] == 3:
        return "nhwc"
    return default


def _input_hw(shape: Sequence[int], layout: str) -> tuple[int, int]:
    return (int(shape[2]), int(shape[3])) if layout == "nchw" else (int(shape[1]), int(shape[2]))


def recognise_spec(input_shape: Sequence[int], path: str | Path = "", explicit: str | None = None) -> DepthModelSpec:
    """Choose the spec of a model: ``explicit`` name, else file-name hint, else the input size.

    Input-size rule: 224 -> FastDepth, 256 -> MiDaS small, a multiple of 14 -> Depth Anything V2.
    Raises :class:`ModelError` when nothing matches.
    """
    if explicit:
        return get_spec(explicit)
    stem = Path(path).name.lower()
    for spec in SPECS.values():
        if any(h in stem for h in spec.name_hints):
            return spec
    layout = input_layout(input_shape)
    h, w = _input_hw(input_shape, layout)
    if h > 0 and w > 0:
        if (h, w) == FASTDEPTH.input_size:
            return FASTDEPTH
        if (h, w) == MIDAS_SMALL.input_size:
            return MIDAS_SMALL
        if h % 14 == 0 and w % 14 == 0:
            return DEPTH_ANYTHING_V2_SMALL
    raise ModelError(
        f"cannot tell which depth model {Path(path).name or 'this'} is (input shape {list(input_shape)}); "
        f"set depth.spec to one of {', '.join(SPECS)}"
    )


def check_input_shape(spec: DepthModelSpec, shape: Sequence[int], path: str | Path = "") -> tuple[str, tuple[int, int]]:
    """Layout and network input size ``(h, w)`` for a model input of ``shape``; ModelError if the spec forbids it.

    Dynamic sides (``-1``) take the spec's default size.
    """
    layout = input_layout(shape, spec.layout)
    ch = shape[1] if layout == "nchw" else shape[3]
    if ch not in (3, -1):
        raise ModelError(f"{Path(path).name}: {spec.name} expects 3 colour channels, input shape is {list(shape)}")
    h, w = _input_hw(shape, layout)
    if h <= 0 or w <= 0:
        h, w = spec.input_size
    if not spec.accepts_size(h, w):
        extra = f", or multiples of {spec.multiple_of}" if spec.multiple_of else ""
        raise ModelError(
            f"{Path(path).name}: input {h}x{w} does not match the {spec.name} spec "
            f"({spec.input_size[0]}x{spec.input_size[1]}{extra})"
        )
    return layout, (h, w)


def squeeze_output(spec: DepthModelSpec, out: np.ndarray, size: tuple[int, int], path: str | Path = "") -> np.ndarray:
    """The ``h x w`` float32 map of a raw model output shaped ``[1,h,w]``, ``[1,1,h,w]``, ``[1,h,w,1]`` or ``[h,w]``.

    Raises :class:`ModelError` when the output is not one map of the network input size.
    """
    a = np.asarray(out)
    squeezed = a.reshape([d for d in a.shape if d != 1]) if a.size else a
    if squeezed.shape != tuple(size):
        raise ModelError(
            f"{Path(path).name}: output shape {list(a.shape)} does not match the {spec.name} spec "
            f"(one {size[0]}x{size[1]} map expected)"
        )
    return squeezed.astype(np.float32, copy=False)
