/* The QEMU board's contract with the host bridge (rasterjit/hw/qemu.py).
 *
 * UART0 carries the link (hw/PROTOCOL.md).  UART1 carries what would be on the
 * panel's SPI bus, as records: 0x7E, a type byte, then the payload with 0x7E and 0x7D
 * escaped as 0x7D, byte ^ 0x20.  Types:
 *   'C' one command byte (D/CX low);   'D' data bytes (D/CX high) up to the next 0x7E;
 *   'B' the board booted and waits for its configuration;
 *   'R' the core is up (its HELLO is sent);   'E' the core refused the configuration;
 *   'F' a frame is on the panel: u32 frame id, the RJ_NCOUNTERS counters, boots, ring
 *       pauses, stack high-water mark (u32 each); the board then waits for ACK_BYTE.
 * On 'B' the bridge answers on UART1 with CONFIG_MAGIC, u32 boot id, u16 width, u16
 * height, u8 MADCTL, u16 x offset, u16 y offset, u16 max payload, u8 credits, u8 codings,
 * u8 flags (little-endian, packed: CONFIG_BYTES in all).
 * The info block rj_qemu_info_t sits at the first word of SRAM (0x20000000).
 */
#ifndef BOARD_H
#define BOARD_H
#include <stdint.h>

#define REC_FLAG 0x7E
#define REC_ESC 0x7D
#define CONFIG_MAGIC 0xA5
#define CONFIG_BYTES 19          /* magic + 18 bytes of fields */
#define ACK_BYTE 0x06
#define INFO_MAGIC 0x4D514A52u   /* "RJQM" */
#define FLAG_MEASURE 1u          /* panel bytes go to an SPI-shaped sink, feeds are timed */
#define MAX_PAYLOAD_LIMIT 4096u

typedef struct {
    uint32_t magic, layout;
    uint32_t counters, ncounters;        /* address of rj_device_t.counters, how many */
    uint32_t stack_bottom, stack_top;    /* painted with STACK_PAINT at reset */
    uint32_t ring_pauses;                /* times the receive ring filled (RX paused) */
    uint32_t boots;                      /* since power-on (kept in .noinit) */
    uint32_t flags;                      /* the configuration's flags */
    uint32_t feed_calls, feed_bytes;     /* measure mode: rj_feed calls and bytes */
    uint32_t feed_ticks_lo, feed_ticks_hi;   /* SysTick ticks inside rj_feed */
    uint32_t lcd_bytes;                  /* bytes sent to the panel since boot */
    uint32_t calib_instr, calib_ticks;   /* a loop of calib_instr instructions took calib_ticks */
} rj_qemu_info_t;

#define STACK_PAINT 0xC5C5C5C5u
#endif
