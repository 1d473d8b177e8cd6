/* rasterjit device core (hw/PROTOCOL.md v1): see rj_device.h. */
#include "rj_device.h"

#include <stddef.h>
#include <string.h>

#define HEADER 3
#define CRCLEN 4
#define RECT_HEADER 9
#define NO_SEQ 0xFFFFu

/* ---- CRC-32 (IEEE, reflected 0xEDB88320), 16-entry table: 64 bytes of flash ---- */
static const uint32_t crc_nibble[16] = {
    0x00000000u, 0x1DB71064u, 0x3B6E20C8u, 0x26D930ACu, 0x76DC4190u, 0x6B6B51F4u,
    0x4DB26158u, 0x5005713Cu, 0xEDB88320u, 0xF00F9344u, 0xD6D6A3E8u, 0xCB61B38Cu,
    0x9B64C2B0u, 0x86D3D2D4u, 0xA00AE278u, 0xBDBDF21Cu};

uint32_t rj_crc32(const uint8_t *p, size_t n) {
    uint32_t c = 0xFFFFFFFFu;
    while (n--) {
        c ^= *p++;
        c = (c >> 4) ^ crc_nibble[c & 15];
        c = (c >> 4) ^ crc_nibble[c & 15];
    }
    return ~c;
}

size_t rj_cobs_encode(const uint8_t *in, size_t n, uint8_t *out) {
    size_t o = 1, code_at = 0;
    uint8_t code = 1;
    for (size_t i = 0; i < n; i++) {
        if (in[i] == 0) {
            out[code_at] = code; code_at = o++; code = 1;
        } else {
            out[o++] = in[i];
            if (++code == 0xFF) { out[code_at] = code; code_at = o++; code = 1; }
        }
    }
    out[code_at] = code;
    return o;
}

static void put16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
static void put32(uint8_t *p, uint32_t v) { put16(p, (uint16_t)v); put16(p + 2, (uint16_t)(v >> 16)); }
static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | p[1] << 8); }
static uint32_t get32(const uint8_t *p) { return get16(p) | (uint32_t)get16(p + 2) << 16; }

/* ---- qoi565 (PROTOCOL section 6.2): 64 x uint16 table + last pixel ---- */
#define QHASH(px) ((((px) >> 11 & 31) * 3 + ((px) >> 5 & 63) * 5 + ((px) & 31) * 7) & 63)

typedef struct { uint16_t table[64]; uint16_t prev; } qoi_state_t;

/* Decode one op at data[*i]; returns the run length (0 if truncated) and sets *px. */
static uint32_t qoi_op(qoi_state_t *s, const uint8_t *data, size_t n, size_t *i, uint16_t *px) {
    uint8_t op = data[(*i)++];
    uint16_t p = s->prev;
    int r = p >> 11, g = p >> 5 & 63, b = p & 31;
    uint32_t run = 1;
    if (op < 0x40) {
        *px = s->table[op];
    } else if (op < 0x80) {
        r = (r + (op >> 4 & 3) - 2) & 31;
        g = (g + (op >> 2 & 3) - 2) & 63;
        b = (b + (op & 3) - 2) & 31;
        *px = (uint16_t)(r << 11 | g << 5 | b);
    } else if (op < 0xC0) {
        if (*i >= n) return 0;
        uint8_t nb = data[(*i)++];
        int dg = (op & 63) - 32, half = (dg + 32) / 2 - 16;
        r = (r + half + (nb >> 4) - 8) & 31;
        g = (g + dg) & 63;
        b = (b + half + (nb & 15) - 8) & 31;
        *px = (uint16_t)(r << 11 | g << 5 | b);
    } else if (op < 0xFE) {
        *px = p;
        run = (uint32_t)(op & 63) + 1;
    } else if (op == 0xFE) {
        if (*i + 1 >= n) return 0;
        *px = (uint16_t)(data[*i] << 8 | data[*i + 1]);
        *i += 2;
    } else {
        if (*i >= n) return 0;
        *px = p;
        run = (uint32_t)data[(*i)++] + 63;
    }
    s->table[QHASH(*px)] = *px;
    s->prev = *px;
    return run;
}

