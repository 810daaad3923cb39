/* QEMU's mps2-an500: 4 MiB of code memory at 0, 4 MiB of SRAM at 0x20000000 (the stack
   starts at its top). A board uses memory-stm32h743.x (the `board` feature). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
