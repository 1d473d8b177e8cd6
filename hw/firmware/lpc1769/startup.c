/* LPC1769 vector table and reset handler: copy .data, zero .bss, call main. */
#include <stdint.h>

extern uint32_t _etext, _sdata, _edata, _sbss, _ebss, _stack_top;
int main(void);
void Reset_Handler(void);
void UART0_IRQHandler(void);
void SysTick_Handler(void);

static void Default_Handler(void) { for (;;) {} }

/* vector 7 (reserved) holds the boot checksum: tools/lpc_checksum.py writes it into the .bin */
__attribute__((section(".vectors"), used))
static void (*const vectors[16 + 35])(void) = {
    (void (*)(void))(&_stack_top), Reset_Handler,
    Default_Handler, Default_Handler, Default_Handler, Default_Handler, Default_Handler,
    0, 0, 0, 0, Default_Handler, Default_Handler, 0, Default_Handler, SysTick_Handler,
    [16 + 5] = UART0_IRQHandler,
};

void Reset_Handler(void) {
    uint32_t *src = &_etext, *dst = &_sdata;
    while (dst < &_edata) *dst++ = *src++;
    for (dst = &_sbss; dst < &_ebss;) *dst++ = 0;
    main();
    for (;;) {}
}