int rj_qoi_check(const uint8_t *data, size_t n, uint32_t npixels) {
    qoi_state_t s;
    memset(&s, 0, sizeof s);
    uint32_t j = 0;
    size_t i = 0;
    uint16_t px;
    while (i < n) {
        uint32_t run = qoi_op(&s, data, n, &i, &px);
        if (!run) return 3;
        if (run > npixels - j) return 1;
        j += run;
    }
    return j < npixels ? 2 : 0;
}

void rj_qoi_stream(const rj_port_t *port, const uint8_t *data, size_t n) {
    qoi_state_t s;
    uint8_t out[64];
    size_t o = 0, i = 0;
    uint16_t px;
    memset(&s, 0, sizeof s);
    while (i < n) {
        uint32_t run = qoi_op(&s, data, n, &i, &px);
        while (run--) {
            out[o++] = (uint8_t)(px >> 8);
            out[o++] = (uint8_t)px;
            if (o == sizeof out) { port->lcd_data(port->ctx, out, o); o = 0; }
        }
    }
    if (o) port->lcd_data(port->ctx, out, o);
}

/* ---- transmit ---- */
static void send(rj_device_t *d, uint8_t type, const uint8_t *payload, size_t n) {
    uint8_t body[HEADER + 24 + CRCLEN], wire[sizeof body + 3];
    body[0] = type;
    put16(body + 1, d->tx_seq++);
    memcpy(body + HEADER, payload, n);
    put32(body + HEADER + n, rj_crc32(body, HEADER + n));
    size_t w = rj_cobs_encode(body, HEADER + n + CRCLEN, wire);
    wire[w++] = 0;
    d->port.tx(d->port.ctx, wire, w);
}

static void send_hello(rj_device_t *d, uint32_t nonce, uint8_t flags) {
    uint8_t p[24];
    const rj_config_t *c = &d->cfg;
    p[0] = RJ_VERSION; p[1] = flags;
    put16(p + 2, c->width); put16(p + 4, c->height);
    p[6] = 0x05; p[7] = c->madctl;
    put16(p + 8, c->x_offset); put16(p + 10, c->y_offset);
    put16(p + 12, c->max_payload);
    p[14] = c->credits; p[15] = c->codings;
    put32(p + 16, d->boot_id); put32(p + 20, nonce);
    send(d, RJ_T_HELLO, p, sizeof p);
}

static void send_ack(rj_device_t *d, uint8_t type, uint16_t seq, uint8_t extra) {
    uint8_t p[17];
    put32(p, d->boot_id); put16(p + 4, seq); put16(p + 6, d->base);
    put32(p + 8, d->sack); put32(p + 12, d->frames_done); p[16] = extra;
    send(d, type, p, sizeof p);
}

static void ack(rj_device_t *d, uint16_t seq) {
    d->counters[RJ_C_ACKS]++;
    send_ack(d, RJ_T_ACK, seq, d->cfg.credits);
}

static const uint8_t reason_counter[9] = {0, RJ_C_BAD_CRC, RJ_C_BAD_COBS, RJ_C_OVERSIZE,
    RJ_C_UNKNOWN_TYPE, RJ_C_BAD_WINDOW, RJ_C_BAD_PIXELS, RJ_C_OUT_OF_WINDOW, RJ_C_BAD_LENGTH};

static void nak(rj_device_t *d, uint8_t reason, uint16_t seq) {
    d->counters[RJ_C_NAKS]++;
    d->counters[reason_counter[reason]]++;
    send_ack(d, RJ_T_NAK, seq, reason);
}

