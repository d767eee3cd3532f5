"""One YOLO label reader and one folder evaluator: ``clearway.eval.labels`` / ``clearway.eval.runners``."""

from __future__ import annotations

import gc
import warnings

from clearway.eval.labels import read_yolo_labels


def test_yolo_label_reader_closes_its_file(tmp_path):
    p = tmp_path / "l.txt"
    p.write_text("3 0.5 0.25 0.2 0.1\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        read_yolo_labels(p, 200, 100)
        gc.collect()
    leaks = [str(w.message) for w in caught if issubclass(w.category, ResourceWarning)]
    assert not leaks, leaks
