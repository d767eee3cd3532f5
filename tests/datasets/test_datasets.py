"""clearway.datasets: converters on golden files and on the shared data, bad inputs, split, check, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from clearway.cli.main import cli
from clearway.datasets import check_dataset, convert, grouped_split, parse_ratios, read_any, read_yolo, remap
from clearway.datasets.coco import read_coco
from clearway.datasets.kitti import read_kitti
from clearway.datasets.split import group_keys, leaked_groups, source_key
from clearway.datasets.udacity import read_udacity_csv
from clearway.datasets.voc import read_voc
from clearway.errors import InputError

from support.paths import shared_path


def _img(path: Path, w: int = 200, h: int = 100) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.full((h, w, 3), 127, np.uint8))
    return path


def _labels(yml: Path) -> dict[str, str]:
    root = yml.parent
    return {p.stem: p.read_text() for p in sorted((root / "labels").glob("*.txt"))}


VOC = """<annotation>
  <filename>a.jpg</filename>
  <size><width>200</width><height>100</height><depth>3</depth></size>
  <object><name>cone</name><difficult>0</difficult>
    <bndbox><xmin>20</xmin><ymin>10</ymin><xmax>60</xmax><ymax>50</ymax></bndbox></object>
  <object><name>pole</name>
    <bndbox><xmin>100</xmin><ymin>0</ymin><xmax>120</xmax><ymax>100</ymax></bndbox></object>
