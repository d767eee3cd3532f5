"""One list of image-file suffixes: every reader of image folders accepts what ``clearway run`` reads."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from clearway.eval.labels import read_yolo_dataset
from clearway.io.sources import parse_spec


@pytest.mark.parametrize("suffix", [".tif", ".webp", ".ppm"])
def test_eval_reads_every_image_kind_the_run_source_reads(tmp_path, suffix):
    (tmp_path / "images").mkdir()
    (tmp_path / "labels").mkdir()
    assert cv2.imwrite(str(tmp_path / "images" / f"a{suffix}"), np.full((40, 60, 3), 128, np.uint8))
    (tmp_path / "labels" / "a.txt").write_text("0 0.5 0.5 0.2 0.2\n")
    (tmp_path / "classes.txt").write_text("person\n")
    assert parse_spec(str(tmp_path / "images")).kind == "images"  # clearway run takes the folder
    samples = read_yolo_dataset(tmp_path)
    assert [s.image.name for s in samples] == [f"a{suffix}"]
    assert (samples[0].width, samples[0].height) == (60, 40)
