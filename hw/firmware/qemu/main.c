/* rasterjit firmware on the QEMU lm3s6965evb board (a Cortex-M3, as the LPC1769).
 *
 * The device core (src/rj_device.c) is the LPC1769 image's, compiled with the same
 * flags; this board layer replaces only what the LPC1769's main.c does with its
 * peripherals: UART0's receive interrupt fills a ring that the main loop feeds to the
 * core, answers go out on UART0, and the panel's SPI bytes go out on UART1 framed
 * with their D/CX level (board.h).  The configuration and the boot id come from the
 * host bridge at each boot, so `rasterjit emulate --core qemu` serves any panel the
 * other cores serve.  With FLAG_MEASURE the panel port is a sink shaped like the
 * LPC1769's SSP loop and every rj_feed call is timed with SysTick (interrupts masked).
 */
#include "board.h"
#include "lm3s6965.h"
#include "rj_device.h"

#define RING 16384u

static volatile uint8_t ring[RING];
static volatile uint32_t ring_head, ring_tail;
static uint8_t packet[MAX_PAYLOAD_LIMIT + 7];
static rj_device_t dev;

extern uint32_t _stack_bottom, _stack_top;

__attribute__((section(".rjinfo"), used))
rj_qemu_info_t rj_info = {
    INFO_MAGIC, 1, (uint32_t)(uintptr_t)dev.counters, RJ_NCOUNTERS,
    0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0};

/* boots since power-on: kept across resets, zeroed when the magic is not there */
#define NOINIT_MAGIC 0xB007C0DEu
static uint32_t noinit_magic __attribute__((section(".noinit")));
static uint32_t boot_count __attribute__((section(".noinit")));

/* ---- UART0: the link ---- */
void UART0_IRQHandler(void) {
    while (!(UFR(UART0) & FR_RXFE)) {
        uint32_t next = (ring_head + 1) % RING;
        if (next == ring_tail) {           /* ring full: stop taking bytes, QEMU holds them */
            UIMSC(UART0) = 0;
            rj_info.ring_pauses++;
            break;
        }
        ring[ring_head] = (uint8_t)UDR(UART0);
        ring_head = next;
    }
    UICR(UART0) = IM_RX;
}

static void uart_init(uint32_t u) {
    UCR(u) = 0;
    UIBRD(u) = 1; UFBRD(u) = 0;            /* QEMU ignores the rate; the host paces */
    ULCRH(u) = 0x70;                       /* 8N1, FIFOs on */
    UCR(u) = 0x301;
    while (!(UFR(u) & FR_RXFE)) (void)UDR(u);   /* read DR once: RX restarts after a reset */
}

static void uart_put(uint32_t u, uint8_t b) {
    while (UFR(u) & FR_TXFF) {}
    UDR(u) = b;
}

static uint8_t uart_get(uint32_t u) {
    while (UFR(u) & FR_RXFE) {}
    return (uint8_t)UDR(u);
}

static void tx(void *ctx, const uint8_t *p, size_t n) {
    (void)ctx;
    while (n--) uart_put(UART0, *p++);
}

/* ---- UART1: the panel's SPI bus as records ---- */
static uint8_t in_data;                    /* the open record is 'D' */

static void rec_byte(uint8_t b) {
    if (b == REC_FLAG || b == REC_ESC) { uart_put(UART1, REC_ESC); b ^= 0x20; }
    uart_put(UART1, b);
}

static void rec_start(uint8_t type) {
    uart_put(UART1, REC_FLAG);
    uart_put(UART1, type);
    in_data = type == 'D';
}

static void lcd_cmd(void *ctx, uint8_t cmd) {
    (void)ctx;
    rj_info.lcd_bytes++;
    rec_start('C');
    rec_byte(cmd);
}

static void lcd_data(void *ctx, const uint8_t *p, size_t n) {
    (void)ctx;
    rj_info.lcd_bytes += n;
    if (!in_data) rec_start('D');
    while (n--) rec_byte(*p++);
}

static void rec_u32(uint32_t v) {
    for (int i = 0; i < 4; i++) rec_byte((uint8_t)(v >> (8 * i)));
}

/* bytes of the painted stack ever written since this boot */
static uint32_t stack_high_water(void) {
    const uint32_t *p = &_stack_bottom;
    while (p < &_stack_top && *p == STACK_PAINT) p++;
    return (uint32_t)((uintptr_t)&_stack_top - (uintptr_t)p);
}

/* the frame id and a snapshot of the counters (what the bridge reports for this frame) */
static void frame_done(void *ctx, uint32_t id) {
    (void)ctx;
    rec_start('F');
    rec_u32(id);
    for (int i = 0; i < RJ_NCOUNTERS; i++) rec_u32(dev.counters[i]);
    rec_u32(rj_info.boots);
    rec_u32(rj_info.ring_pauses);
    rec_u32(stack_high_water());
    while (uart_get(UART1) != ACK_BYTE) {}    /* the bridge has applied the frame */
}

/* ---- measure mode: the LPC1769's SSP loop against registers that are always ready ---- */
static volatile uint32_t fake_sr = 1u << 1, fake_dr;   /* TNF set, RNE clear */

