/* QEMU's mps2-an386 (ARM AN386, Cortex-M4F): ZBT SSRAM1 at 0 holds the image (QEMU loads
   the ELF there; on the FPGA board it is the code memory), ZBT SSRAM2&3 at 0x2000_0000 the
   data and the stack. An STM32 port replaces this file with its flash and SRAM. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}

/* The processor-in-the-loop recording: read-only input, kept out of the flash figure
   (tests/pil/run.sh measures .text + .rodata + .data without it). */
SECTIONS
{
  .pil_input : ALIGN(4)
  {
    KEEP(*(.pil_input .pil_input.*));
  } > FLASH
} INSERT AFTER .rodata;
