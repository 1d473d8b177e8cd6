/* The few LM3S6965 / Cortex-M3 registers the QEMU board layer uses (QEMU lm3s6965evb). */
#ifndef LM3S6965_H
#define LM3S6965_H
#include <stdint.h>
#define REG(a) (*(volatile uint32_t *)(a))

#define RCC        REG(0x400FE060)   /* bits 26:23 SYSDIV: QEMU's system clock is 200 MHz / (SYSDIV + 1) */
#define RCGC1      REG(0x400FE104)   /* run-mode clock gating: bit 0 UART0, bit 1 UART1 */

/* PL011 UARTs: UART0 0x4000C000 (IRQ 5), UART1 0x4000D000 (IRQ 6) */
#define UART0      0x4000C000u
#define UART1      0x4000D000u
#define UDR(u)     REG((u) + 0x00)
#define UFR(u)     REG((u) + 0x18)   /* bit 4 RXFE, bit 5 TXFF */
#define UIBRD(u)   REG((u) + 0x24)
#define UFBRD(u)   REG((u) + 0x28)
#define ULCRH(u)   REG((u) + 0x2C)   /* 0x70: 8 bits, FIFOs on */
#define UCR(u)     REG((u) + 0x30)   /* 0x301: RXE, TXE, UARTEN */
#define UIMSC(u)   REG((u) + 0x38)   /* bit 4 RX, bit 6 RX timeout */
#define UICR(u)    REG((u) + 0x44)
#define FR_RXFE    (1u << 4)
#define FR_TXFF    (1u << 5)
#define IM_RX      ((1u << 4) | (1u << 6))

/* SysTick and NVIC */
#define STCTRL     REG(0xE000E010)
#define STRELOAD   REG(0xE000E014)
#define STCURR     REG(0xE000E018)
#define NVIC_ISER0 REG(0xE000E100)
#define UART0_IRQn 5
#endif
