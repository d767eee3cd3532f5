import json

import numpy as np
import pytest

from clearway.errors import InputError
from clearway.eval import labels as L

from support.paths import shared_path


def write_lines(path, lines):
    path.write_text("\n".join(json.dumps(x) if not isinstance(x, str) else x for x in lines) + "\n")
    return path


def test_navigation_labels_roundtrip(tmp_path):
    grid = np.zeros((6, 8), bool)
    grid[5, 3] = True
    labs = [L.NavLabel(1, True, False, "turn_left", grid, "indoor"), L.NavLabel(0, False, True, "forward")]
    p = L.write_navigation_labels(tmp_path / "nav.jsonl", labs)
    back = L.read_navigation_labels(p)
    assert [b.frame for b in back] == [0, 1]
    assert back[1].grid.tolist() == grid.tolist() and back[1].scenario == "indoor" and not back[1].safe


@pytest.mark.parametrize("line, message", [
    ("{not json", "not valid JSON"),
    ({"frame": 0, "safe": True, "direction": "forward"}, "missing key\\(s\\) obstacle_visible"),
    ({"frame": -1, "obstacle_visible": True, "safe": True, "direction": "forward"}, "'frame' must be"),
    ({"frame": 0, "obstacle_visible": "yes", "safe": True, "direction": "forward"}, "'obstacle_visible' must be"),
    ({"frame": 0, "obstacle_visible": True, "safe": True, "direction": "left"}, "'direction' must be one of"),
    ({"frame": 0, "obstacle_visible": True, "safe": True, "direction": "stop", "grid": [[0, 2]]}, "'grid'"),
    ({"frame": 0, "obstacle_visible": True, "safe": True, "direction": "stop", "colour": 1}, "unknown key"),
    ({"frame": 0, "obstacle_visible": True, "safe": True, "direction": "stop", "image": "nope.png"},
     "image 'nope.png' does not exist"),
])
def test_navigation_labels_errors_name_file_and_line(tmp_path, line, message):
    ok = {"frame": 5, "obstacle_visible": False, "safe": True, "direction": "forward"}
    p = write_lines(tmp_path / "nav.jsonl", ["# comment", ok, "", line])
    with pytest.raises(InputError, match=message) as err:
        L.read_navigation_labels(p)
    assert f"{p}:4:" in str(err.value)


def test_navigation_labels_duplicates_and_empty(tmp_path):
    ok = {"frame": 5, "obstacle_visible": False, "safe": True, "direction": "forward"}
    with pytest.raises(InputError, match=r"nav.jsonl:2: frame 5 already labelled on line 1"):
        L.read_navigation_labels(write_lines(tmp_path / "nav.jsonl", [ok, ok]))
    with pytest.raises(InputError, match="no labels"):
        L.read_navigation_labels(write_lines(tmp_path / "empty.jsonl", ["# nothing"]))
    with pytest.raises(InputError, match="not found"):
        L.read_navigation_labels(tmp_path / "missing.jsonl")


def test_kitti_labels_real_file():
    objs = L.read_kitti_labels(shared_path("data", "depth", "kitti_object", "label_2", "000001.txt"))
    assert [o.type for o in objs[:3]] == ["Truck", "Car", "Cyclist"]
    assert objs[0].xyxy == (599.41, 156.40, 629.75, 189.25) and objs[0].distance_m == pytest.approx(69.44)
    assert sum(o.type == "DontCare" for o in objs) == 4


def test_kitti_labels_malformed(tmp_path):
    p = tmp_path / "000001.txt"
    p.write_text("Car 0 0 0 1 2 3 4 1 1 1 0 0 10 0\nCar 0 0 0 1 2 3\n")
    with pytest.raises(InputError, match=r"000001.txt:2: expected 15 fields, got 7"):
        L.read_kitti_labels(p)


def test_calibrations_real_files():
    mb = L.stereo_geometry(shared_path("data", "stereo", "middlebury2014_Q", "Adirondack", "calib.txt"))
    assert (mb.focal_px, mb.ndisp) == (1038.018, 73) and mb.doffs == pytest.approx(53.271)
    assert mb.baseline_m == pytest.approx(0.176252)
    k = L.stereo_geometry(shared_path("data", "stereo", "kitti_object_000107", "calib", "000107.txt"))
    assert k.focal_px == pytest.approx(721.5377) and k.baseline_m == pytest.approx(0.53273, abs=1e-5)
    assert k.focal_px * k.baseline_m == pytest.approx(384.38, abs=0.01)  # DATA.md: Z = 384.38 / d
    ds = L.stereo_geometry(shared_path("data", "stereo", "drivingstereo", "calib_2018-07-11-14-48-52.txt"))
    assert ds.focal_px * ds.baseline_m == pytest.approx(546.5, abs=0.1)  # DATA.md: Z = 546.5 / d


def test_disparity_and_depth_readers_real_files():
    pfm = L.read_pfm(shared_path("data", "stereo", "middlebury2014_Q", "Adirondack", "disp0GT.pfm"))
    assert pfm.shape == (496, 718)
    assert np.nanmin(pfm) == pytest.approx(9.46, abs=0.05) and np.nanmax(pfm) == pytest.approx(63.0, abs=0.05)
    cones = L.read_disparity_png(shared_path("data", "stereo", "middlebury2003", "cones", "disp2.png"))
    assert (np.nanmin(cones), np.nanmax(cones)) == (5.5, 55.0)  # DATA.md: 5.5-55 px
    tum = L.read_depth_png(shared_path("data", "depth", "tum_rgbd", "TUM_depth.png"), 5000)
    assert np.isfinite(tum).mean() == pytest.approx(0.81, abs=0.01)
    nyu = L.read_nyu_depth(shared_path("data", "depth", "nyu_raw", "NYU_depth.pgm"))
    assert nyu.shape == (480, 640) and np.isfinite(nyu).mean() == pytest.approx(0.93, abs=0.01)
    assert 1.3 < np.nanmin(nyu) and np.nanmax(nyu) < 7


