/* rasterjit firmware for an LPC1769 with an ST7735 panel on SSP0 (hw/PROTOCOL.md v1).
 *
 * Wiring: UART0 P0.2 TXD / P0.3 RXD to the USB-UART at 921600 8N1;
 * SSP0 P0.15 SCK, P0.18 MOSI to the panel; P0.16 CS, P0.23 D/CX, P0.24 RESX as GPIO.
 * The UART interrupt fills a 16 KiB ring in AHB SRAM (8 credits of 1024-byte packets
 * with their COBS overhead fit); the main loop feeds the ring to the device core,
 * which streams each checked packet straight to the panel (no framebuffer).
 */
#include "clocks.h"
#include "lpc1769.h"
#include "rj_device.h"

#define CS   (1u << 16)
#define DC   (1u << 23)
#define RST  (1u << 24)
#define RING 16384u
#define MAX_PAYLOAD 1024u

static volatile uint8_t ring[RING] __attribute__((section(".ahb")));
static volatile uint32_t ring_head, ring_tail, ring_lost;
static volatile uint32_t ticks;
static uint8_t packet[MAX_PAYLOAD + 7];
static rj_device_t dev;
static uint32_t boot_count __attribute__((section(".noinit")));

void SysTick_Handler(void) { ticks++; }

void UART0_IRQHandler(void) {
    while (U0LSR & 1u) {
        uint8_t b = (uint8_t)U0RBR;
        uint32_t next = (ring_head + 1) % RING;
        if (next != ring_tail) { ring[ring_head] = b; ring_head = next; }
        else ring_lost++;                      /* the host broke its credit window */
    }
}

static void delay_ms(uint32_t ms) { uint32_t t = ticks; while (ticks - t < ms) {} }

static void clock_100mhz(void) {
    SCS = 1u << 5;                             /* main oscillator on (12 MHz crystal) */
    while (!(SCS & (1u << 6))) {}
    FLASHCFG = (FLASHCFG & 0xFFFu) | (FLASHTIM << 12);
    CLKSRCSEL = 1;
    PLL0CFG = (PLL0_M - 1) | ((PLL0_N - 1) << 16);   /* Fcco = 2 * 12 MHz * 25 / 2 = 300 MHz */
    PLL0FEED = 0xAA; PLL0FEED = 0x55;
    PLL0CON = 1; PLL0FEED = 0xAA; PLL0FEED = 0x55;
    CCLKCFG = CCLK_DIV - 1;                    /* CCLK = 100 MHz */
    while (!(PLL0STAT & (1u << 26))) {}
    PLL0CON = 3; PLL0FEED = 0xAA; PLL0FEED = 0x55;
}

/* 921600 baud: PCLK = CCLK, DL = 5, DIVADDVAL/MULVAL = 5/14 (921053 baud, -0.06 %); the
 * search (clocks.h) keeps DLL >= 3 with the fractional divider on, as UM10360 requires */
static void uart0_init(uint32_t baud) {
    lpc_uart_div_t d = {0, 0, 0, 0, 0, 0};
    if (lpc_uart_divisor(CCLK_HZ, baud, &d) != 0) for (;;) {}
    PCONP |= 1u << 3;
    PCLKSEL0 = (PCLKSEL0 & ~(3u << 6)) | (d.pclksel << 6);
    PINSEL0 = (PINSEL0 & ~0xF0u) | 0x50u;      /* P0.2 TXD0, P0.3 RXD0 */
    U0LCR = 0x83;                              /* 8N1, DLAB */
    U0DLL = d.dl & 0xFFu; U0DLM = d.dl >> 8;
    U0FDR = d.divaddval | (d.mulval << 4);
    U0LCR = 0x03;
    U0FCR = 0x07 | (2u << 6);                  /* FIFOs on, RX trigger at 8 bytes */
    U0IER = 1;                                 /* RX data available */
    NVIC_ISER0 = 1u << UART0_IRQn;
}

static void ssp0_init(void) {
    PCONP |= 1u << 21;
    PCLKSEL1 = (PCLKSEL1 & ~(3u << 10)) | (1u << 10);   /* PCLK_SSP0 = CCLK */
    PINSEL0 = (PINSEL0 & ~(3u << 30)) | (2u << 30);     /* P0.15 SCK0 */
    PINSEL1 = (PINSEL1 & ~(3u << 4)) | (2u << 4);       /* P0.18 MOSI0 */
    FIO0DIR |= CS | DC | RST;
    FIO0SET = CS | RST;
    SSP0CPSR = SSP_CPSR;                       /* 100 MHz / 8 = 12.5 MHz (ST7735: >= 66 ns a bit) */
    SSP0CR0 = 7 | (SSP_SCR << 8);              /* 8-bit, SPI mode 0 */
    SSP0CR1 = 2;                               /* enable */
}

static void spi_wait(void) { while (SSP0SR & (1u << 4)) {} }   /* BSY */

static void spi_bytes(const uint8_t *p, size_t n) {
    while (n--) {
        while (!(SSP0SR & (1u << 1))) {}       /* TX FIFO not full */
        SSP0DR = *p++;
        while (SSP0SR & (1u << 2)) (void)SSP0DR;   /* drain RX */
    }
}

static void lcd_cmd(void *ctx, uint8_t cmd) {
    (void)ctx;
    spi_wait();
    FIO0CLR = DC | CS;
    spi_bytes(&cmd, 1);
    spi_wait();
    FIO0SET = DC;
    if (cmd == 0x01 || cmd == 0x11) delay_ms(150);     /* SWRESET / SLPOUT settle */
}

static void lcd_data(void *ctx, const uint8_t *p, size_t n) { (void)ctx; spi_bytes(p, n); }

static void uart_tx(void *ctx, const uint8_t *p, size_t n) {
    (void)ctx;
    while (n--) { while (!(U0LSR & (1u << 5))) {} U0THR = *p++; }
}

int main(void) {
    clock_100mhz();
    STRELOAD = CCLK_HZ / 1000u - 1; STCURR = 0; STCTRL = 7;      /* 1 ms tick */
    uart0_init(921600);
    ssp0_init();
    FIO0CLR = RST; delay_ms(10); FIO0SET = RST; delay_ms(120);
    boot_count = (RSID & 1u) ? 1u : boot_count + 1u;     /* power-on resets the count */
    rj_config_t cfg = {160, 128, 0x60, 0, 0, MAX_PAYLOAD, 8, 0x03};
    rj_port_t port = {lcd_cmd, lcd_data, uart_tx, 0, 0};
    rj_init(&dev, &cfg, &port, packet, sizeof packet, boot_count ^ (STCURR << 16));
    uint8_t chunk[64];
    for (;;) {
        size_t n = 0;
        while (n < sizeof chunk && ring_tail != ring_head) {
            chunk[n++] = ring[ring_tail];
            ring_tail = (ring_tail + 1) % RING;
        }
        if (n) rj_feed(&dev, chunk, n);
    }
}
