"""Labelled detection datasets: converters (COCO, VOC, KITTI, Udacity CSV, YOLO) -> YOLO, split, check."""

from .check import CheckReport, check_dataset
from .convert import FORMATS, convert, parse_mapping, read_any, remap
from .model import Box, Dataset, Issue, Sample
from .split import grouped_split, parse_ratios
from .yolo import load_data_yaml, read_yolo, write_yolo

__all__ = ["FORMATS", "Box", "CheckReport", "Dataset", "Issue", "Sample", "check_dataset", "convert",
           "grouped_split", "load_data_yaml", "parse_mapping", "parse_ratios", "read_any", "read_yolo", "remap",
           "write_yolo"]
