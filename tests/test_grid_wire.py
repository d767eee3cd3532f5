"""Wire format: bit order, golden bytes, round trips, corruption, and the C header decoding it."""

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clearway.errors import InputError
from clearway.grid.wire import (
    crc16,
    decode_message,
    encode_message,
    message_size,
    pack_grid,
    packed_size,
    unpack_grid,
)
from clearway.types import Action, ObstacleGrid

HEADER = Path(__file__).resolve().parents[1] / "docs" / "clearway_grid.h"


def golden_grid():
    g = np.zeros((6, 8), bool)
    g[0, 0] = g[0, 7] = True  # byte 0 = 0b1000_0001
    g[2, 3] = True  # byte 2 = 0x08
    g[4, :] = True  # byte 4 = 0xff
    g[5, 0] = True  # byte 5 = 0x01
    return g


def test_crc_check_value():
    assert crc16(b"123456789") == 0x29B1  # CRC-16/CCITT-FALSE catalogue check value


def test_bit_order_and_golden_bytes():
    g = golden_grid()
    assert pack_grid(g) == bytes([0x81, 0x00, 0x08, 0x00, 0xFF, 0x01])
    msg = encode_message(ObstacleGrid(g), 0x12345678, Action.TURN_LEFT)
    # magic CW, v1, 6x8, TURN_LEFT = 5, counter LE, 6 grid bytes, CRC 0xae06 LE (cross-checked by the C decoder)
    assert msg == bytes.fromhex("435701060805" "78563412" "81000800ff01" "06ae")
    assert len(msg) == message_size(6, 8) == 18 and packed_size(6, 8) == 6


def test_decision_codes():
    assert [encode_message(ObstacleGrid(np.zeros((1, 1))), 0, a)[5] for a in [None, *Action]] == list(range(8))
    assert decode_message(encode_message(ObstacleGrid(np.zeros((1, 1))), 0, Action.STOP)).decision is Action.STOP


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 64), st.integers(1, 64), st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1),
       st.sampled_from([None, *Action]))
def test_round_trips(rows, cols, seed, counter, action):
    g = np.random.default_rng(seed).random((rows, cols)) < 0.5
    data = pack_grid(g)
    assert len(data) == -(-rows * cols // 8)
    np.testing.assert_array_equal(unpack_grid(data, rows, cols), g)
    assert int.from_bytes(data, "little") == sum(1 << i for i, v in enumerate(g.ravel()) if v)
    m = decode_message(encode_message(ObstacleGrid(g), counter, action))
    assert (m.version, m.rows, m.cols, m.frame_counter, m.decision) == (1, rows, cols, counter, action)
    np.testing.assert_array_equal(m.occupancy, g)


def test_counter_wraps():
    assert decode_message(encode_message(ObstacleGrid(np.ones((2, 2))), 2**32 + 5)).frame_counter == 5


def test_corrupt_messages():
    msg = bytearray(encode_message(ObstacleGrid(golden_grid()), 7, Action.FORWARD))
    for i in range(len(msg)):  # any single flipped bit is caught
        bad = bytearray(msg)
        bad[i] ^= 0x10
        with pytest.raises(InputError):
            decode_message(bytes(bad))
    with pytest.raises(InputError, match="checksum"):
        decode_message(bytes(msg[:-1]) + bytes([msg[-1] ^ 1]))
    with pytest.raises(InputError, match="bytes"):
        decode_message(bytes(msg) + b"\x00")
    with pytest.raises(InputError, match="too short"):
        decode_message(b"CW\x01")
    with pytest.raises(InputError, match="magic"):
        decode_message(b"XX" + bytes(msg[2:]))


def test_bad_pack_inputs():
    with pytest.raises(InputError, match="grid (rows|cols)"):
        pack_grid(np.zeros((0, 8), bool))
    with pytest.raises(InputError, match="grid (rows|cols)"):
        pack_grid(np.zeros((65, 8), bool))
    with pytest.raises(InputError, match="2-D"):
        pack_grid(np.zeros(8, bool))
    with pytest.raises(InputError, match="needs 6 bytes"):
        unpack_grid(b"\x00" * 5, 6, 8)
    with pytest.raises(InputError, match="padding"):
        unpack_grid(b"\x80", 1, 7)
    with pytest.raises(InputError, match="frame_counter"):
        encode_message(ObstacleGrid(np.zeros((6, 8))), -1)


C_PROGRAM = r"""
#include <stdio.h>
#include "clearway_grid.h"
int main(int argc, char **argv) {
    static uint8_t buf[1024];
    if (argc != 2) return 2;
    FILE *f = fopen(argv[1], "rb");
    size_t len = fread(buf, 1, sizeof buf, f);
    fclose(f);
    cw_message_t m;
    int rc = cw_decode(buf, len, &m);
    if (rc != CW_OK) { printf("error %d\n", rc); return 1; }
    printf("%u %u %u %lu %u\n", m.version, m.rows, m.cols, (unsigned long)m.frame_counter, m.decision);
    for (unsigned r = 0; r < m.rows; ++r) {
        for (unsigned c = 0; c < m.cols; ++c) putchar('0' + cw_cell(&m, r, c));
        putchar('\n');
    }
    printf("near %u crc %04x\n", cw_count_near(&m, m.rows / 2, 0, m.cols), cw_crc16((const uint8_t *)"123456789", 9));
    return 0;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")
def test_c_header_decodes_python_messages(tmp_path):
    src = tmp_path / "decode.c"
    src.write_text(C_PROGRAM)
    exe = tmp_path / "decode"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I", str(HEADER.parent),
                    str(src), "-o", str(exe)], check=True, capture_output=True, text=True)
    rng = np.random.default_rng(4)
    for rows, cols, counter, action in [(6, 8, 0x12345678, Action.TURN_LEFT), (3, 4, 1, None),
                                        (9, 12, 2**32 - 1, Action.STOP), (64, 64, 42, Action.FORWARD),
                                        (5, 7, 3, Action.CAUTION)]:
        g = golden_grid() if (rows, cols) == (6, 8) else rng.random((rows, cols)) < 0.4
        msg = tmp_path / "msg.bin"
        msg.write_bytes(encode_message(ObstacleGrid(g), counter, action))
        out = subprocess.run([str(exe), str(msg)], capture_output=True, text=True, check=True).stdout.split("\n")
        code = 0 if action is None else list(Action).index(action) + 1
        assert out[0] == f"1 {rows} {cols} {counter} {code}"
        assert out[1:1 + rows] == ["".join("1" if v else "0" for v in row) for row in g]
        assert out[1 + rows] == f"near {int(g[rows // 2:].sum())} crc 29b1"
    bad = bytearray(encode_message(ObstacleGrid(golden_grid()), 1))
    bad[11] ^= 4
    msg.write_bytes(bytes(bad))
    res = subprocess.run([str(exe), str(msg)], capture_output=True, text=True)
    assert res.returncode == 1 and res.stdout.strip() == "error -6"
