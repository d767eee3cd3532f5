"""Object detectors behind one interface (see ``docs/detection.md``).

``load_detector(model, **options)`` recognises the family (YOLOv8/YOLO11/YOLOv5u, SSD with
TFLite post-processing, FOMO, FastestDet, YOLOX, Ultralytics ``.pt``) from the model's tensors.
"""

from .base import RELEVANT_CLASSES, Detector, DetectorOptions, Prepared, dilate_boxes
from .factory import FAMILIES, load_detector, recognise

__all__ = ["FAMILIES", "RELEVANT_CLASSES", "Detector", "DetectorOptions", "Prepared", "dilate_boxes",
           "load_detector", "recognise"]
