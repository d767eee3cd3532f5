"""Wire format: bit order, golden bytes, round trips, corruption, and the C header decoding it."""

import hashlib
import hmac
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clearway.errors import InputError
from clearway.grid.wire import (
    FLAG_FAIL_SAFE,
    FLAG_FINAL,
    FLAG_MAC,
    LinkEncoder,
    LinkReceiver,
    counter_newer,
    crc16,
    decode_message,
    encode_message,
    message_size,
    pack_grid,
    packed_size,
    parse_key,
    unpack_grid,
)
from clearway.types import Action, ObstacleGrid

from support.paths import REPO

HEADER = REPO / "docs" / "clearway_grid.h"


def golden_grid():
    g = np.zeros((6, 8), bool)
    g[0, 0] = g[0, 7] = True  # byte 0 = 0b1000_0001
    g[2, 3] = True  # byte 2 = 0x08
    g[4, :] = True  # byte 4 = 0xff
    g[5, 0] = True  # byte 5 = 0x01
    return g


def test_crc_check_value():
    assert crc16(b"123456789") == 0x29B1  # CRC-16/CCITT-FALSE catalogue check value


GOLDEN = Path(__file__).resolve().parent / "golden"
KEY = bytes(range(32))


def test_bit_order_and_golden_bytes():
    g = golden_grid()
    assert pack_grid(g) == bytes([0x81, 0x00, 0x08, 0x00, 0xFF, 0x01])
    msg = encode_message(ObstacleGrid(g), 0x12345678, Action.TURN_LEFT, stream_id=0xA1B2C3D4, counter=0x01020304)
    # magic CW, v2, flags 0, 6x8, TURN_LEFT = 5, reserved 0, stream id LE, counter LE, frame LE, 6 grid bytes,
    # CRC 0x00fe LE (cross-checked by the C decoder)
    assert msg == bytes.fromhex("4357" "02" "00" "0608" "05" "00" "d4c3b2a1" "04030201" "78563412"
                                "81000800ff01" "fe00")
    assert msg == (GOLDEN / "wire_v2_6x8_turn_left.bin").read_bytes()
    assert len(msg) == message_size(6, 8) == 28 and packed_size(6, 8) == 6


def test_golden_mac_message():
    data = (GOLDEN / "wire_v2_6x8_stop_mac.bin").read_bytes()
    assert len(data) == message_size(6, 8, mac=True) == 44
    assert data == encode_message(ObstacleGrid(golden_grid()), 7, Action.STOP, stream_id=0xA1B2C3D4, counter=9,
                                  flags=FLAG_FAIL_SAFE | FLAG_FINAL, key=KEY)
    # the tag is the first 16 bytes of HMAC-SHA256 over header + grid, computed independently here
    assert data[26:42] == hmac.new(KEY, data[:26], hashlib.sha256).digest()[:16]
    m = decode_message(data, key=KEY)
    assert (m.decision, m.frame, m.counter, m.stream_id) == (Action.STOP, 7, 9, 0xA1B2C3D4)
    assert m.authenticated and m.fail_safe and m.final
    assert decode_message(data).authenticated  # a key-less receiver still parses it


def test_foreign_sender_is_rejected_with_a_key():
    """With a key, a FORWARD from a sender without it is rejected (a CRC alone accepts any sender)."""
    plain = encode_message(ObstacleGrid(np.zeros((6, 8), bool)), 1, Action.FORWARD)
    with pytest.raises(InputError, match="no MAC"):
        decode_message(plain, key=KEY)
    forged = encode_message(ObstacleGrid(np.zeros((6, 8), bool)), 1, Action.FORWARD, key=bytes(32))
    with pytest.raises(InputError, match="MAC does not verify"):
        decode_message(forged, key=KEY)
    with pytest.raises(InputError, match="at least 16 bytes"):
        parse_key("00ff")
    with pytest.raises(InputError, match="hexadecimal"):
        parse_key("not hex at all, not hex at all!!")