def test_middlebury_depth_matches_datasheet():
    samples = {s.name: s for s in L.read_depth_dataset(shared_path("data", "stereo", "middlebury2014_Q"))}
    z = samples["Adirondack"].gt()
    assert np.nanmin(z) == pytest.approx(1.57, abs=0.01) and np.nanmax(z) == pytest.approx(2.92, abs=0.01)


def test_dataset_discovery_real_folders():
    folder = shared_path("data", "detection", "coco128_train2017_subset")
    assert L.read_detection_dataset(folder)[0] == "yolo"  # auto prefers the folder's YOLO labels (ultralytics val)
    kind, coco = L.read_detection_dataset(folder, "coco")
    assert kind == "coco" and len(coco) == 40 and sum(len(s.names) for s in coco) == 365
    assert sum(int(s.ignore.sum()) for s in coco) == 3
    yolo = L.read_yolo_dataset(shared_path("data", "detection", "coco128_train2017_subset"))
    assert sum(len(s.names) for s in yolo) == 362  # iscrowd excluded from the YOLO files
    # the two label formats agree box by box (DATA.md: to 5e-7 normalised)
    by_name = {s.image.name: s for s in coco}
    for s in yolo[:5]:
        c = by_name[s.image.name]
        assert np.allclose(np.sort(c.xyxy[~c.ignore], axis=0), np.sort(s.xyxy, axis=0), atol=1e-2)
    kind, kitti = L.read_detection_dataset(shared_path("data", "depth", "kitti_object"))
    assert kind == "kitti" and len(kitti) == 7
    stereo = L.read_stereo_dataset(shared_path("data", "stereo"))
    assert len(stereo) == 9 and sum(s.geometry is None for s in stereo) == 1
    depth = L.read_depth_dataset(shared_path("data", "depth"))
    assert len(depth) == 9 and [s.registered for s in depth].count(False) == 1


def test_yolo_dataset_bad_input(tmp_path):
    import cv2

    root = tmp_path / "ds"
    (root / "images").mkdir(parents=True)
    (root / "labels").mkdir()
    (root / "classes.txt").write_text("person\ncar\n")
    cv2.imwrite(str(root / "images" / "a.jpg"), np.zeros((20, 30, 3), np.uint8))
    (root / "labels" / "a.txt").write_text("0 0.5 0.5 0.2 0.2\n7 0.5 0.5 0.2 0.2\n")
    with pytest.raises(InputError, match=r"a.txt:2: class id 7 outside 0..1"):
        L.read_yolo_dataset(root)
    (root / "labels" / "a.txt").write_text("0 0.5 0.5 0.2\n")
    with pytest.raises(InputError, match=r"a.txt:1: expected 'class cx cy w h'"):
        L.read_yolo_dataset(root)
    (root / "labels" / "a.txt").write_text("1 0.5 0.5 0.2 0.4\n")
    (s,) = L.read_yolo_dataset(root)
    assert s.names == ["car"] and s.xyxy.tolist() == [[12.0, 6.0, 18.0, 14.0]]
    (root / "labels" / "b.txt").write_text("0 0.5 0.5 0.2 0.2\n")
    with pytest.raises(InputError, match="b.txt: label file references missing image"):
        L.read_yolo_dataset(root)


def test_coco_bad_input(tmp_path):
    (tmp_path / "images").mkdir()
    base = {"categories": [{"id": 1, "name": "person"}], "images": [], "annotations": []}
    p = tmp_path / "instances_x.json"
    p.write_text(json.dumps(base))
    with pytest.raises(InputError, match="no images"):
        L.read_coco_dataset(p)
    base["images"] = [{"id": 3, "file_name": "gone.jpg", "width": 10, "height": 10}]
    p.write_text(json.dumps(base))
    with pytest.raises(InputError, match="image id 3 references missing file"):
        L.read_coco_dataset(p)
    p.write_text('{"images": [\n  1,\n  }')
    with pytest.raises(InputError, match=r"instances_x.json:3: not valid JSON"):
        L.read_coco_dataset(p)


def test_empty_and_missing_datasets(tmp_path):
    with pytest.raises(InputError, match="no depth ground truth"):
        L.read_depth_dataset(tmp_path)
    with pytest.raises(InputError, match="no stereo ground truth"):
        L.read_stereo_dataset(tmp_path)
    with pytest.raises(InputError, match="not a COCO"):
        L.read_detection_dataset(tmp_path)
    (tmp_path / "label_2").mkdir()
    with pytest.raises(InputError, match="no KITTI label files"):
        L.read_detection_dataset(tmp_path)
    (tmp_path / "label_2" / "000009.txt").write_text("Car 0 0 0 1 2 3 4 1 1 1 0 0 10 0\n")
    with pytest.raises(InputError, match="000009.txt: label file references missing image"):
        L.read_detection_dataset(tmp_path)
    with pytest.raises(InputError, match="not a PFM"):
        (tmp_path / "x.pfm").write_bytes(b"P6\n1 1\n")
        L.read_pfm(tmp_path / "x.pfm")


def test_navigation_labels_that_are_not_text(tmp_path):
    video = tmp_path / "walk.mp4"
    video.write_bytes(b"\x00\x00\x00\x18ftypmp42\xe5\xff\x00binary")
    with pytest.raises(InputError, match="not a text file of JSON lines"):
        L.read_navigation_labels(video)
