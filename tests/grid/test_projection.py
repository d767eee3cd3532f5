"""Grid projection: brute-force references, properties, dense maps, distances, bad input."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clearway.config import GridConfig
from clearway.errors import InputError
from clearway.grid import block_reduce, boxes_mask, boxes_nearest, cell_nearest, projection
from clearway.grid.projection import cell_edges

G = GridConfig()  # the projections take every setting explicitly; these tests use the config's defaults


def project_boxes(xyxy, image_size, rows=G.rows, cols=G.cols, min_overlap=G.min_overlap):
    return projection.project_boxes(xyxy, image_size, rows, cols, min_overlap)


def project_score_map(score_map, rows=G.rows, cols=G.cols, threshold=G.score_threshold, reduce=G.score_reduce):
    return projection.project_score_map(score_map, rows, cols, threshold, reduce)


def project_dense(obstacle_map, rows=G.rows, cols=G.cols, threshold=G.dense_threshold, mode=G.dense_mode,
                  share=G.dense_share, valid=None):
    return projection.project_dense(obstacle_map, rows, cols, threshold, mode, share, valid)


def ref_boxes(boxes, size, rows, cols, min_overlap=0.0):
    """Per-cell, per-box Python loops: positive-area overlap (or single-box coverage >= min_overlap)."""
    w, h = size
    ex, ey = cell_edges(w, cols).tolist(), cell_edges(h, rows).tolist()
    out = np.zeros((rows, cols), bool)
    for r in range(rows):
        for c in range(cols):
            for x1, y1, x2, y2 in np.asarray(boxes, np.float64).reshape(-1, 4).tolist():
                if x2 <= x1 or y2 <= y1:
                    continue
                ox = max(0.0, min(x2, ex[c + 1]) - max(x1, ex[c]))
                oy = max(0.0, min(y2, ey[r + 1]) - max(y1, ey[r]))
                if min_overlap == 0 and ox > 0 and oy > 0:
                    out[r, c] = True
                elif min_overlap > 0 and (oy * ox) / ((w / cols) * (h / rows)) >= min_overlap:
                    out[r, c] = True
    return out


sizes = st.tuples(st.integers(1, 2000), st.integers(1, 2000))
grid_dims = st.tuples(st.integers(1, 64), st.integers(1, 64))


@st.composite
def boxes_for(draw, size, n_max=12, integer=None):
    w, h = size
    integer = draw(st.booleans()) if integer is None else integer
    n = draw(st.integers(0, n_max))
    out = []
    for _ in range(n):
        if integer:  # hits cell edges exactly, and the frame borders
            xs = sorted(draw(st.integers(-w // 4 - 1, w + w // 4 + 1)) for _ in range(2))
            ys = sorted(draw(st.integers(-h // 4 - 1, h + h // 4 + 1)) for _ in range(2))
        else:
            f = st.floats(-0.3, 1.3, allow_nan=False)
            xs = sorted(draw(f) * w for _ in range(2))
            ys = sorted(draw(f) * h for _ in range(2))
        out.append([xs[0], ys[0], xs[1], ys[1]])
    dtype = draw(st.sampled_from([np.float32, np.float64]))
    return np.array(out, dtype).reshape(-1, 4)


@settings(max_examples=150, deadline=None)
@given(st.data(), sizes, grid_dims)
def test_boxes_match_brute_force(data, size, dims):
    rows, cols = dims
    boxes = data.draw(boxes_for(size))
    np.testing.assert_array_equal(project_boxes(boxes, size, rows, cols), ref_boxes(boxes, size, rows, cols))


@settings(max_examples=60, deadline=None)
@given(st.data(), sizes, st.tuples(st.integers(1, 12), st.integers(1, 12)), st.floats(0.01, 1.0))
def test_min_overlap_matches_brute_force(data, size, dims, f):
    rows, cols = dims
    boxes = data.draw(boxes_for(size, n_max=6))
    got = project_boxes(boxes, size, rows, cols, min_overlap=f)
    np.testing.assert_array_equal(got, ref_boxes(boxes, size, rows, cols, f))
    assert not (got & ~project_boxes(boxes, size, rows, cols)).any()  # coverage >= f implies overlap


@settings(max_examples=80, deadline=None)
@given(st.data(), sizes, grid_dims)
def test_monotone_and_order_invariant(data, size, dims):
    rows, cols = dims
    boxes = data.draw(boxes_for(size))
    extra = data.draw(boxes_for(size, n_max=3))
    base = project_boxes(boxes, size, rows, cols)
    more = project_boxes(np.concatenate([boxes, extra.astype(boxes.dtype)]), size, rows, cols)
    assert not (base & ~more).any(), "adding a box cleared a cell"
    perm = data.draw(st.permutations(range(len(boxes)))) if len(boxes) else []
    np.testing.assert_array_equal(project_boxes(boxes[list(perm)], size, rows, cols), base)


def test_seed_style_example_and_edges():
    # 640x480 onto 6x8: cells are 80 x 80 pixels
    occ = project_boxes([[0, 0, 80, 80]], (640, 480))
    assert occ.sum() == 1 and occ[0, 0]  # touching the next cell's edge is not overlapping it
    occ = project_boxes([[79.5, 79.5, 80.5, 80.5]], (640, 480))
    assert occ[:2, :2].all() and occ.sum() == 4
    occ = project_boxes([[-100, 400, 1000, 2000]], (640, 480))  # clipped to the frame
    assert occ[5].all() and occ.sum() == 8
    assert not project_boxes([[700, 0, 800, 100], [-50, -50, -1, -1]], (640, 480)).any()  # outside
    assert not project_boxes([[10, 10, 10, 50], [20, 30, 60, 30]], (640, 480)).any()  # zero area ignored
    assert project_boxes(np.zeros((0, 4)), (640, 480)).shape == (6, 8)
    assert project_boxes([[0, 0, 96, 96]], (96, 96), 3, 4).all()


@pytest.mark.filterwarnings("ignore:invalid value encountered")
@pytest.mark.parametrize("box, match", [
    ([np.nan, 0, 10, 10], "NaN or infinite"),
    ([0, 0, np.inf, 10], "NaN or infinite"),
    ([50, 0, 10, 10], "inverted"),
    ([0, 50, 10, 10], "inverted"),
])
def test_bad_boxes(box, match):
    with pytest.raises(InputError, match=match):
        project_boxes([[0, 0, 5, 5], box], (640, 480))


@pytest.mark.parametrize("rows, cols", [(0, 8), (6, 0), (65, 8), (6, 65), (2.5, 8)])
def test_bad_grid_size(rows, cols):
    with pytest.raises(InputError, match="grid (rows|cols)"):
        project_boxes([[0, 0, 5, 5]], (640, 480), rows, cols)
    with pytest.raises(InputError, match="grid (rows|cols)"):
        project_score_map(np.zeros((12, 12)), rows, cols)


@pytest.mark.parametrize("size", [(-640, 480), (640, 0), (np.nan, 480), (640,)])
def test_bad_image_size(size):
    with pytest.raises(InputError, match="image_size"):
        project_boxes([[0, 0, 5, 5]], size)


def test_bad_box_shape_and_overlap():
    with pytest.raises(InputError, match=r"\(N, 4\)"):
        project_boxes([[0, 0, 5]], (640, 480))
    with pytest.raises(InputError, match="min_overlap"):
        project_boxes([[0, 0, 5, 5]], (640, 480), min_overlap=1.5)


# --------------------------------------------------------------------------- dense maps


def ref_block(a, rows, cols, how):
    h, w = a.shape
    out = np.zeros((rows, cols))
    for r in range(rows):
        for c in range(cols):
            vals, wts = [], []
            for i in range(h):
                for j in range(w):
                    oy = min((r + 1) * h / rows, i + 1) - max(r * h / rows, i)
                    ox = min((c + 1) * w / cols, j + 1) - max(c * w / cols, j)
                    if oy > 0 and ox > 0:
                        vals.append(float(a[i, j]))
                        wts.append(ox * oy)
            out[r, c] = {"max": max(vals), "min": min(vals)}.get(how) if how != "mean" else (
                np.dot(vals, wts) / np.sum(wts))
    return out


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 20), st.integers(1, 20), st.integers(1, 9), st.integers(1, 9),
       st.sampled_from(["max", "min", "mean"]), st.integers(0, 2**32 - 1))
def test_block_reduce_matches_brute_force(h, w, rows, cols, how, seed):
    a = np.random.default_rng(seed).random((h, w)).astype(np.float32)
    got = block_reduce(a, rows, cols, how)
    want = ref_block(a, rows, cols, how)
    if how == "mean":
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    else:
        np.testing.assert_array_equal(got, want.astype(np.float32))


def test_score_map_uneven_and_threshold():
    s = np.zeros((12, 12), np.float32)
    s[0, 0] = 0.9  # map cell 0 spans grid cols 0 only (12 map cols over 8 grid cols: 1.5 each)
    s[5, 4] = 0.6  # map col 4 spans [4/12, 5/12) of the width = grid cols 2 and 3 ([2/8, 4/8))
    occ = project_score_map(s, 6, 8, threshold=0.5)
    assert occ[0, 0] and occ[2, 2] and occ[2, 3] and occ.sum() == 3
    assert not project_score_map(s, 6, 8, threshold=0.95).any()
    assert project_score_map(s, 6, 8, threshold=0.2, reduce="mean").sum() == 1  # (0,0): mean 0.3; (2,2), (2,3): 0.1


def test_score_map_mean_value():
    s = np.zeros((12, 12), np.float32)
    s[0, 0] = 0.9
    # grid cell (0,0) spans map rows [0, 2) and cols [0, 1.5): area 3, score mass 0.9 -> mean 0.3
    np.testing.assert_allclose(block_reduce(s, 6, 8, "mean")[0, 0], 0.3, rtol=1e-6)


def test_bad_score_maps():
    for bad, match in [(np.zeros((12, 12, 3)), "2-D"), (np.zeros((0, 12)), "2-D"), (np.zeros(12), "2-D"),
                       (np.full((4, 4), np.nan), "NaN"), (np.array([["a"]]), "numeric")]:
        with pytest.raises(InputError, match=match):
            project_score_map(bad)
    with pytest.raises(InputError, match="reduce"):
        project_score_map(np.zeros((4, 4)), reduce="median")


def test_dense_share_and_mean():
    m = np.zeros((480, 640), np.float32)
    m[0:8, 0:8] = 1.0  # 64 px of a 6400 px cell: share 0.01
    assert not project_dense(m, share=0.1)[0, 0]
    assert project_dense(m, share=0.01)[0, 0]
    assert project_dense(m, share=0.0).sum() == 1  # any obstacle pixel, never an empty cell
    m[400:480, 560:640] = 0.7
    assert project_dense(m, mode="mean", threshold=0.6)[5, 7] and project_dense(m, mode="mean").sum() == 1
    valid = np.ones_like(m, bool)
    valid[400:, 560:] = False  # e.g. out of range
    assert not project_dense(m, mode="mean", valid=valid)[5, 7]
    with pytest.raises(InputError, match="mode"):
        project_dense(m, mode="max")


# --------------------------------------------------------------------------- distances


def test_boxes_nearest():
    boxes = [[0, 0, 100, 100], [150, 0, 200, 60], [600, 400, 640, 480]]
    near = boxes_nearest(boxes, [4.0, 2.0, np.nan], (640, 480), 6, 8)
    assert near[0, 0] == 4.0 and near[0, 1] == 2.0 and near[0, 2] == 2.0 and near[1, 1] == 4.0
    assert np.isnan(near[5, 7]) and np.isnan(near[3, 3])
    with pytest.raises(InputError, match="distance_m"):
        boxes_nearest(boxes, [1.0], (640, 480), 6, 8)


def test_cell_nearest_and_mask():
    d = np.full((48, 64), 10.0, np.float32)
    d[0:4, 0:4] = 1.5
    d[40:, 60:] = np.nan
    mask = np.zeros_like(d, bool)
    mask[0:8, 0:8] = True
    mask[40:, 56:] = True
    near = cell_nearest(d, mask, 6, 8)
    assert near[0, 0] == 1.5 and np.isnan(near[2, 2]) and near[5, 7] == 10.0
    assert np.nanmin(cell_nearest(d, None, 6, 8)) == 1.5


def test_boxes_mask_matches_pixel_rule():
    m = boxes_mask([[1.5, 0, 3, 2]], (4, 5))
    assert m.tolist() == [[False, True, True, False, False]] * 2 + [[False] * 5] * 2


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_exact_at_unrepresentable_edges(dtype):
    size, rows, cols = (100, 70), 7, 3  # x edges at 100/3, 200/3; y edges at 10, 20, ...
    e = cell_edges(100, 3)[1]
    near = [np.nextafter(dtype(e), dtype(-np.inf)), dtype(e), np.nextafter(dtype(e), dtype(np.inf))]
    boxes = np.array([[x, 0, x + 5, 10] for x in near] + [[0, 0, x, 10] for x in near], dtype)
    for b in boxes:
        np.testing.assert_array_equal(project_boxes(b[None], size, rows, cols), ref_boxes(b[None], size, rows, cols))


def loop_boxes(boxes, size, rows, cols):
    """A plain per-cell loop: a cell is set by the first box that overlaps it with positive area."""
    w, h = size
    ex, ey = cell_edges(w, cols).tolist(), cell_edges(h, rows).tolist()
    out = np.zeros((rows, cols), bool)
    kept = [b for b in np.asarray(boxes, np.float64).reshape(-1, 4).tolist() if b[2] > b[0] and b[3] > b[1]]
    for r in range(rows):
        for c in range(cols):
            for x1, y1, x2, y2 in kept:
                if x1 < ex[c + 1] and x2 > ex[c] and y1 < ey[r + 1] and y2 > ey[r]:
                    out[r, c] = True
                    break
    return out


@settings(max_examples=40, deadline=None)
@given(st.data(), sizes, st.tuples(st.integers(1, 64), st.integers(1, 64)))
def test_many_boxes_match_a_plain_per_cell_loop(data, size, dims):
    """Enough boxes x cells for the integer-range path (``MATMUL_MAX_WORK``) as well."""
    from clearway.grid import projection

    rows, cols = dims
    boxes = data.draw(boxes_for(size, n_max=120))
    got = project_boxes(boxes, size, rows, cols)
    np.testing.assert_array_equal(got, loop_boxes(boxes, size, rows, cols))
    if len(boxes):  # both paths agree wherever either is used
        proper = boxes[(boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1])]
        painted = projection._bitmask_rows(proper, projection._lookup(size, rows, cols), rows, cols)
        np.testing.assert_array_equal(painted, got)


def test_integer_range_path_on_a_large_scene():
    from clearway.bench.micro.grid import sample_boxes
    from clearway.grid import projection

    boxes = sample_boxes(1000, (640, 480), seed=3)
    assert len(boxes) * 48 * 64 > projection.MATMUL_MAX_WORK
    np.testing.assert_array_equal(project_boxes(boxes, (640, 480), 48, 64), loop_boxes(boxes, (640, 480), 48, 64))
    np.testing.assert_array_equal(project_boxes(boxes.astype(np.float64), (640, 480), 48, 64),
                                  loop_boxes(boxes, (640, 480), 48, 64))