def test_out_of_range_cells_read_occupied():
    """A 3x4 STOP message read by 6x8 firmware: the cells outside 3x4 read occupied, not empty."""
    m = decode_message((GOLDEN / "wire_v2_3x4_stop.bin").read_bytes())
    assert (m.rows, m.cols, m.decision) == (3, 4, Action.STOP) and not m.occupancy.any()
    assert not m.cell(2, 3) and m.cell(3, 0) and m.cell(0, 4) and m.cell(5, 7) and m.cell(-1, 0)
    seen = m.occupancy_as(6, 8)
    assert not seen[:3, :4].any() and seen[3:].all() and seen[:, 4:].all()


def test_decision_codes():
    assert [encode_message(ObstacleGrid(np.zeros((1, 1))), 0, a)[6] for a in [None, *Action]] == list(range(8))
    assert decode_message(encode_message(ObstacleGrid(np.zeros((1, 1))), 0, Action.STOP)).decision is Action.STOP


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 64), st.integers(1, 64), st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1),
       st.integers(1, 2**32 - 1), st.sampled_from([None, *Action]), st.sampled_from([0, 1, 2, 3, 4, 5, 6, 7]),
       st.booleans())
def test_round_trips(rows, cols, seed, counter, stream, action, flags, with_key):
    g = np.random.default_rng(seed).random((rows, cols)) < 0.5
    data = pack_grid(g)
    assert len(data) == -(-rows * cols // 8)
    np.testing.assert_array_equal(unpack_grid(data, rows, cols), g)
    assert int.from_bytes(data, "little") == sum(1 << i for i, v in enumerate(g.ravel()) if v)
    flags &= FLAG_FAIL_SAFE | FLAG_FINAL
    key = KEY if with_key else None
    msg = encode_message(ObstacleGrid(g), seed, action, stream_id=stream, counter=counter, flags=flags, key=key)
    assert len(msg) == message_size(rows, cols, with_key)
    m = decode_message(msg, key=key)
    assert (m.version, m.rows, m.cols, m.frame, m.counter, m.stream_id, m.decision) == (
        2, rows, cols, seed, counter, stream, action)
    assert m.flags == flags | (FLAG_MAC if with_key else 0)
    np.testing.assert_array_equal(m.occupancy, g)


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=0, max_size=600))
def test_fuzz_random_bytes_never_crash_the_decoder(data):
    try:
        m = decode_message(data)
    except InputError:
        return
    assert m.rows * m.cols >= 1  # only a structurally valid message gets through


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 43), st.integers(0, 7), st.booleans())
def test_fuzz_any_bit_flip_of_a_mac_message_is_rejected(pos, bit, with_key):
    data = bytearray((GOLDEN / "wire_v2_6x8_stop_mac.bin").read_bytes())
    data[pos] ^= 1 << bit
    with pytest.raises(InputError):
        decode_message(bytes(data), key=KEY if with_key else None)


def test_counter_wraps():
    assert decode_message(encode_message(ObstacleGrid(np.ones((2, 2))), 2**32 + 5)).frame == 5
    assert counter_newer(0, 2**32 - 1) and counter_newer(5, 4) and not counter_newer(4, 4)
    assert not counter_newer(3, 4) and not counter_newer(2**31 + 4, 4)


def test_link_encoder_counts_every_message():
    enc = LinkEncoder(key=KEY)
    g = ObstacleGrid(golden_grid())
    msgs = [decode_message(enc.encode(g, 7, Action.STOP), key=KEY) for _ in range(5)]
    assert len({m.stream_id for m in msgs}) == 1 and msgs[0].stream_id == enc.stream_id != 0
    assert [m.counter - msgs[0].counter for m in msgs] == [0, 1, 2, 3, 4]  # repeats of frame 7, new counters
    assert LinkEncoder().stream_id != LinkEncoder().stream_id or LinkEncoder().stream_id != enc.stream_id


