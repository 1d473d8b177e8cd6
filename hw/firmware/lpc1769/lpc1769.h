/* The few LPC1769 registers the firmware uses (UM10360). */
#ifndef LPC1769_H
#define LPC1769_H
#include <stdint.h>
#define REG(a) (*(volatile uint32_t *)(a))

/* system control */
#define SCS        REG(0x400FC1A0)
#define CLKSRCSEL  REG(0x400FC10C)
#define PLL0CON    REG(0x400FC080)
#define PLL0CFG    REG(0x400FC084)
#define PLL0STAT   REG(0x400FC088)
#define PLL0FEED   REG(0x400FC08C)
#define CCLKCFG    REG(0x400FC104)
#define PCLKSEL0   REG(0x400FC1A8)
#define PCLKSEL1   REG(0x400FC1AC)
#define PCONP      REG(0x400FC0C4)
#define FLASHCFG   REG(0x400FC000)
#define RSID       REG(0x400FC180)

/* pins and GPIO port 0 */
#define PINSEL0    REG(0x4002C000)
#define PINSEL1    REG(0x4002C004)
#define FIO0DIR    REG(0x2009C000)
#define FIO0SET    REG(0x2009C018)
#define FIO0CLR    REG(0x2009C01C)

/* UART0 */
#define U0RBR      REG(0x4000C000)
#define U0THR      REG(0x4000C000)
#define U0DLL      REG(0x4000C000)
#define U0DLM      REG(0x4000C004)
#define U0IER      REG(0x4000C004)
#define U0FCR      REG(0x4000C008)
#define U0LCR      REG(0x4000C00C)
#define U0LSR      REG(0x4000C014)
#define U0FDR      REG(0x4000C028)

/* SSP0 */
#define SSP0CR0    REG(0x40088000)
#define SSP0CR1    REG(0x40088004)
#define SSP0DR     REG(0x40088008)
#define SSP0SR     REG(0x4008800C)
#define SSP0CPSR   REG(0x40088010)

/* SysTick and NVIC */
#define STCTRL     REG(0xE000E010)
#define STRELOAD   REG(0xE000E014)
#define STCURR     REG(0xE000E018)
#define NVIC_ISER0 REG(0xE000E100)
#define UART0_IRQn 5
#endif