</annotation>
"""

# golden YOLO lines for the boxes above (class cx cy w h, normalised to 200 x 100)
GOLDEN_A = "0 0.200000 0.300000 0.200000 0.400000\n1 0.550000 0.500000 0.100000 1.000000\n"


def test_voc_golden(tmp_path):
    src = tmp_path / "voc"
    _img(src / "a.jpg")
    (src / "a.xml").write_text(VOC)
    yml, ds, _, _ = convert(src, tmp_path / "out", "voc", ratios=None)
    assert ds.classes == ["cone", "pole"]
    assert _labels(yml) == {"a": GOLDEN_A}
    doc = (tmp_path / "out" / "data.yaml").read_text()
    assert "names:" in doc and "0: cone" in doc and "train: train.txt" in doc and "path" not in doc


def test_voc_bad_inputs_name_file_and_line(tmp_path):
    src = tmp_path / "voc"
    _img(src / "a.jpg")
    (src / "a.xml").write_text(VOC.replace("<xmax>60</xmax>", "<xmax>10</xmax>").replace("<xmax>120</xmax>",
                                                                                        "<xmax>260</xmax>"))
    _img(src / "b.jpg")
    (src / "b.xml").write_text("<annotation>\n<filename>b.jpg</filename>\n<object>\n</annotation>\n")
    (src / "c.xml").write_text("<annotation><filename>missing.jpg</filename></annotation>")
    ds = read_voc(src)
    msgs = [str(i) for i in ds.issues]
    assert any("a.xml:5" in m and "inverted" in m for m in msgs), msgs  # the cone's <bndbox> line
    assert any("a.xml:7" in m and "outside the 200x100 image" in m for m in msgs), msgs
    assert any("b.xml:4" in m and "not well-formed" in m for m in msgs), msgs
    assert any("c.xml" in m and "missing.jpg" in m for m in msgs), msgs
    assert [len(s.boxes) for s in ds.samples] == [0]


def test_coco_golden_and_bad(tmp_path):
    _img(tmp_path / "images" / "a.jpg")
    doc = {"images": [{"id": 7, "file_name": "a.jpg", "width": 200, "height": 100},
                      {"id": 8, "file_name": "gone.jpg", "width": 200, "height": 100}],
           "categories": [{"id": 3, "name": "cone"}, {"id": 9, "name": "pole"}],
           "annotations": [{"id": 1, "image_id": 7, "category_id": 3, "bbox": [20, 10, 40, 40], "iscrowd": 0},
                           {"id": 2, "image_id": 7, "category_id": 9, "bbox": [100, 0, 20, 100]},
                           {"id": 3, "image_id": 7, "category_id": 3, "bbox": [0, 0, 200, 100], "iscrowd": 1},
                           {"id": 4, "image_id": 7, "category_id": 42, "bbox": [0, 0, 5, 5]},
                           {"id": 5, "image_id": 7, "category_id": 3, "bbox": [0, 0, "x", 5]}]}
    js = tmp_path / "instances.json"
    js.write_text(json.dumps(doc))
    yml, ds, _, _ = convert(js, tmp_path / "out", ratios=None)
    assert _labels(yml) == {"a": GOLDEN_A}
    msgs = [str(i) for i in ds.issues]
    assert any("gone.jpg" in m for m in msgs)
    assert any("annotations[3] (id 4): category_id 42" in m for m in msgs)
    assert any("annotations[4] (id 5)" in m for m in msgs)
    bad = tmp_path / "bad.json"
    bad.write_text('{\n  "images": [\n  ,]\n}')
    assert str(read_coco(bad).issues[0]).startswith(f"{bad}:3: invalid JSON")


def test_kitti_golden_and_bad(tmp_path):
    _img(tmp_path / "image_2" / "000001.png")
    (tmp_path / "label_2").mkdir()
    (tmp_path / "label_2" / "000001.txt").write_text(
        "Car 0.00 0 -1.57 20 10 60 50 1.5 1.6 3.9 1 1 10 0\n"
        "DontCare -1 -1 -10 0 0 30 30 -1 -1 -1 -1000 -1000 -1000 -10\n"
        "Pedestrian 0.00 0 0 100 0 120 100 1.7 0.6 0.8 2 1 20 0\n"
        "Cyclist 0 0\n")
    yml, ds, _, _ = convert(tmp_path / "label_2", tmp_path / "out", ratios=None)
    assert ds.classes == ["Car", "Pedestrian"]
    assert _labels(yml) == {"000001": GOLDEN_A}
    assert [str(i) for i in ds.issues] == [f"{tmp_path / 'label_2' / '000001.txt'}:4: expected 15 or 16 fields, got 3"]


@pytest.mark.parametrize("header,row", [
    ("frame,xmin,xmax,ymin,ymax,class_id", "{f},{x1},{x2},{y1},{y2},{c}"),          # labels_train.csv
    ("xmin,ymin,xmax,ymax,Frame,Label,Preview URL", "{x1},{y1},{x2},{y2},{f},{n},http://x.invalid"),  # CrowdAI variant
])
def test_udacity_csv_golden(tmp_path, header, row):
    _img(tmp_path / "images" / "a.jpg")
    rows = [row.format(f="a.jpg", x1=20, y1=10, x2=60, y2=50, c=1, n="car"),
            row.format(f="a.jpg", x1=100, y1=0, x2=120, y2=100, c=3, n="pedestrian")]
    csv = tmp_path / "labels_trainval.csv"
    csv.write_text(header + "\n" + "\n".join(rows) + "\n")
    yml, ds, _, _ = convert(csv, tmp_path / "out", ratios=None)
    assert ds.classes == ["car", "pedestrian"]
    assert _labels(yml) == {"a": GOLDEN_A}


def test_udacity_csv_bad_rows_carry_line_numbers(tmp_path):
    _img(tmp_path / "images" / "a.jpg")
    csv = tmp_path / "labels_train.csv"
    csv.write_text("frame,xmin,xmax,ymin,ymax,class_id\na.jpg,20,60,10,50,1\na.jpg,x,60,10,50,1\n"
                   "a.jpg,20,60,10,50,9\nb.jpg,1,2,1,2,1\na.jpg,60,20,10,50,1\n")
    ds = read_udacity_csv(csv)
    assert [str(i).split(": ", 1)[0] for i in ds.issues] == [f"{csv}:{n}" for n in (3, 4, 5, 6)]
    assert "class_id 9 has no name" in str(ds.issues[1])
    bad = tmp_path / "other.csv"
    bad.write_text("a,b,c\n1,2,3\n")
    assert "header must name" in str(read_udacity_csv(bad).issues[0])


def test_yolo_roundtrip_and_bad_lines(tmp_path):
    src = tmp_path / "voc"
    _img(src / "a.jpg")
    (src / "a.xml").write_text(VOC)
    yml, *_ = convert(src, tmp_path / "y1", ratios=None)
    yml2, ds2, _, _ = convert(yml, tmp_path / "y2", ratios=None)
    assert _labels(yml2) == {"a": GOLDEN_A} and ds2.classes == ["cone", "pole"]
    lab = tmp_path / "y1" / "labels" / "a.txt"
    lab.write_text(GOLDEN_A + "5 0.5 0.5 0.1 0.1\n0 0.5 0.5\n0 1.2 0.5 0.5 0.5\n0 0.1 0.1 0.3 0.1 0.3 0.4\n")
    ds, _ = read_yolo(yml)
    msgs = [str(i) for i in ds.issues]
    assert msgs == [f"{lab}:3: class id 5 outside 0..1",
                    f"{lab}:4: expected 'class cx cy w h' (5 fields) or a polygon, got 3 fields",
                    f"{lab}:5: normalised box (0.95, 0.25, 1.45, 0.75) is outside 0..1"]
    assert len(ds.samples[0].boxes) == 3  # the polygon line becomes its bounding box


def test_remap_merge_and_drop(tmp_path):
    src = tmp_path / "voc"
    _img(src / "a.jpg")
    (src / "a.xml").write_text(VOC)
    ds = read_voc(src)
    merged, rep = remap(ds, {"cone": "obstacle", "pole": "obstacle"})
    assert merged.classes == ["obstacle"] and [b.name for b in merged.samples[0].boxes] == ["obstacle"] * 2
    dropped, rep = remap(ds, {"pole": None})
    assert dropped.classes == ["cone"] and rep.dropped == {"pole": 1}
    only, rep = remap(ds, classes=["pole"])
    assert only.classes == ["pole"] and rep.dropped == {"cone": 1}
    with pytest.raises(InputError, match="unknown classes"):
        remap(ds, {"tree": "x"})


def test_stairs_voc_grouped_split(tmp_path):
    src = shared_path("data", "training", "stairs_voc")
    yml, ds, _, assignment = convert(src, tmp_path / "stairs", "voc", link=True)
    assert len(ds.samples) == 542 and ds.classes == ["Stairs"]
    assert sum(len(s.boxes) for s in ds.samples) == 1634 and sum(not s.boxes for s in ds.samples) == 20
    counts = {k: list(assignment.values()).count(k) for k in ("train", "val", "test")}
    assert abs(counts["train"] / 542 - 0.8) < 0.02 and abs(counts["val"] / 542 - 0.1) < 0.02
    assert leaked_groups(assignment) == {}
    report = check_dataset(yml)
    assert report.ok, report.lines()
    assert report.images == counts and report.empty_images == 20


def test_shared_coco_json_matches_shared_yolo_labels(tmp_path):
    root = shared_path("data", "detection", "coco128_train2017_subset")
    yml, ds, _, _ = convert(root / "instances_subset.json", tmp_path / "coco", images=root / "images", ratios=None)
    names = [n.strip() for n in (root / "classes.txt").read_text().splitlines()]
    ours = read_yolo(yml)[0]
    theirs = {s.image.name: s for s in read_any(root, "yolo").samples} if (root / "data.yaml").exists() else None
    assert len(ds.samples) == 40 and sum(len(s.boxes) for s in ds.samples) == 362  # 365 minus 3 iscrowd
    for s in ours.samples:
        ref = np.loadtxt(root / "labels" / (s.image.stem + ".txt"), ndmin=2)
        got = np.array([[names.index(b.name), (b.x1 + b.x2) / 2 / s.width, (b.y1 + b.y2) / 2 / s.height,
                         b.w / s.width, b.h / s.height] for b in s.boxes]).reshape(-1, 5)
        key = np.lexsort(ref.T[::-1])
        assert np.allclose(got[np.lexsort(got.T[::-1])], ref[key], atol=2e-6), s.image.name
    assert theirs is None or len(theirs) == 40


def test_shared_kitti_label_2(tmp_path):
    root = shared_path("data", "depth", "kitti_object")
    ds = read_kitti(root / "label_2")
    assert len(ds.samples) == 7 and not ds.issues
    assert set(ds.classes) <= {"Car", "Van", "Truck", "Pedestrian", "Person_sitting", "Cyclist", "Tram", "Misc"}
    assert all(s.width == 1242 or s.width > 1000 for s in ds.samples)
    first = (root / "label_2").glob("*.txt").__next__()
    n = sum(1 for ln in first.read_text().splitlines() if ln.split() and ln.split()[0] != "DontCare")
    assert len(next(s for s in ds.samples if s.image.stem == first.stem).boxes) == n


def test_source_key_and_blocks():
    assert source_key("0002_png.rf.19d56b44496609ea1ba1ecc1946fe8f8") == "0002"
    assert source_key("stairs_2_jpg.rf.a89c3d81d9d262b018a61a76ce649234__2") == "stairs_2"
    assert source_key("frame_0001") == "frame_0001"
    keys = group_keys(["v_0001", "v_0002", "v_0003", "v_0004", "w_0001"], block=2)
    assert keys[0] == keys[1] != keys[2] == keys[3] != keys[4]


def test_parse_ratios():
    assert parse_ratios("80/10/10") == pytest.approx((0.8, 0.1, 0.1))
    assert parse_ratios("0.9,0.1") == pytest.approx((0.9, 0.1, 0.0))
    for bad in ("a/b/c", "0/50/50", "1/2/3/4"):
        with pytest.raises(InputError):
            parse_ratios(bad)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 30), st.integers(1, 4)), min_size=1, max_size=40), st.integers(0, 5))
def test_split_never_straddles_a_group(spec, seed):
    stems = [f"{src:04d}_png.rf.{copy:032x}" for src, n in spec for copy in range(n)]
    a = grouped_split(stems, (0.8, 0.1, 0.1), seed)
    assert len(a) == len(stems) and set(a) <= {"train", "val", "test"}
    by_group: dict[str, set[str]] = {}
    for s, split in zip(stems, a):
        by_group.setdefault(source_key(s), set()).add(split)
    assert all(len(v) == 1 for v in by_group.values())
    assert a == grouped_split(stems, (0.8, 0.1, 0.1), seed)  # seeded: reproducible


def test_check_reports_leaks_and_orphans(tmp_path):
    src = tmp_path / "voc"
    for i in range(3):
        _img(src / f"0001_png.rf.{i:032x}.jpg")
        (src / f"0001_png.rf.{i:032x}.xml").write_text(VOC.replace("a.jpg", f"0001_png.rf.{i:032x}.jpg"))
    yml, *_ = convert(src, tmp_path / "out", ratios=None)
    root = yml.parent
    lines = (root / "train.txt").read_text().splitlines()
    (root / "train.txt").write_text("\n".join(lines[:2]) + "\n")
    (root / "val.txt").write_text(lines[2] + "\n")
    (root / "data.yaml").write_text((root / "data.yaml").read_text() + "val: val.txt\n")
    (root / "labels" / "orphan.txt").write_text("0 0.5 0.5 0.1 0.1\n")
    rep = check_dataset(yml)
    assert not rep.ok
    assert rep.leaks == {"0001": {"train", "val"}}
    assert any("orphan.txt: label file without an image" in str(i) for i in rep.issues)


def test_cli_convert_split_check(tmp_path):
    src = tmp_path / "voc"
    for i in range(10):
        _img(src / f"{i:04d}_png.rf.{0:032x}.jpg")
        (src / f"{i:04d}_png.rf.{0:032x}.xml").write_text(VOC.replace("a.jpg", f"{i:04d}_png.rf.{0:032x}.jpg"))
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["data", "convert", str(src), str(out), "--map", "pole=", "--seed", "3"])
    assert r.exit_code == 0, r.output
    assert "10 images, 10 boxes, classes cone" in r.output and "dropped boxes: pole 10" in r.output
    r = CliRunner().invoke(cli, ["data", "split", str(out), "--split", "50/50/0"])
    assert r.exit_code == 0 and "train: 5 images" in r.output and "val: 5 images" in r.output, r.output
    r = CliRunner().invoke(cli, ["data", "check", str(out)])
    assert r.exit_code == 0 and "0 problem(s), 0 leaked group(s)" in r.output, r.output
    r = CliRunner().invoke(cli, ["data", "convert", str(src), str(out)])
    assert r.exit_code == 2 and "is not empty" in r.output
    r = CliRunner().invoke(cli, ["data", "convert", str(tmp_path / "out" / "labels"), str(tmp_path / "o2")])
    assert r.exit_code == 2 and "cannot tell the annotation format" in r.output


def test_data_yaml_given_by_a_relative_path(tmp_path, monkeypatch):
    """Regression: a data.yaml without `path`, named relative to the working folder, resolved its split
    lists against the folder twice (runs/data/x/runs/data/x/train.txt)."""
    src = tmp_path / "voc"
    _img(src / "a.jpg")
    (src / "a.xml").write_text(VOC)
    convert(src, tmp_path / "runs" / "data" / "x", ratios=None)
    monkeypatch.chdir(tmp_path)
    ds, splits = read_yolo(Path("runs/data/x/data.yaml"))
    assert [p.name for p in splits["train"]] == ["a.jpg"] and len(ds.samples[0].boxes) == 2
