"""Make the training stack import on a CPU-only torch: ``torchvision`` without its compiled operators.

PyPI's Linux x86-64 torchvision wheels are CUDA builds: their ``_C.so`` links ``libtorch_cuda.so``, which
the CPU build of torch does not have, so the operators are never registered and ``import torchvision``
dies in ``_meta_registrations`` with ``operator torchvision::nms does not exist``. The CPU torchvision
build lives only on download.pytorch.org, which this project's installs do not use.

Ultralytics needs ``import torchvision`` to succeed and, for detection, only ``torchvision.ops.nms``.
:func:`import_torchvision` therefore defines the two schemas torchvision's Python code registers fake
kernels for (``nms``, ``qnms``) and gives ``nms`` a CPU kernel: Ultralytics' own ``TorchNMS.nms``
(documented to match torchvision exactly). Every other torchvision operator stays absent and raises
``No such operator torchvision::<name>`` if something calls it (detection training and export call
none). Nothing happens when the real operators load.
"""

from __future__ import annotations

import sys
from types import ModuleType

_LIB = None  # the torch.library.Library must stay alive for the registrations to last


def _nms_cpu(dets, scores, iou_threshold: float):
    from ultralytics.utils.nms import TorchNMS

    return TorchNMS.nms(dets, scores, float(iou_threshold))


def _register_nms() -> None:
    global _LIB
    import torch

    if _LIB is not None:
        return
    _LIB = torch.library.Library("torchvision", "DEF")
    _LIB.define("nms(Tensor dets, Tensor scores, float iou_threshold) -> Tensor")
    _LIB.define("qnms(Tensor dets, Tensor scores, float iou_threshold) -> Tensor")
    _LIB.impl("nms", _nms_cpu, "CPU")


def import_torchvision() -> tuple[ModuleType, bool]:
    """Import torchvision, registering the CPU ``nms`` when its compiled ops cannot load.

    Returns ``(torchvision, compat)``, ``compat`` telling whether the fallback was needed.
    """
    try:
        import torchvision

        return torchvision, False
    except RuntimeError as exc:
        if "torchvision::nms" not in str(exc):
            raise
    for name in [m for m in sys.modules if m == "torchvision" or m.startswith("torchvision.")]:
        del sys.modules[name]
    _register_nms()
    import torchvision
    import torchvision.extension

    # torchvision.ops.nms asserts that the compiled ops loaded; the one it needs now exists
    torchvision.extension._has_ops = lambda: True
    return torchvision, True
