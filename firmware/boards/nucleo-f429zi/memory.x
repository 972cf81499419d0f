/* STM32F429ZI (RM0090): 2 MiB of flash at 0x0800_0000 hold the code and the embedded graph;
   SRAM1, SRAM2 and SRAM3 (112 + 16 + 64 KiB) are one contiguous 192 KiB at 0x2000_0000 and
   hold every static (the supervisor sized to its graph, the link handler, the rings); the
   64 KiB of core-coupled memory at 0x1000_0000, which only the core reaches (no DMA, which
   this firmware does not use), hold the stack. */
MEMORY
{
  FLASH  : ORIGIN = 0x08000000, LENGTH = 2048K
  RAM    : ORIGIN = 0x20000000, LENGTH = 192K
  CCMRAM : ORIGIN = 0x10000000, LENGTH = 64K
}

/* The stack at the top of the CCM, growing down to its start (the painted range the
   firmware measures its high-water mark in: skyroad-board's paint_stack). */
_stack_start = ORIGIN(CCMRAM) + LENGTH(CCMRAM);
_stack_end = ORIGIN(CCMRAM);