static void sink_cmd(void *ctx, uint8_t cmd) {
    (void)ctx;
    while (fake_sr & (1u << 4)) {}
    while (!(fake_sr & (1u << 1))) {}
    fake_dr = cmd;
    rj_info.lcd_bytes++;
}

static void sink_data(void *ctx, const uint8_t *p, size_t n) {
    (void)ctx;
    rj_info.lcd_bytes += n;
    while (n--) {
        while (!(fake_sr & (1u << 1))) {}
        fake_dr = *p++;
        while (fake_sr & (1u << 2)) (void)fake_dr;
    }
}

static void sink_frame_done(void *ctx, uint32_t id) {
    (void)ctx; (void)id;
}

/* SysTick counts down from 2^24 - 1 on the core clock; no interrupt */
static inline uint32_t ticks(void) { return STCURR; }
static inline uint32_t elapsed(uint32_t from, uint32_t to) { return (from - to) & 0xFFFFFFu; }

#define CALIB_LOOPS 10000u
static void calibrate(void) {
    uint32_t n = CALIB_LOOPS;
    __asm__ volatile("cpsid i" ::: "memory");
    uint32_t t0 = ticks();
    __asm__ volatile("1: subs %0, %0, #1\n bne 1b\n" : "+r"(n) :: "cc");
    uint32_t t1 = ticks();
    __asm__ volatile("cpsie i" ::: "memory");
    rj_info.calib_instr = 2u * CALIB_LOOPS;
    rj_info.calib_ticks = elapsed(t0, t1);
}

static uint32_t get_le(const uint8_t *p, int n) {
    uint32_t v = 0;
    for (int i = n - 1; i >= 0; i--) v = v << 8 | p[i];
    return v;
}

int main(void) {
    RCGC1 |= 3u;                               /* clock UART0 and UART1 */
    uart_init(UART0);
    uart_init(UART1);
    rj_info.stack_bottom = (uint32_t)(uintptr_t)&_stack_bottom;
    rj_info.stack_top = (uint32_t)(uintptr_t)&_stack_top;
    if (noinit_magic != NOINIT_MAGIC) { noinit_magic = NOINIT_MAGIC; boot_count = 0; }
    rj_info.boots = ++boot_count;

    /* ask the bridge for the panel and the boot id */
    rec_start('B');
    uint8_t c[CONFIG_BYTES];
    while ((c[0] = uart_get(UART1)) != CONFIG_MAGIC) {}
    for (unsigned i = 1; i < CONFIG_BYTES; i++) c[i] = uart_get(UART1);
    uint32_t boot_id = get_le(c + 1, 4);
    rj_config_t cfg = {(uint16_t)get_le(c + 5, 2), (uint16_t)get_le(c + 7, 2), c[9],
                       (uint16_t)get_le(c + 10, 2), (uint16_t)get_le(c + 12, 2),
                       (uint16_t)get_le(c + 14, 2), c[16], c[17]};
    rj_info.flags = c[18];
    int measure = (rj_info.flags & FLAG_MEASURE) != 0;
    rj_port_t port = {lcd_cmd, lcd_data, tx, frame_done, 0};
    rj_port_t sink = {sink_cmd, sink_data, tx, sink_frame_done, 0};

    if (measure) RCC &= ~(0xFu << 23);         /* SysTick at 200 MHz: a tick is 5 ns (-icount shift=0: 5 instructions) */
    STRELOAD = 0xFFFFFFu; STCURR = 0; STCTRL = 5;   /* core clock, no interrupt */
    if (measure) calibrate();

    if (cfg.max_payload > MAX_PAYLOAD_LIMIT ||
        rj_init(&dev, &cfg, measure ? &sink : &port, packet, sizeof packet, boot_id) != 0) {
        rec_start('E');
        for (;;) {}
    }
    rec_start('R');
    UIMSC(UART0) = IM_RX;
    NVIC_ISER0 = 1u << UART0_IRQn;

    uint8_t chunk[64];
    uint64_t spent = 0;
    for (;;) {
        size_t n = 0;
        __asm__ volatile("cpsid i" ::: "memory");
        if (ring_tail == ring_head) __asm__ volatile("wfi");   /* sleep until a byte comes */
        __asm__ volatile("cpsie i" ::: "memory");
        while (n < sizeof chunk && ring_tail != ring_head) {
            chunk[n++] = ring[ring_tail];
            ring_tail = (ring_tail + 1) % RING;
        }
        if (!n) continue;
        UIMSC(UART0) = IM_RX;                  /* the ring has room again */
        if (!measure) { rj_feed(&dev, chunk, n); continue; }
        __asm__ volatile("cpsid i" ::: "memory");
        uint32_t t0 = ticks();
        rj_feed(&dev, chunk, n);
        uint32_t t1 = ticks();
        __asm__ volatile("cpsie i" ::: "memory");
        spent += elapsed(t0, t1);
        rj_info.feed_ticks_lo = (uint32_t)spent;
        rj_info.feed_ticks_hi = (uint32_t)(spent >> 32);
        rj_info.feed_calls++;
        rj_info.feed_bytes += n;
    }
}
