/* QEMU mps2-an386 (ARM AN386: Cortex-M4 on MPS2): ZBT SSRAM1, 4 MiB at 0, holds the code and
   the embedded graph; ZBT SSRAM2/3, 4 MiB at 0x2000_0000, is the RAM. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
