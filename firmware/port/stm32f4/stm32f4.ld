/* STM32F405/407: 1 MiB flash at 0x08000000, 112 + 16 KiB SRAM at 0x20000000.
 * Flash layout: vector table, image header at FW_IMAGE_HEADER_OFFSET (0x200), code and data;
 * the last 128 KiB sector (11) holds the non-volatile settings and is never part of the image.
 * RAM: .noinit (survives a software reset: the bootloader request word), .data, .bss, stack. */
ENTRY(Reset_Handler)

MEMORY
{
    FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 896K
    NVSET (r)   : ORIGIN = 0x080E0000, LENGTH = 128K
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}

_stack_size = 8K;

SECTIONS
{
    .isr_vector ORIGIN(FLASH) :
    {
        KEEP(*(.isr_vector))
    } > FLASH

    .image_header ORIGIN(FLASH) + 0x200 :
    {
        _image_header_start = .;
        KEEP(*(.image_header))
        ASSERT(. - _image_header_start == 64, "image header must be 64 bytes");
    } > FLASH

    .text :
    {
        *(.text .text.*)
        *(.rodata .rodata.*)
        . = ALIGN(4);
    } > FLASH

    .ARM.exidx :
    {
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    } > FLASH

    .noinit (NOLOAD) :
    {
        . = ALIGN(4);
        *(.noinit .noinit.*)
        . = ALIGN(4);
    } > RAM

    .data :
    {
        . = ALIGN(4);
        _sdata = .;
        *(.ramfunc .ramfunc.*)
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > RAM AT > FLASH
    _sidata = LOADADDR(.data);

    .bss (NOLOAD) :
    {
        . = ALIGN(4);
        _sbss = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > RAM

    .stack (NOLOAD) :
    {
        . = ALIGN(8);
        . = . + _stack_size;
        _estack = .;
    } > RAM

    /* End of the image in flash: what the .bin holds. */
    _image_end = LOADADDR(.data) + SIZEOF(.data);
    _nv_start = ORIGIN(NVSET);
    _nv_size = LENGTH(NVSET);

}
