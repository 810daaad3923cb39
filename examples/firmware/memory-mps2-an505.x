/* QEMU's mps2-an505 (Cortex-M33), whose core starts in the secure state: the secure aliases
   of 4 MiB of code SSRAM at 0x10000000 (where the reset vector table is) and of the
   two 2 MiB data SSRAMs at 0x38000000 (contiguous; the stack starts at their top). */
MEMORY
{
  FLASH : ORIGIN = 0x10000000, LENGTH = 4M
  RAM   : ORIGIN = 0x38000000, LENGTH = 4M
}
