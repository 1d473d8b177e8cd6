/* QEMU lm3s6965evb: 256 KiB flash, 64 KiB SRAM.  The info block (board.h) is the first
 * word of SRAM, so the host finds it without a symbol table; the stack is a fixed
 * region that the reset handler paints, for the high-water mark; .noinit survives a
 * reset (QEMU's system_reset reloads only the image's loadable sections). */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 256K
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 64K
}
ENTRY(Reset_Handler)
STACK_SIZE = 8K;
SECTIONS
{
  .text : {
    KEEP(*(.vectors))
    *(.text*) *(.rodata*)
    . = ALIGN(4);
    _etext = .;
  } > FLASH
  .data : AT(_etext) {
    _sdata = .; KEEP(*(.rjinfo)) *(.data*); . = ALIGN(4); _edata = .;
  } > RAM
  .bss (NOLOAD) : {
    _sbss = .; *(.bss*) *(COMMON); . = ALIGN(4); _ebss = .;
  } > RAM
  .noinit (NOLOAD) : { *(.noinit*) } > RAM
  .stack (NOLOAD) : {
    . = ALIGN(8); _stack_bottom = .; . += STACK_SIZE; _stack_top = .;
  } > RAM
}
