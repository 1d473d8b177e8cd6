/* QEMU lm3s6965evb vector table and reset handler: paint the stack, copy .data,
 * zero .bss, call main. */
#include <stdint.h>

#include "board.h"

extern uint32_t _etext, _sdata, _edata, _sbss, _ebss, _stack_bottom, _stack_top;
int main(void);
void Reset_Handler(void);
void UART0_IRQHandler(void);

static void Default_Handler(void) { for (;;) {} }

__attribute__((section(".vectors"), used))
static void (*const vectors[16 + 6])(void) = {
    (void (*)(void))(&_stack_top), Reset_Handler,
    Default_Handler, Default_Handler, Default_Handler, Default_Handler, Default_Handler,
    0, 0, 0, 0, Default_Handler, Default_Handler, 0, Default_Handler, Default_Handler,
    [16 + 5] = UART0_IRQHandler,
};

__attribute__((naked, noreturn)) void Reset_Handler(void) {
    /* no stack use until the paint is done: the loop runs in registers */
    __asm__ volatile(
        "ldr r0, =_stack_bottom\n"
        "ldr r1, =_stack_top\n"
        "ldr r2, =0xC5C5C5C5\n"
        "1: cmp r0, r1\n"
        "bhs 2f\n"
        "str r2, [r0], #4\n"
        "b 1b\n"
        "2: ldr r0, =_stack_top\n"
        "mov sp, r0\n"
        "b reset_c\n"
        ".ltorg\n");
}

__attribute__((noreturn, used)) void reset_c(void) {
    uint32_t *src = &_etext, *dst = &_sdata;
    while (dst < &_edata) *dst++ = *src++;
    for (dst = &_sbss; dst < &_ebss;) *dst++ = 0;
    main();
    for (;;) {}
}
