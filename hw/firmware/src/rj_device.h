/* rasterjit device core: the board side of hw/PROTOCOL.md (version 1).
 *
 * Platform independent: the firmware (lpc1769/main.c) and the host test library
 * (built by `make host`, loaded by rasterjit/hw/cdevice.py) compile this same file.
 * The port callbacks put bytes on the LCD's SPI bus (D/CX low for lcd_cmd, high for
 * lcd_data) and on the serial link (tx).  All state is in rj_device_t; the only
 * buffer is the packet buffer handed to rj_init (max_payload + 7 bytes).
 */
#ifndef RJ_DEVICE_H
#define RJ_DEVICE_H

#include <stddef.h>
#include <stdint.h>

#define RJ_VERSION 1

enum { RJ_T_SYNC = 0x01, RJ_T_RECT = 0x10, RJ_T_EOF = 0x11,
       RJ_T_HELLO = 0x81, RJ_T_ACK = 0x82, RJ_T_NAK = 0x83 };

/* counters, in the order of rasterjit.hw.device.COUNTERS */
enum { RJ_C_FRAMES_IN, RJ_C_ACKS, RJ_C_NAKS, RJ_C_RECTS, RJ_C_EOFS, RJ_C_FRAMES_DONE,
       RJ_C_DUPLICATES, RJ_C_SYNCS, RJ_C_BAD_CRC, RJ_C_BAD_COBS, RJ_C_OVERSIZE,
       RJ_C_UNKNOWN_TYPE, RJ_C_BAD_WINDOW, RJ_C_BAD_PIXELS, RJ_C_OUT_OF_WINDOW,
       RJ_C_BAD_LENGTH, RJ_C_UNSYNCED, RJ_NCOUNTERS };

typedef struct {
    void (*lcd_cmd)(void *ctx, uint8_t cmd);
    void (*lcd_data)(void *ctx, const uint8_t *data, size_t n);
    void (*tx)(void *ctx, const uint8_t *data, size_t n);
    void (*frame_done)(void *ctx, uint32_t frame_id);   /* may be NULL */
    void *ctx;
} rj_port_t;

typedef struct {
    uint16_t width, height;       /* panel as the host addresses it */
    uint8_t madctl;
    uint16_t x_offset, y_offset;  /* added to CASET / RASET addresses */
    uint16_t max_payload;
    uint8_t credits;              /* 1..32 */
    uint8_t codings;              /* bit 0 raw, bit 1 qoi565 */
} rj_config_t;

typedef struct {
    rj_config_t cfg;
    rj_port_t port;
    uint8_t *buf;                 /* decoded packet: type, seq, payload, crc */
    size_t cap;                   /* = max_payload + 7 */
    size_t len;
    uint8_t code, left, in_frame, overflow, have_block;
    uint32_t boot_id;
    uint8_t synced;
    uint16_t base;                /* lowest sequence number not received */
    uint32_t sack;                /* bit i: base + 1 + i received */
    uint32_t frames_done;
    uint8_t eof_pending;
    uint16_t eof_seq;
    uint32_t eof_frame;
    uint16_t tx_seq;
    uint32_t counters[RJ_NCOUNTERS];
} rj_device_t;

/* Returns 0, or -1 if the configuration or the buffer is unusable. */
int rj_init(rj_device_t *d, const rj_config_t *cfg, const rj_port_t *port,
            uint8_t *buf, size_t cap, uint32_t boot_id);
/* Power-up: initialise and clear the panel, announce HELLO (flag BOOTED). */
void rj_boot(rj_device_t *d, uint32_t boot_id);
/* Bytes from the serial link, in any chunking. */
void rj_feed(rj_device_t *d, const uint8_t *data, size_t n);

/* building blocks, exported for tests */
uint32_t rj_crc32(const uint8_t *p, size_t n);
size_t rj_cobs_encode(const uint8_t *in, size_t n, uint8_t *out);
/* qoi565: count pixels (returns 0 ok, 1 overrun, 2 underrun, 3 truncated). */
int rj_qoi_check(const uint8_t *data, size_t n, uint32_t npixels);
/* qoi565: decode a checked stream, emitting big-endian RGB565 through lcd_data. */
void rj_qoi_stream(const rj_port_t *port, const uint8_t *data, size_t n);

#endif
