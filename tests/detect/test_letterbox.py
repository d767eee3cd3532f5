import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from clearway.detect import letterbox as lbx

sizes = st.integers(min_value=2, max_value=1500)


@settings(max_examples=200, deadline=None)
@given(sh=sizes, sw=sizes, dh=st.integers(32, 1024), dw=st.integers(32, 1024), center=st.booleans(),
       fx=st.floats(0, 1), fy=st.floats(0, 1))
def test_round_trip_is_exact(sh, sw, dh, dw, center, fx, fy):
    lb = lbx.plan((sh, sw), (dh, dw), center)
    # content fits and is centred (or top-left) as documented
    assert 0 <= lb.left and lb.left + lb.new_w <= dw and 0 <= lb.top and lb.top + lb.new_h <= dh
    assert lb.new_w == dw or lb.new_h == dh  # one side fills the input
    if not center:
        assert lb.top == 0 and lb.left == 0
    else:
        assert abs((dw - lb.new_w) - 2 * lb.left) <= 1 and abs((dh - lb.new_h) - 2 * lb.top) <= 1
    x, y = fx * sw, fy * sh
    box = np.array([[x * 0.5, y * 0.5, x, y]], np.float32)
    back = lbx.to_source(lbx.to_input(box, lb), lb)
    np.testing.assert_allclose(back, box, atol=1e-2)
    # the source image corners land on the content corners
    np.testing.assert_allclose(lbx.to_input(np.array([[0, 0, sw, sh]]), lb)[0],
                               [lb.left, lb.top, lb.left + lb.new_w, lb.top + lb.new_h], atol=1e-3)


@settings(max_examples=30, deadline=None)
@given(sh=st.integers(2, 400), sw=st.integers(2, 400), center=st.booleans())
def test_padding_is_114_and_content_is_where_the_mapping_says(sh, sw, center):
    img = np.full((sh, sw, 3), 7, np.uint8)
    out, lb = lbx.letterbox(img, (128, 160), center=center)
    assert out.shape == (128, 160, 3)
    content = np.zeros(out.shape[:2], bool)
    content[lb.top:lb.top + lb.new_h, lb.left:lb.left + lb.new_w] = True
    assert (out[content] == 7).all()
    assert (out[~content] == lbx.PAD_VALUE).all()


def test_ultralytics_example_bus():
    # 810x1080 -> 640: r = 640/1080, new 480x640, pad 80 px left and right
    lb = lbx.plan((1080, 810), (640, 640))
    assert (lb.new_w, lb.new_h, lb.left, lb.top) == (480, 640, 80, 0)
    # a box in the model input maps back with the exact per-axis scale
    np.testing.assert_allclose(lbx.to_source([[80, 0, 560, 640]], lb), [[0, 0, 810, 1080]], atol=1e-3)
