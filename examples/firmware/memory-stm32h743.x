/* STM32H743 (Cortex-M7, 480 MHz): 2 MiB of flash, 128 KiB of DTCM (zero-wait-state RAM for
   the controller, the workspace and the stack). Adjust for another part. */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 2M
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
