/*
 * clearway_grid.h - decode clearway's packed obstacle-grid message (wire version 1).
 *
 * Single header, C99, no allocation, no libc beyond <stdint.h>/<stddef.h>: suitable for
 * microcontrollers (Arduino, nRF52, STM32, ESP32). Produced by clearway.grid.wire.encode_message.
 *
 * Message layout (multi-byte fields little-endian):
 *   offset  size  field
 *   0       2     magic 'C' 'W' (0x43 0x57)
 *   2       1     version (1)
 *   3       1     rows (1..64)
 *   4       1     cols (1..64)
 *   5       1     decision: 0 none, 1 forward, 2 caution, 3 slight_left, 4 slight_right,
 *                 5 turn_left, 6 turn_right, 7 stop
 *   6       4     frame counter (uint32, wraps)
 *   10      n     grid bits, n = ceil(rows*cols/8)
 *   10+n    2     CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of bytes 0..9+n
 *
 * Bit order: cell (r, c), row 0 at the top of the image, column 0 at the left, is bit
 * i = r*cols + c; it is bit (i % 8) (LSB first) of grid byte i / 8. Unused bits are 0.
 *
 * Usage:
 *   cw_message_t m;
 *   if (cw_decode(buf, len, &m) == CW_OK && cw_cell(&m, m.rows - 1, m.cols / 2)) { brake(); }
 */
#ifndef CLEARWAY_GRID_H
#define CLEARWAY_GRID_H

#include <stddef.h>
#include <stdint.h>

#define CW_MAGIC0 0x43u
#define CW_MAGIC1 0x57u
#define CW_VERSION 1u
#define CW_HEADER_SIZE 10u
#define CW_CRC_SIZE 2u
#define CW_MAX_DIM 64u
#define CW_GRID_BYTES(rows, cols) ((((unsigned)(rows) * (unsigned)(cols)) + 7u) / 8u)
#define CW_MESSAGE_SIZE(rows, cols) (CW_HEADER_SIZE + CW_GRID_BYTES(rows, cols) + CW_CRC_SIZE)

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
    CW_ERR_LENGTH = -5,   /* length does not match rows x cols */
    CW_ERR_CRC = -6,      /* checksum mismatch (corrupt message) */
    CW_ERR_DECISION = -7, /* unknown decision code */
    CW_ERR_PADDING = -8   /* unused grid bits set */
};

typedef struct {
    uint8_t version;
    uint8_t rows;
    uint8_t cols;
    uint8_t decision;       /* enum cw_decision */
    uint32_t frame_counter;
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

/* Verify and parse buf[0..len); returns CW_OK or a negative enum cw_status. */
static inline int cw_decode(const uint8_t *buf, size_t len, cw_message_t *out) {
    if (len < CW_HEADER_SIZE + CW_CRC_SIZE + 1u) return CW_ERR_SHORT;
    if (buf[0] != CW_MAGIC0 || buf[1] != CW_MAGIC1) return CW_ERR_MAGIC;
    if (buf[2] != CW_VERSION) return CW_ERR_VERSION;
    unsigned rows = buf[3], cols = buf[4];
    if (rows < 1u || rows > CW_MAX_DIM || cols < 1u || cols > CW_MAX_DIM) return CW_ERR_SIZE;
    unsigned n = CW_GRID_BYTES(rows, cols);
    if (len != CW_HEADER_SIZE + n + CW_CRC_SIZE) return CW_ERR_LENGTH;
    uint16_t crc = (uint16_t)(buf[len - 2] | ((uint16_t)buf[len - 1] << 8));
    if (crc != cw_crc16(buf, len - CW_CRC_SIZE)) return CW_ERR_CRC;
    if (buf[5] > CW_STOP) return CW_ERR_DECISION;
    unsigned used = (rows * cols) % 8u;
    if (used && (buf[CW_HEADER_SIZE + n - 1] >> used)) return CW_ERR_PADDING;
    out->version = buf[2];
    out->rows = (uint8_t)rows;
    out->cols = (uint8_t)cols;
    out->decision = buf[5];
    out->frame_counter = (uint32_t)buf[6] | ((uint32_t)buf[7] << 8) | ((uint32_t)buf[8] << 16) |
                         ((uint32_t)buf[9] << 24);
    out->bits = buf + CW_HEADER_SIZE;
    out->grid_bytes = (uint16_t)n;
    return CW_OK;
}

/* 1 when cell (row, col) is an obstacle, 0 when free or out of range. */
static inline int cw_cell(const cw_message_t *m, unsigned row, unsigned col) {
    if (row >= m->rows || col >= m->cols) return 0;
    unsigned i = row * m->cols + col;
    return (m->bits[i >> 3] >> (i & 7u)) & 1u;
}

/* Number of obstacle cells in columns [col0, col1) of rows [row0, m->rows): a near-field count. */
static inline unsigned cw_count_near(const cw_message_t *m, unsigned row0, unsigned col0, unsigned col1) {
    unsigned n = 0;
    for (unsigned r = row0; r < m->rows; ++r)
        for (unsigned c = col0; c < col1 && c < m->cols; ++c) n += (unsigned)cw_cell(m, r, c);
    return n;
}

#endif /* CLEARWAY_GRID_H */
