/*
 * clearway_grid.h - decode and authenticate clearway's obstacle-grid message (wire version 2).
 *
 * Single header, C99, no allocation, no libc beyond <stdint.h>/<stddef.h>: suitable for
 * microcontrollers (Arduino, nRF52, STM32, ESP32). Produced by clearway.grid.wire (LinkEncoder).
 * Includes SHA-256 / HMAC-SHA256 (FIPS 180-4, RFC 2104) for the optional shared-key MAC.
 *
 * Message layout (multi-byte fields little-endian):
 *   offset  size  field
 *   0       2     magic 'C' 'W' (0x43 0x57)
 *   2       1     version (2)
 *   3       1     flags: bit 0 MAC present, bit 1 FAIL_SAFE, bit 2 FINAL (sender closing); others 0
 *   4       1     rows (1..64)
 *   5       1     cols (1..64)
 *   6       1     decision: 0 none, 1 forward, 2 caution, 3 slight_left, 4 slight_right,
 *                 5 turn_left, 6 turn_right, 7 stop
 *   7       1     reserved (0)
 *   8       4     stream id (uint32, random per sender run, never 0)
 *   12      4     message counter (uint32, +1 on every message of the stream, repeats included)
 *   16      4     frame index (uint32, wraps)
 *   20      n     grid bits, n = ceil(rows*cols/8)
 *   20+n    16    MAC (only with flag bit 0): first 16 bytes of HMAC-SHA256(key, bytes 0..19+n)
 *   end-2   2     CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of every byte before it
 *
 * Bit order: cell (r, c), row 0 at the top of the image, column 0 at the left, is bit
 * i = r*cols + c; it is bit (i % 8) (LSB first) of grid byte i / 8. Unused bits are 0.
 * A cell outside the message's grid reads as OCCUPIED (cw_cell returns 1): never free space.
 *
 * Fail-safe use (brake unless a fresh, valid, accepted message says otherwise):
 *   static cw_link_t link;                      // zero-initialised
 *   cw_message_t m;
 *   if (cw_decode_auth(buf, len, KEY, sizeof KEY, &m) == CW_OK && cw_link_accept(&link, &m, now_ms)) { use(&m); }
 *   if (cw_link_stale(&link, now_ms, 500)) brake();   // nothing accepted for 500 ms, or the stream ended
 * Without a key use cw_decode (any sender with a valid CRC is accepted: only on a closed link).
 */
#ifndef CLEARWAY_GRID_H
#define CLEARWAY_GRID_H

#include <stddef.h>
#include <stdint.h>

#define CW_MAGIC0 0x43u
#define CW_MAGIC1 0x57u
#define CW_VERSION 2u
#define CW_HEADER_SIZE 20u
#define CW_CRC_SIZE 2u
#define CW_MAC_SIZE 16u
#define CW_MIN_KEY 16u
#define CW_MAX_DIM 64u
#define CW_FLAG_MAC 0x01u
#define CW_FLAG_FAIL_SAFE 0x02u
#define CW_FLAG_FINAL 0x04u
#define CW_GRID_BYTES(rows, cols) ((((unsigned)(rows) * (unsigned)(cols)) + 7u) / 8u)
#define CW_MESSAGE_SIZE(rows, cols, mac) \
    (CW_HEADER_SIZE + CW_GRID_BYTES(rows, cols) + ((mac) ? CW_MAC_SIZE : 0u) + CW_CRC_SIZE)

enum cw_decision {
    CW_DECISION_NONE = 0,
    CW_FORWARD = 1,
    CW_CAUTION = 2,
    CW_SLIGHT_LEFT = 3,
    CW_SLIGHT_RIGHT = 4,
    CW_TURN_LEFT = 5,
    CW_TURN_RIGHT = 6,
    CW_STOP = 7
};

enum cw_status {
    CW_OK = 0,
    CW_ERR_SHORT = -1,    /* fewer bytes than a header + checksum */
    CW_ERR_MAGIC = -2,    /* not a clearway grid message */
    CW_ERR_VERSION = -3,  /* unsupported version */
    CW_ERR_SIZE = -4,     /* rows or cols outside 1..64 */
    CW_ERR_LENGTH = -5,   /* length does not match rows x cols (and the MAC flag) */
    CW_ERR_CRC = -6,      /* checksum mismatch (corrupt message) */
    CW_ERR_DECISION = -7, /* unknown decision code */
    CW_ERR_PADDING = -8,  /* unused grid bits set */
    CW_ERR_FLAGS = -9,    /* unknown flags, reserved byte set or stream id 0 */
    CW_ERR_NO_MAC = -10,  /* a key is required but the message has no MAC */
    CW_ERR_MAC = -11,     /* the MAC does not verify: foreign sender or wrong key */
    CW_ERR_KEY = -12      /* the key given to cw_decode_auth is shorter than 16 bytes */
};