def test_link_receiver_rules():
    a, b = LinkEncoder(key=KEY, stream_id=11), LinkEncoder(key=KEY, stream_id=22)
    g = ObstacleGrid(np.zeros((6, 8), bool))
    rx = LinkReceiver(key=KEY, timeout_s=0.5)
    assert rx.safe(0.0)
    m1 = a.encode(g, 1, Action.FORWARD)
    assert rx.accept(m1, 0.0) is not None and not rx.safe(0.1)
    assert rx.accept(m1, 0.1) is None  # a repeat / replay of the same counter
    assert rx.accept(b.encode(g, 1, Action.FORWARD), 0.1) is None  # a second sender while ours is alive
    assert rx.accept(encode_message(g, 2, Action.FORWARD, stream_id=11, counter=10**6), 0.2) is None  # no MAC
    assert rx.accept(a.encode(g, 2, Action.FORWARD), 0.2) is not None
    assert rx.safe(0.8)  # silent for more than 0.5 s: stop
    assert rx.accept(b.encode(g, 5, Action.STOP, flags=FLAG_FINAL), 0.8) is not None  # took over after silence
    assert rx.safe(0.8)  # the stream ended
    assert rx.accept(a.encode(g, 3, Action.FORWARD), 0.9) is None  # a stream left behind is never taken back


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
        decode_message(b"CW\x02")
    with pytest.raises(InputError, match="magic"):
        decode_message(b"XX" + bytes(msg[2:]))
    v1 = bytes.fromhex("435701060805" "78563412" "81000800ff01" "06ae")  # the old version-1 golden message
    with pytest.raises(InputError, match="version 1"):
        decode_message(v1 + bytes(10))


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
    with pytest.raises(InputError, match="stream_id"):
        encode_message(ObstacleGrid(np.zeros((6, 8))), 1, stream_id=0)


C_PROGRAM = r"""
#include <stdio.h>
#include <string.h>
#include "clearway_grid.h"
/* decode FILE [KEYHEX] [ROWS COLS]: fields, the cells as a ROWS x COLS receiver reads them, near count */
int main(int argc, char **argv) {
    static uint8_t buf[1024], key[128];
    size_t key_len = 0;
    if (argc < 2) return 2;
    FILE *f = fopen(argv[1], "rb");
    size_t len = fread(buf, 1, sizeof buf, f);
    fclose(f);
    if (argc > 2 && strcmp(argv[2], "-") != 0)
        for (const char *p = argv[2]; p[0] && p[1] && key_len < sizeof key; p += 2) {
            unsigned v;
            sscanf(p, "%2x", &v);
            key[key_len++] = (uint8_t)v;
        }
    cw_message_t m;
    int rc = key_len ? cw_decode_auth(buf, len, key, key_len, &m) : cw_decode(buf, len, &m);
    if (rc != CW_OK) { printf("error %d\n", rc); return 1; }
    unsigned rows = argc > 4 ? (unsigned)atoi(argv[3]) : m.rows, cols = argc > 4 ? (unsigned)atoi(argv[4]) : m.cols;
    printf("%u %u %u %u %lu %lu %lu %u\n", m.version, m.flags, m.rows, m.cols, (unsigned long)m.stream_id,
           (unsigned long)m.counter, (unsigned long)m.frame, m.decision);
    for (unsigned r = 0; r < rows; ++r) {
        for (unsigned c = 0; c < cols; ++c) putchar('0' + cw_cell(&m, r, c));
        putchar('\n');
    }
    printf("near %u crc %04x\n", cw_count_near(&m, m.rows / 2, 0, m.cols), cw_crc16((const uint8_t *)"123456789", 9));
    return 0;
}
"""

C_SHA = r"""
#include <stdio.h>
#include <string.h>
#include "clearway_grid.h"
int main(void) {
    uint8_t out[32];
    const char *msg = "The quick brown fox jumps over the lazy dog";
    cw_hmac_sha256((const uint8_t *)"key", 3, (const uint8_t *)msg, strlen(msg), out);
    for (int i = 0; i < 32; ++i) printf("%02x", out[i]);
    printf("\n");
    static uint8_t big[200], longkey[100];
    for (int i = 0; i < 200; ++i) big[i] = (uint8_t)i;
    for (int i = 0; i < 100; ++i) longkey[i] = (uint8_t)(255 - i);
    cw_hmac_sha256(longkey, sizeof longkey, big, sizeof big, out);
    for (int i = 0; i < 32; ++i) printf("%02x", out[i]);
    printf("\n");
    cw_sha256_t s;
    cw_sha256_init(&s);
    cw_sha256_final(&s, out);
    for (int i = 0; i < 32; ++i) printf("%02x", out[i]);
    printf("\n");
    return 0;
}
"""

