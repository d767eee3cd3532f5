"""The FOMO-style network: the first MobileNetV2 blocks (width 0.35) and a per-class heat-map head at 1/8.

As Edge Impulse's FOMO: MobileNetV2 cut at stride 8 (its ``block_6_expand_relu``: the 1x1 expansion of
the first stride-16 block, before its depthwise stride) and a head of a 1x1 conv (32, ReLU) and a 1x1
conv to ``1 + classes`` logits, class 0 = background. Input ``[N, 3, H, W]`` RGB in 0..1 (normalised
inside the model); :class:`FomoExport` adds the softmax and the NHWC ``[N, H/8, W/8, 1 + classes]``
layout that :class:`clearway.detect.fomo.FomoDetector` reads.
"""

from __future__ import annotations

import torch
from torch import nn


def make_divisible(v: float, divisor: int = 8) -> int:
    """MobileNet's channel rounding: nearest multiple of ``divisor``, never 10 % below ``v``."""
    new = max(divisor, int(v + divisor / 2) // divisor * divisor)
    return new + divisor if new < 0.9 * v else new


def _conv_bn(cin: int, cout: int, k: int, stride: int = 1, groups: int = 1, act: bool = True) -> nn.Sequential:
    layers: list[nn.Module] = [nn.Conv2d(cin, cout, k, stride, k // 2, groups=groups, bias=False), nn.BatchNorm2d(cout)]
    if act:
        layers.append(nn.ReLU6(inplace=True))
    return nn.Sequential(*layers)


class InvertedResidual(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int, expand: int):
        super().__init__()
        hidden = cin * expand
        layers: list[nn.Module] = []
        if expand != 1:
            layers.append(_conv_bn(cin, hidden, 1))
        layers += [_conv_bn(hidden, hidden, 3, stride, groups=hidden), _conv_bn(hidden, cout, 1, act=False)]
        self.block = nn.Sequential(*layers)
        self.residual = stride == 1 and cin == cout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.block(x)
        return x + y if self.residual else y


class FomoNet(nn.Module):
    """MobileNetV2 (width ``alpha``) to stride 8 + FOMO head; returns logits ``[N, 1 + classes, H/8, W/8]``."""

    # (expansion t, channels c, repeats n, stride s) of MobileNetV2 up to stride 8
    STAGES = ((1, 16, 1, 1), (6, 24, 2, 2), (6, 32, 3, 2))

    def __init__(self, num_classes: int, alpha: float = 0.35, head: int = 32):
        super().__init__()
        self.num_classes, self.alpha = num_classes, alpha
        c = make_divisible(32 * alpha)
        layers: list[nn.Module] = [_conv_bn(3, c, 3, 2)]
        for t, ch, n, s in self.STAGES:
            out = make_divisible(ch * alpha)
            for i in range(n):
                layers.append(InvertedResidual(c, out, s if i == 0 else 1, t))
                c = out
        layers.append(_conv_bn(c, c * 6, 1))  # block_6_expand + ReLU6: where FOMO cuts MobileNetV2
        self.backbone = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.Conv2d(c * 6, head, 1), nn.ReLU(inplace=True), nn.Conv2d(head, 1 + num_classes, 1))
        self.register_buffer("mean", torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.backbone((x - self.mean) / self.std))


class FomoExport(nn.Module):
    """Inference form: per-cell softmax, NHWC ``[N, H/8, W/8, 1 + classes]`` (the FOMO output convention)."""

    def __init__(self, net: FomoNet):
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.net(x), dim=1).permute(0, 2, 3, 1)