/* ---- panel ---- */
static void window(rj_device_t *d, uint16_t x, uint16_t y, uint16_t w, uint16_t h) {
    uint16_t xs = (uint16_t)(x + d->cfg.x_offset), ys = (uint16_t)(y + d->cfg.y_offset);
    uint16_t xe = (uint16_t)(xs + w - 1), ye = (uint16_t)(ys + h - 1);
    uint8_t a[4] = {(uint8_t)(xs >> 8), (uint8_t)xs, (uint8_t)(xe >> 8), (uint8_t)xe};
    uint8_t b[4] = {(uint8_t)(ys >> 8), (uint8_t)ys, (uint8_t)(ye >> 8), (uint8_t)ye};
    d->port.lcd_cmd(d->port.ctx, 0x2A); d->port.lcd_data(d->port.ctx, a, 4);
    d->port.lcd_cmd(d->port.ctx, 0x2B); d->port.lcd_data(d->port.ctx, b, 4);
    d->port.lcd_cmd(d->port.ctx, 0x2C);
}

static void init_panel(rj_device_t *d) {
    static const uint8_t zeros[64];
    uint8_t colmod = 0x05, madctl = d->cfg.madctl;
    d->port.lcd_cmd(d->port.ctx, 0x01);            /* SWRESET (the firmware waits 150 ms) */
    d->port.lcd_cmd(d->port.ctx, 0x11);            /* SLPOUT */
    d->port.lcd_cmd(d->port.ctx, 0x3A); d->port.lcd_data(d->port.ctx, &colmod, 1);
    d->port.lcd_cmd(d->port.ctx, 0x36); d->port.lcd_data(d->port.ctx, &madctl, 1);
    d->port.lcd_cmd(d->port.ctx, 0x20);            /* INVOFF */
    window(d, 0, 0, d->cfg.width, d->cfg.height);
    for (uint32_t left = (uint32_t)d->cfg.width * d->cfg.height * 2; left;) {
        uint32_t k = left < sizeof zeros ? left : sizeof zeros;
        d->port.lcd_data(d->port.ctx, zeros, k);
        left -= k;
    }
    d->port.lcd_cmd(d->port.ctx, 0x29);            /* DISPON */
}

/* ---- packets ---- */
static uint8_t apply_rect(rj_device_t *d, const uint8_t *p, size_t n) {
    if (n < RECT_HEADER) return 8;
    uint16_t x = get16(p), y = get16(p + 2), w = get16(p + 4), h = get16(p + 6);
    uint8_t coding = p[8];
    if (!w || !h || (uint32_t)x + w > d->cfg.width || (uint32_t)y + h > d->cfg.height) return 5;
    const uint8_t *data = p + RECT_HEADER;
    size_t len = n - RECT_HEADER;
    uint32_t npix = (uint32_t)w * h;
    if (coding == 0 && (d->cfg.codings & 1)) {
        if (len != 2 * (size_t)npix) return 6;
        d->counters[RJ_C_RECTS]++;
        window(d, x, y, w, h);
        d->port.lcd_data(d->port.ctx, data, len);
        return 0;
    }
    if (coding == 1 && (d->cfg.codings & 2)) {
        if (rj_qoi_check(data, len, npix)) return 6;
        d->counters[RJ_C_RECTS]++;
        window(d, x, y, w, h);
        rj_qoi_stream(&d->port, data, len);
        return 0;
    }
    return 6;
}

static void mark_received(rj_device_t *d, uint16_t delta) {
    if (delta == 0) {
        d->base++;
        while (d->sack & 1) { d->sack >>= 1; d->base++; }
        d->sack >>= 1;
    } else {
        d->sack |= 1u << (delta - 1);
    }
}

static void complete_frame(rj_device_t *d) {
    if (!d->eof_pending) return;
    if ((uint16_t)(d->eof_seq - d->base) >= 0x8000u) {
        d->eof_pending = 0;
        d->frames_done = d->eof_frame;
        d->counters[RJ_C_FRAMES_DONE]++;
        if (d->port.frame_done) d->port.frame_done(d->port.ctx, d->eof_frame);
    }
}

