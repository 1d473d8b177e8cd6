/* LPC1769 clock plan and UART divisor search (UM10360 ch. 4 and ch. 14.4.12).
 * Pure arithmetic, no registers: main.c uses it, and tests/hw/test_hw_firmware.py
 * compiles it on the host to check every value against the manual's limits. */
#ifndef LPC1769_CLOCKS_H
#define LPC1769_CLOCKS_H
#include <stdint.h>

#define XTAL_HZ      12000000u
#define PLL0_M       25u          /* PLL0CFG MSEL = M - 1 */
#define PLL0_N       2u           /* PLL0CFG NSEL = N - 1 */
#define FCCO_HZ      (2u * PLL0_M * (XTAL_HZ / PLL0_N))   /* 300 MHz: UM10360 4.5.10, 275..550 MHz */
#define CCLK_DIV     3u           /* CCLKCFG = CCLK_DIV - 1 */
#define CCLK_HZ      (FCCO_HZ / CCLK_DIV)                 /* 100 MHz */
#define FLASHTIM     4u           /* FLASHCFG[15:12]: 5 CPU clocks, up to 100 MHz (UM10360 5.4) */
#define SSP_PCLK_DIV 1u           /* PCLKSEL1 PCLK_SSP0 = CCLK */
#define SSP_CPSR     8u           /* even, 2..254 */
#define SSP_SCR      0u
#define SSP_HZ       (CCLK_HZ / SSP_PCLK_DIV / (SSP_CPSR * (SSP_SCR + 1u)))   /* 12.5 MHz */

typedef struct {
    uint32_t pclk_div;            /* 1, 2, 4 or 8: PCLK = CCLK / pclk_div */
    uint32_t pclksel;             /* the 2-bit PCLKSEL code for that divider */
    uint32_t dl;                  /* DLM:DLL */
    uint32_t divaddval, mulval;   /* U0FDR */
    uint32_t baud_x100;           /* the rate these values give, in 1/100 baud */
} lpc_uart_div_t;

/* The divisor and fractional values with the smallest error for `baud`, over every PCLK
 * divider, under UM10360's constraints: 1 <= MULVAL <= 15, 0 <= DIVADDVAL < MULVAL,
 * 1 <= DL <= 65535, and DL >= 3 when DIVADDVAL > 0 and DLM = 0.  Returns 0, or -1 if
 * nothing is within 1 %. */
static inline int lpc_uart_divisor(uint32_t cclk, uint32_t baud, lpc_uart_div_t *out) {
    static const uint32_t divs[4] = {1, 2, 4, 8}, sel[4] = {1, 2, 0, 3};
    uint64_t best_err = UINT64_MAX;
    for (int k = 0; k < 4; k++) {
        uint64_t pclk = cclk / divs[k];
        for (uint32_t mul = 1; mul <= 15; mul++) {
            for (uint32_t add = 0; add < mul; add++) {
                /* DL = pclk * mul / (16 * baud * (mul + add)), rounded */
                uint64_t den = 16ull * baud * (mul + add);
                uint64_t dl = (pclk * mul + den / 2) / den;
                if (dl < 1 || dl > 65535 || (add > 0 && dl < 3)) continue;
                uint64_t got = pclk * mul * 100 / (16ull * dl * (mul + add));   /* baud x 100 */
                uint64_t want = (uint64_t)baud * 100;
                uint64_t err = got > want ? got - want : want - got;
                if (err < best_err) {
                    best_err = err;
                    out->pclk_div = divs[k]; out->pclksel = sel[k]; out->dl = (uint32_t)dl;
                    out->divaddval = add; out->mulval = mul; out->baud_x100 = (uint32_t)got;
                }
            }
        }
    }
    return best_err * 100 <= (uint64_t)baud * 100 ? 0 : -1;   /* error <= 1 % */
}
#endif