C_LINK = r"""
#include <stdio.h>
#include "clearway_grid.h"
/* link FILE TIME_MS ...: feeds each file at its time through cw_decode + cw_link_accept */
int main(int argc, char **argv) {
    static uint8_t buf[1024];
    cw_link_t link = {0};
    for (int i = 1; i + 1 < argc; i += 2) {
        FILE *f = fopen(argv[i], "rb");
        size_t len = fread(buf, 1, sizeof buf, f);
        fclose(f);
        uint32_t now = (uint32_t)atol(argv[i + 1]);
        cw_message_t m;
        int ok = cw_decode(buf, len, &m) == CW_OK && cw_link_accept(&link, &m, now);
        printf("%d%d", ok, cw_link_stale(&link, now, 500));
    }
    printf("\n");
    return 0;
}
"""


def _compile(tmp_path, name, source):
    src = tmp_path / f"{name}.c"
    src.write_text("#include <stdlib.h>\n" + source)
    exe = tmp_path / name
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I", str(HEADER.parent),
                    str(src), "-o", str(exe)], check=True, capture_output=True, text=True)
    return exe


needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")


@needs_gcc
def test_c_header_decodes_python_messages(tmp_path):
    exe = _compile(tmp_path, "decode", C_PROGRAM)
    rng = np.random.default_rng(4)
    msg = tmp_path / "msg.bin"
    for rows, cols, counter, action, flags, key in [
            (6, 8, 0x12345678, Action.TURN_LEFT, 0, None), (3, 4, 1, None, FLAG_FAIL_SAFE, KEY),
            (9, 12, 2**32 - 1, Action.STOP, FLAG_FINAL, None), (64, 64, 42, Action.FORWARD, 0, KEY),
            (5, 7, 3, Action.CAUTION, FLAG_FAIL_SAFE | FLAG_FINAL, bytes(range(100)))]:
        g = golden_grid() if (rows, cols) == (6, 8) else rng.random((rows, cols)) < 0.4
        msg.write_bytes(encode_message(ObstacleGrid(g), counter, action, stream_id=0xDEADBEEF, counter=counter ^ 1,
                                       flags=flags, key=key))
        out = subprocess.run([str(exe), str(msg), key.hex() if key else "-"], capture_output=True, text=True,
                             check=True).stdout.split("\n")
        code = 0 if action is None else list(Action).index(action) + 1
        want_flags = flags | (FLAG_MAC if key else 0)
        assert out[0] == f"2 {want_flags} {rows} {cols} {0xDEADBEEF} {counter ^ 1} {counter} {code}"
        assert out[1:1 + rows] == ["".join("1" if v else "0" for v in row) for row in g]
        assert out[1 + rows] == f"near {int(g[rows // 2:].sum())} crc 29b1"
    bad = bytearray(encode_message(ObstacleGrid(golden_grid()), 1))
    bad[21] ^= 4
    msg.write_bytes(bytes(bad))
    res = subprocess.run([str(exe), str(msg)], capture_output=True, text=True)
    assert res.returncode == 1 and res.stdout.strip() == "error -6"


