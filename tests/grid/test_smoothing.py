"""Temporal smoothing: seed 000 Table I row by row, brute-force majority, Fig. 4-style accuracy gain."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clearway.errors import InputError
from clearway.grid import TemporalSmoother

# seed 000 Table I: frame -> (raw, buffer contents, smoothed output, T)
TABLE_I = [
    (1, [1], 1, 1),
    (1, [1, 1], 1, 2),
    (0, [1, 1, 0], 1, 2),
    (1, [1, 1, 0, 1], 1, 3),
    (0, [1, 1, 0, 1, 0], 1, 3),
    (1, [1, 0, 1, 0, 1], 1, 3),
    (1, [0, 1, 0, 1, 1], 1, 3),
    (1, [1, 0, 1, 1, 1], 1, 3),
    (1, [0, 1, 1, 1, 1], 1, 3),
    (1, [1, 1, 1, 1, 1], 1, 3),
    (1, [1, 1, 1, 1, 1], 1, 3),
    (0, [1, 1, 1, 1, 0], 1, 3),
    (0, [1, 1, 1, 0, 0], 1, 3),
    (0, [1, 1, 0, 0, 0], 0, 3),  # only 2/5
    (0, [1, 0, 0, 0, 0], 0, 3),  # only 1/5
]


@pytest.mark.parametrize("method", ["shift", "counts"])
def test_table_i_row_by_row(method):
    sm = TemporalSmoother(6, 8, n=5, method=method)
    for frame, (raw, buffer, out, t) in enumerate(TABLE_I, start=1):
        grid = np.zeros((6, 8), bool)
        grid[2, 3] = raw  # one cell follows the table; the others stay empty
        smoothed = sm.update(grid)
        assert [int(g[2, 3]) for g in sm.buffer()] == buffer, f"frame {frame} buffer"
        assert sm.threshold == t, f"frame {frame} threshold"
        assert int(smoothed[2, 3]) == out, f"frame {frame} output"
        assert int(sm.counts[2, 3]) == sum(buffer)
        assert smoothed.sum() == out


def brute_force(grids, n):
    out = []
    for i in range(len(grids)):
        window = grids[max(0, i - n + 1): i + 1]
        out.append(np.sum(window, axis=0) >= len(window) // 2 + 1)
    return out


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 12), st.integers(1, 5), st.integers(1, 7), st.integers(1, 30),
       st.sampled_from(["auto", "counts"]), st.integers(0, 2**32 - 1))
def test_equals_brute_force_majority(n, rows, cols, frames, method, seed):
    rng = np.random.default_rng(seed)
    grids = list(rng.random((frames, rows, cols)) < rng.random())
    sm = TemporalSmoother(rows, cols, n, method=method)
    for got, want in zip([sm.update(g) for g in grids], brute_force(grids, n)):
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("method", ["auto", "counts"])
def test_strided_and_non_bool_grids_are_read_as_their_values(method):
    """Grids that are views (transposed, sliced) or 0/1 integers smooth like their bool copies."""
    rng = np.random.default_rng(7)
    frames = rng.random((9, 12, 16)) < 0.5
    views = [frames[0, ::2, ::2], frames[1].T[:6, :8], frames[2, 1::2, 1::2], frames[3, :6, :8].astype(np.uint8),
             frames[4, ::-2, ::-2], frames[5, :6, 8:], frames[6].T[::2, ::2].T, frames[7, 6:, :8]]
    sm, ref = TemporalSmoother(6, 8, 5, method=method), TemporalSmoother(6, 8, 5, method=method)
    for v in views:
        np.testing.assert_array_equal(sm.update(v), ref.update(np.array(v, bool, order="C")))


def test_reset_empties_buffer():
    sm = TemporalSmoother(1, 1, 5)
    for _ in range(5):
        sm.update(np.ones((1, 1), bool))
    sm.reset()
    assert sm.length == 0 and sm.buffer() == []
    assert not sm.update(np.zeros((1, 1), bool))[0, 0]  # T = 1 on a fresh buffer: 0/1 -> 0
    assert sm.threshold == 1


def test_bad_smoother_inputs():
    with pytest.raises(InputError, match="window"):
        TemporalSmoother(6, 8, 0)
    with pytest.raises(InputError, match="method"):
        TemporalSmoother(6, 8, 9, method="shift")
    with pytest.raises(InputError, match="shape"):
        TemporalSmoother(6, 8, 5).update(np.zeros((8, 6), bool))


def noisy_sequence(seed, frames=142, p_miss=0.25, p_false=0.15):
    """A true obstacle track (visible in two spans) with random misses and false hits."""
    rng = np.random.default_rng(seed)
    truth = np.zeros(frames, bool)
    truth[10:70] = True
    truth[100:135] = True
    noise = rng.random(frames)
    raw = np.where(truth, noise >= p_miss, noise < p_false)
    raw[22:38] &= rng.random(16) > 0.4  # camera shake: extra misses (seed 000: frames 22-37)
    return truth, raw


def test_noisy_visibility_sequence_accuracy_gain():
    """Fig. 4-style evidence over 142 frames, 50 random sequences."""
    accs = []
    for seed in range(50):
        truth, raw = noisy_sequence(seed)
        sm = TemporalSmoother(1, 1, 5)
        smoothed = np.array([sm.update(np.array([[r]]))[0, 0] for r in raw])
        accs.append(((raw == truth).mean(), (smoothed == truth).mean()))
    accs = np.array(accs)
    raw_acc, smooth_acc = accs.mean(axis=0)
    print(f"\nnoisy visibility (142 frames x 50 sequences, 25% misses, 15% false hits): raw accuracy "
          f"{raw_acc:.2%}, smoothed {smooth_acc:.2%}, gain {100 * (smooth_acc - raw_acc):.2f} points "
          f"(seed 000 Fig. 4: 74.65% -> 88.03%)")
    assert smooth_acc - raw_acc > 0.05
    assert (accs[:, 1] > accs[:, 0]).mean() >= 0.9