static void handle_packet(rj_device_t *d, uint8_t type, uint16_t seq, const uint8_t *p, size_t n) {
    if (type == RJ_T_SYNC) {
        if (n != 6) { nak(d, 8, NO_SEQ); return; }
        d->counters[RJ_C_SYNCS]++;
        d->synced = 1;
        d->base = get16(p + 4);
        d->sack = 0;
        d->eof_pending = 0;
        send_hello(d, get32(p), 0x01);
        return;
    }
    if (type != RJ_T_RECT && type != RJ_T_EOF) { nak(d, 4, seq); return; }
    if (!d->synced) {
        d->counters[RJ_C_UNSYNCED]++;
        send_hello(d, 0, 0x02);
        return;
    }
    uint16_t delta = (uint16_t)(seq - d->base);
    if (delta >= 0x8000u || (delta >= 1 && delta <= 32 && (d->sack >> (delta - 1) & 1))) {
        d->counters[RJ_C_DUPLICATES]++;           /* behind the window or already here */
        ack(d, seq);
        return;
    }
    if (delta >= d->cfg.credits) { nak(d, 7, seq); return; }
    uint8_t reason;
    if (type == RJ_T_RECT) {
        reason = apply_rect(d, p, n);
    } else if (n != 4) {
        reason = 8;
    } else {
        d->counters[RJ_C_EOFS]++;
        d->eof_pending = 1;
        d->eof_seq = seq;
        d->eof_frame = get32(p);
        reason = 0;
    }
    if (reason) { nak(d, reason, seq); return; }
    mark_received(d, delta);
    complete_frame(d);
    ack(d, seq);
}

static void end_of_frame(rj_device_t *d) {
    if (!d->in_frame) return;
    d->counters[RJ_C_FRAMES_IN]++;
    if (d->overflow) { nak(d, 3, NO_SEQ); return; }
    if (d->left || d->len < HEADER + CRCLEN) { nak(d, 2, NO_SEQ); return; }
    if (rj_crc32(d->buf, d->len - CRCLEN) != get32(d->buf + d->len - CRCLEN)) { nak(d, 1, NO_SEQ); return; }
    handle_packet(d, d->buf[0], get16(d->buf + 1), d->buf + HEADER, d->len - HEADER - CRCLEN);
}

static void put_byte(rj_device_t *d, uint8_t b) {
    if (d->len < d->cap) d->buf[d->len++] = b;
    else d->overflow = 1;
}

void rj_feed(rj_device_t *d, const uint8_t *data, size_t n) {
    for (size_t i = 0; i < n; i++) {
        uint8_t b = data[i];
        if (b == 0) {
            end_of_frame(d);
            d->len = 0; d->left = 0; d->in_frame = 0; d->overflow = 0; d->have_block = 0;
            continue;
        }
        d->in_frame = 1;
        if (d->left == 0) {                 /* a code byte starts the next block */
            if (d->have_block && d->code != 0xFF) put_byte(d, 0);
            d->code = b;
            d->left = (uint8_t)(b - 1);
            d->have_block = 1;
        } else {
            put_byte(d, b);
            d->left--;
        }
    }
}

int rj_init(rj_device_t *d, const rj_config_t *cfg, const rj_port_t *port,
            uint8_t *buf, size_t cap, uint32_t boot_id) {
    if (!cfg->credits || cfg->credits > 32 || cap < (size_t)cfg->max_payload + HEADER + CRCLEN)
        return -1;
    memset(d, 0, sizeof *d);
    d->cfg = *cfg;
    d->port = *port;
    d->buf = buf;
    d->cap = (size_t)cfg->max_payload + HEADER + CRCLEN;
    rj_boot(d, boot_id);
    return 0;
}

void rj_boot(rj_device_t *d, uint32_t boot_id) {
    d->boot_id = boot_id;
    d->synced = 0;
    d->base = 0; d->sack = 0; d->frames_done = 0; d->eof_pending = 0; d->tx_seq = 0;
    d->len = 0; d->left = 0; d->in_frame = 0; d->overflow = 0; d->have_block = 0;
    init_panel(d);
    send_hello(d, 0, 0x02);
}

/* for the host library: where the counters are inside rj_device_t */
const size_t rj_counters_offset = offsetof(rj_device_t, counters);
const size_t rj_state_size = sizeof(rj_device_t);