@needs_gcc
def test_c_header_mac_and_out_of_range(tmp_path):
    """The C header: a message with the wrong key or without a MAC is rejected; out-of-range cells read occupied."""
    exe = _compile(tmp_path, "decode", C_PROGRAM)
    golden = str(GOLDEN / "wire_v2_6x8_stop_mac.bin")
    ok = subprocess.run([str(exe), golden, KEY.hex()], capture_output=True, text=True)
    assert ok.returncode == 0 and ok.stdout.startswith(f"2 7 6 8 {0xA1B2C3D4} 9 7 7")
    wrong = subprocess.run([str(exe), golden, bytes(32).hex()], capture_output=True, text=True)
    assert wrong.stdout.strip() == "error -11"
    plain = subprocess.run([str(exe), str(GOLDEN / "wire_v2_6x8_turn_left.bin"), KEY.hex()], capture_output=True,
                           text=True)
    assert plain.stdout.strip() == "error -10"
    short = subprocess.run([str(exe), golden, "00112233"], capture_output=True, text=True)
    assert short.stdout.strip() == "error -12"
    # a 3x4 STOP with no cells set, read by 6x8 firmware: everything beyond 3x4 is occupied
    small = subprocess.run([str(exe), str(GOLDEN / "wire_v2_3x4_stop.bin"), "-", "6", "8"], capture_output=True,
                           text=True, check=True).stdout.split("\n")
    assert small[1:7] == ["00001111"] * 3 + ["11111111"] * 3
    m = decode_message((GOLDEN / "wire_v2_3x4_stop.bin").read_bytes())
    assert small[1:7] == ["".join("1" if v else "0" for v in row) for row in m.occupancy_as(6, 8)]


@needs_gcc
def test_c_hmac_sha256_matches_python(tmp_path):
    out = subprocess.run([str(_compile(tmp_path, "sha", C_SHA))], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out[0] == hmac.new(b"key", b"The quick brown fox jumps over the lazy dog", hashlib.sha256).hexdigest()
    assert out[0] == "f7bc83f430538424b13298e6aa6fb143ef4d59a14946175997479dbc2d1a3cd8"  # RFC 4231-style vector
    assert out[1] == hmac.new(bytes(255 - i for i in range(100)), bytes(range(200)), hashlib.sha256).hexdigest()
    assert out[2] == hashlib.sha256(b"").hexdigest()


@needs_gcc
def test_c_link_rules_match_python(tmp_path):
    exe = _compile(tmp_path, "link", C_LINK)
    a, b = LinkEncoder(stream_id=11), LinkEncoder(stream_id=22)
    g = ObstacleGrid(np.zeros((6, 8), bool))
    m1 = a.encode(g, 1, Action.FORWARD)
    seq = [(m1, 0), (m1, 100), (b.encode(g, 1, Action.FORWARD), 100), (a.encode(g, 2, Action.FORWARD), 200),
           (b.encode(g, 5, Action.STOP, flags=FLAG_FINAL), 800), (a.encode(g, 3, Action.FORWARD), 900)]
    args, expect = [], ""
    rx = LinkReceiver(timeout_s=0.5)
    for i, (data, t) in enumerate(seq):
        (tmp_path / f"m{i}.bin").write_bytes(data)
        args += [str(tmp_path / f"m{i}.bin"), str(t)]
        expect += f"{int(rx.accept(data, t / 1000) is not None)}{int(rx.safe(t / 1000))}"
    assert expect == "100000101101"
    assert subprocess.run([str(exe), *args], capture_output=True, text=True, check=True).stdout.strip() == expect


@needs_gcc
@settings(max_examples=60, deadline=None)
@given(st.binary(min_size=22, max_size=120))
def test_fuzz_c_and_python_agree_on_random_bytes(tmp_path_factory, data):
    tmp = tmp_path_factory.getbasetemp() / "cfuzz"
    tmp.mkdir(exist_ok=True)
    exe = tmp / "decode"
    if not exe.exists():
        _compile(tmp, "decode", C_PROGRAM)
    # make the random bytes plausible often enough: a valid header prefix and a correct CRC
    data = bytearray(b"CW\x02" + data[3:])
    data[-2:] = crc16(bytes(data[:-2])).to_bytes(2, "little")
    (tmp / "fuzz.bin").write_bytes(bytes(data))
    res = subprocess.run([str(exe), str(tmp / "fuzz.bin")], capture_output=True, text=True)
    try:
        m = decode_message(bytes(data))
    except InputError:
        assert res.returncode == 1 and res.stdout.startswith("error")
        return
    assert res.returncode == 0 and res.stdout.split("\n")[0].split()[2:4] == [str(m.rows), str(m.cols)]