typedef struct {
    uint8_t version;
    uint8_t flags;          /* CW_FLAG_* */
    uint8_t rows;
    uint8_t cols;
    uint8_t decision;       /* enum cw_decision */
    uint32_t stream_id;
    uint32_t counter;
    uint32_t frame;
    const uint8_t *bits;    /* points into the decoded buffer (no copy) */
    uint16_t grid_bytes;
} cw_message_t;

/* CRC-16/CCITT-FALSE; cw_crc16("123456789", 9) == 0x29B1. */
static inline uint16_t cw_crc16(const uint8_t *data, size_t len) {
    uint16_t crc = 0xFFFFu;
    for (size_t i = 0; i < len; ++i) {
        crc ^= (uint16_t)((uint16_t)data[i] << 8);
        for (int b = 0; b < 8; ++b) {
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

static inline uint32_t cw__le32(const uint8_t *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

/* ------------------------------------------------------------------ SHA-256 / HMAC-SHA256 */

typedef struct {
    uint32_t h[8];
    uint64_t bytes;
    uint8_t block[64];
    unsigned fill;
} cw_sha256_t;

static inline uint32_t cw__ror(uint32_t x, unsigned n) { return (x >> n) | (x << (32u - n)); }

static inline void cw__sha256_block(cw_sha256_t *s, const uint8_t *p) {
    static const uint32_t k[64] = {
        0x428a2f98u, 0x71374491u, 0xb5c0fbcfu, 0xe9b5dba5u, 0x3956c25bu, 0x59f111f1u, 0x923f82a4u, 0xab1c5ed5u,
        0xd807aa98u, 0x12835b01u, 0x243185beu, 0x550c7dc3u, 0x72be5d74u, 0x80deb1feu, 0x9bdc06a7u, 0xc19bf174u,
        0xe49b69c1u, 0xefbe4786u, 0x0fc19dc6u, 0x240ca1ccu, 0x2de92c6fu, 0x4a7484aau, 0x5cb0a9dcu, 0x76f988dau,
        0x983e5152u, 0xa831c66du, 0xb00327c8u, 0xbf597fc7u, 0xc6e00bf3u, 0xd5a79147u, 0x06ca6351u, 0x14292967u,
        0x27b70a85u, 0x2e1b2138u, 0x4d2c6dfcu, 0x53380d13u, 0x650a7354u, 0x766a0abbu, 0x81c2c92eu, 0x92722c85u,
        0xa2bfe8a1u, 0xa81a664bu, 0xc24b8b70u, 0xc76c51a3u, 0xd192e819u, 0xd6990624u, 0xf40e3585u, 0x106aa070u,
        0x19a4c116u, 0x1e376c08u, 0x2748774cu, 0x34b0bcb5u, 0x391c0cb3u, 0x4ed8aa4au, 0x5b9cca4fu, 0x682e6ff3u,
        0x748f82eeu, 0x78a5636fu, 0x84c87814u, 0x8cc70208u, 0x90befffau, 0xa4506cebu, 0xbef9a3f7u, 0xc67178f2u};
    uint32_t w[64];
    for (unsigned i = 0; i < 16; ++i)
        w[i] = ((uint32_t)p[4 * i] << 24) | ((uint32_t)p[4 * i + 1] << 16) | ((uint32_t)p[4 * i + 2] << 8) |
               (uint32_t)p[4 * i + 3];
    for (unsigned i = 16; i < 64; ++i) {
        uint32_t s0 = cw__ror(w[i - 15], 7) ^ cw__ror(w[i - 15], 18) ^ (w[i - 15] >> 3);
        uint32_t s1 = cw__ror(w[i - 2], 17) ^ cw__ror(w[i - 2], 19) ^ (w[i - 2] >> 10);
        w[i] = w[i - 16] + s0 + w[i - 7] + s1;
    }
    uint32_t a = s->h[0], b = s->h[1], c = s->h[2], d = s->h[3], e = s->h[4], f = s->h[5], g = s->h[6],
             h = s->h[7];
    for (unsigned i = 0; i < 64; ++i) {
        uint32_t t1 = h + (cw__ror(e, 6) ^ cw__ror(e, 11) ^ cw__ror(e, 25)) + ((e & f) ^ (~e & g)) + k[i] + w[i];
        uint32_t t2 = (cw__ror(a, 2) ^ cw__ror(a, 13) ^ cw__ror(a, 22)) + ((a & b) ^ (a & c) ^ (b & c));
        h = g;
        g = f;
        f = e;
        e = d + t1;
        d = c;
        c = b;
        b = a;
        a = t1 + t2;
    }
    s->h[0] += a;
    s->h[1] += b;
    s->h[2] += c;
    s->h[3] += d;
    s->h[4] += e;
    s->h[5] += f;
    s->h[6] += g;
    s->h[7] += h;
}

static inline void cw_sha256_init(cw_sha256_t *s) {
    static const uint32_t h0[8] = {0x6a09e667u, 0xbb67ae85u, 0x3c6ef372u, 0xa54ff53au,
                                   0x510e527fu, 0x9b05688cu, 0x1f83d9abu, 0x5be0cd19u};
    for (unsigned i = 0; i < 8; ++i) s->h[i] = h0[i];
    s->bytes = 0;
    s->fill = 0;
}

static inline void cw_sha256_update(cw_sha256_t *s, const uint8_t *data, size_t len) {
    for (size_t i = 0; i < len; ++i) {
        s->block[s->fill++] = data[i];
        if (s->fill == 64u) {
            cw__sha256_block(s, s->block);
            s->fill = 0;
        }
    }
    s->bytes += len;
}

static inline void cw_sha256_final(cw_sha256_t *s, uint8_t out[32]) {
    uint64_t bits = s->bytes * 8u;
    uint8_t pad = 0x80u;
    cw_sha256_update(s, &pad, 1);
    pad = 0;
    while (s->fill != 56u) cw_sha256_update(s, &pad, 1);
    uint8_t len[8];
    for (unsigned i = 0; i < 8; ++i) len[i] = (uint8_t)(bits >> (56u - 8u * i));
    cw_sha256_update(s, len, 8);
    for (unsigned i = 0; i < 8; ++i) {
        out[4 * i] = (uint8_t)(s->h[i] >> 24);
        out[4 * i + 1] = (uint8_t)(s->h[i] >> 16);
        out[4 * i + 2] = (uint8_t)(s->h[i] >> 8);
        out[4 * i + 3] = (uint8_t)s->h[i];
    }
}

/* HMAC-SHA256 (RFC 2104) of data with key; keys longer than 64 bytes are hashed first. */
static inline void cw_hmac_sha256(const uint8_t *key, size_t key_len, const uint8_t *data, size_t len,
                                  uint8_t out[32]) {
    uint8_t k[64] = {0}, pad[64], inner[32];
    cw_sha256_t s;
    if (key_len > 64u) {
        cw_sha256_init(&s);
        cw_sha256_update(&s, key, key_len);
        cw_sha256_final(&s, k);
    } else {
        for (size_t i = 0; i < key_len; ++i) k[i] = key[i];
    }
    for (unsigned i = 0; i < 64; ++i) pad[i] = (uint8_t)(k[i] ^ 0x36u);
    cw_sha256_init(&s);
    cw_sha256_update(&s, pad, 64);
    cw_sha256_update(&s, data, len);
    cw_sha256_final(&s, inner);
    for (unsigned i = 0; i < 64; ++i) pad[i] = (uint8_t)(k[i] ^ 0x5cu);
    cw_sha256_init(&s);
    cw_sha256_update(&s, pad, 64);
    cw_sha256_update(&s, inner, 32);
    cw_sha256_final(&s, out);
}

/* ------------------------------------------------------------------ decoding */

/* Verify (structure, CRC) and parse buf[0..len); returns CW_OK or a negative enum cw_status.
 * Does not check the MAC: use cw_decode_auth when the link has a key. */
static inline int cw_decode(const uint8_t *buf, size_t len, cw_message_t *out) {
    if (len < CW_HEADER_SIZE + CW_CRC_SIZE + 1u) return CW_ERR_SHORT;
    if (buf[0] != CW_MAGIC0 || buf[1] != CW_MAGIC1) return CW_ERR_MAGIC;
    if (buf[2] != CW_VERSION) return CW_ERR_VERSION;
    unsigned flags = buf[3], rows = buf[4], cols = buf[5];
    if (rows < 1u || rows > CW_MAX_DIM || cols < 1u || cols > CW_MAX_DIM) return CW_ERR_SIZE;
    unsigned n = CW_GRID_BYTES(rows, cols);
    if (len != CW_MESSAGE_SIZE(rows, cols, flags & CW_FLAG_MAC)) return CW_ERR_LENGTH;
    uint16_t crc = (uint16_t)(buf[len - 2] | ((uint16_t)buf[len - 1] << 8));
    if (crc != cw_crc16(buf, len - CW_CRC_SIZE)) return CW_ERR_CRC;
    if ((flags & ~(CW_FLAG_MAC | CW_FLAG_FAIL_SAFE | CW_FLAG_FINAL)) || buf[7] != 0u) return CW_ERR_FLAGS;
    if (cw__le32(buf + 8) == 0u) return CW_ERR_FLAGS;
    if (buf[6] > CW_STOP) return CW_ERR_DECISION;
    unsigned used = (rows * cols) % 8u;
    if (used && (buf[CW_HEADER_SIZE + n - 1] >> used)) return CW_ERR_PADDING;
    out->version = buf[2];
    out->flags = (uint8_t)flags;
    out->rows = (uint8_t)rows;
    out->cols = (uint8_t)cols;
    out->decision = buf[6];
    out->stream_id = cw__le32(buf + 8);
    out->counter = cw__le32(buf + 12);
    out->frame = cw__le32(buf + 16);
    out->bits = buf + CW_HEADER_SIZE;
    out->grid_bytes = (uint16_t)n;
    return CW_OK;
}

/* cw_decode plus the MAC: only a message carrying a MAC made with key (>= 16 bytes) is CW_OK.
 * The comparison takes the same time whatever bytes differ. */
static inline int cw_decode_auth(const uint8_t *buf, size_t len, const uint8_t *key, size_t key_len,
                                 cw_message_t *out) {
    if (key_len < CW_MIN_KEY) return CW_ERR_KEY;
    cw_message_t m;
    int rc = cw_decode(buf, len, &m);
    if (rc != CW_OK) return rc;
    if (!(m.flags & CW_FLAG_MAC)) return CW_ERR_NO_MAC;
    size_t signed_len = CW_HEADER_SIZE + m.grid_bytes;
    uint8_t tag[32];
    cw_hmac_sha256(key, key_len, buf, signed_len, tag);
    uint8_t diff = 0;
    for (unsigned i = 0; i < CW_MAC_SIZE; ++i) diff |= (uint8_t)(tag[i] ^ buf[signed_len + i]);
    if (diff) return CW_ERR_MAC;
    *out = m;
    return CW_OK;
}

/* 1 when cell (row, col) is an obstacle OR outside the message's grid, 0 when free. */
static inline int cw_cell(const cw_message_t *m, unsigned row, unsigned col) {
    if (row >= m->rows || col >= m->cols) return 1;
    unsigned i = row * m->cols + col;
    return (m->bits[i >> 3] >> (i & 7u)) & 1u;
}

/* Number of obstacle cells in columns [col0, col1) of rows [row0, m->rows): a near-field count
 * (columns beyond the message's grid count as obstacles). */
static inline unsigned cw_count_near(const cw_message_t *m, unsigned row0, unsigned col0, unsigned col1) {
    unsigned n = 0;
    for (unsigned r = row0; r < m->rows; ++r)
        for (unsigned c = col0; c < col1; ++c) n += (unsigned)cw_cell(m, r, c);
    return n;
}

/* ------------------------------------------------------------------ stream rules */

/* Receiver state; zero-initialise it. */
typedef struct {
    uint32_t stream_id;   /* followed stream, 0 = none yet */
    uint32_t counter;     /* last accepted counter */
    uint32_t last_ms;     /* time of the last accepted message */
    uint8_t ended;        /* the followed stream sent FINAL */
    uint32_t left[4];     /* streams left behind: never taken back (replay of an old run) */
} cw_link_t;

/* 1 when counter comes after last (serial-number arithmetic, RFC 1982). */
static inline int cw_counter_newer(uint32_t counter, uint32_t last) {
    uint32_t d = counter - last;
    return d != 0u && d < 0x80000000u;
}

/* 1 when no message was accepted for timeout_ms, none yet, or the stream ended: brake. */
static inline int cw_link_stale(const cw_link_t *l, uint32_t now_ms, uint32_t timeout_ms) {
    return l->stream_id == 0u || l->ended || (uint32_t)(now_ms - l->last_ms) > timeout_ms;
}

/* Accept a decoded message: a newer counter of the followed stream, or a new stream once the
 * followed one ended or was silent for timeout_ms (500). Returns 1 (use it) or 0 (drop it). */
static inline int cw_link_accept_timeout(cw_link_t *l, const cw_message_t *m, uint32_t now_ms, uint32_t timeout_ms) {
    if (l->stream_id != 0u && m->stream_id == l->stream_id) {
        if (l->ended || !cw_counter_newer(m->counter, l->counter)) return 0;
    } else {
        for (unsigned i = 0; i < 4u; ++i)
            if (l->left[i] == m->stream_id) return 0;
        if (!cw_link_stale(l, now_ms, timeout_ms)) return 0; /* a second sender while ours is alive */
        if (l->stream_id != 0u) {
            for (unsigned i = 3u; i > 0u; --i) l->left[i] = l->left[i - 1u];
            l->left[0] = l->stream_id;
        }
        l->stream_id = m->stream_id;
    }
    l->counter = m->counter;
    l->last_ms = now_ms;
    l->ended = (uint8_t)((m->flags & CW_FLAG_FINAL) != 0u);
    return 1;
}

static inline int cw_link_accept(cw_link_t *l, const cw_message_t *m, uint32_t now_ms) {
    return cw_link_accept_timeout(l, m, now_ms, 500u);
}

#endif /* CLEARWAY_GRID_H */
