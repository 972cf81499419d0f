/* QEMU mps2-an386 (ARM AN386: Cortex-M4 on MPS2): ZBT SSRAM1, 4 MiB at 0, holds the code and
   the embedded graph; ZBT SSRAM2/3, 4 MiB at 0x2000_0000, is the RAM. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M - 16
  /* The last 16 bytes of RAM, outside anything the start-up code zeroes or the stack uses:
     the word at 0x203ffff0 is this boot's random seed, written there by the machine before
     reset (QEMU: -device loader,addr=0x203ffff0,data=N,data-len=4, N random and non-zero;
     host-tools' QEMU link does it), and the three words after it count warm resets
     (src/main.rs, boot_id). Without a seed the board has no boot id. */
  BOOTSEED : ORIGIN = 0x203ffff0, LENGTH = 16
}
