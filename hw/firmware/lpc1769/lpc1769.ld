/* LPC1769: 512 KiB flash, 32 KiB local SRAM, 2 x 16 KiB AHB SRAM (receive ring). */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 512K
  RAM   (rwx) : ORIGIN = 0x10000000, LENGTH = 32K
  AHBRAM (rwx): ORIGIN = 0x2007C000, LENGTH = 32K
}
ENTRY(Reset_Handler)
_stack_top = ORIGIN(RAM) + LENGTH(RAM);
SECTIONS
{
  .text : {
    KEEP(*(.vectors))
    *(.text*) *(.rodata*)
    . = ALIGN(4);
    _etext = .;
  } > FLASH
  .data : AT(_etext) {
    _sdata = .; *(.data*); . = ALIGN(4); _edata = .;
  } > RAM
  .bss (NOLOAD) : {
    _sbss = .; *(.bss*) *(COMMON); . = ALIGN(4); _ebss = .;
  } > RAM
  .noinit (NOLOAD) : { *(.noinit*) } > RAM
  .ahb (NOLOAD) : { *(.ahb*) } > AHBRAM
}
