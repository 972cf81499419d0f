//! The skyroad C-UTM ground station on QEMU's `mps2-an386` (Cortex-M4F, ARM AN386).
//!
//! The graph is in flash (`include_bytes!`, chosen at build time, see `../common/build.rs`);
//! the supervisor (its capacities sized to the graph at build time:
//! `capacity::BoardSupervisor`) and the link handler live in statics handed out once.
//! Everything but this board's pins, clocks and drivers is `skyroad-board`'s (`../common`):
//! the start-up, the main loop and the receive ring. CMSDK APB UART0 (0x4000_4000) receives
//! by interrupt (IRQ 0) into that ring, so bytes that arrive while the supervisor searches
//! are kept; replies queue in a transmit ring that drains whenever the UART can take a byte.
//! The core sleeps (WFI) when there is nothing to do.
//!
//! SysTick runs free on the core clock; with QEMU's `-icount shift=0` one tick is 40
//! instructions, so the link handler's cost figures ([`Command::Cost`]) are instructions.
//! QEMU's board has no watchdog this firmware feeds (the Nucleo-F429ZI board's does).
//!
//! Logs are defmt, over semihosting (feature `semihosting`, the default, for QEMU) or RTT
//! (feature `rtt`, real hardware). A panic or a HardFault logs and ends QEMU with a non-zero
//! status (semihosting exit), so a test never hangs; on hardware (`rtt`) it resets the MCU.
//!
//! [`Command::Cost`]: skyroad_shared::protocol::Command::Cost
#![no_std]
#![no_main]

use core::ptr::{read_volatile, write_volatile};

use cortex_m::interrupt::InterruptNumber;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::{entry, exception};
use skyroad_board::{fail, Board};

#[cfg(feature = "rtt")]
use defmt_rtt as _;
#[cfg(all(feature = "semihosting", not(feature = "rtt")))]
use defmt_semihosting as _;

skyroad_board::board!(stop);

/// UART0's receive interrupt on mps2-an386 (QEMU `hw/arm/mps2.c`: RX 0, TX 1).
#[derive(Clone, Copy)]
struct Uart0Rx;

// SAFETY: 0 is a valid external interrupt number of this device.
unsafe impl InterruptNumber for Uart0Rx {
    fn number(self) -> u16 {
        0
    }
}

/// Instructions per SysTick tick under `-icount shift=0` (25 MHz SysTick, 1 GHz virtual).
const INSTRUCTIONS_PER_TICK: u32 = 40;

/// CMSDK APB UART (ARM DDI 0479).
struct Uart {
    base: usize,
}

impl Uart {
    const DATA: usize = 0x00;
    const STATE: usize = 0x04;
    const CTRL: usize = 0x08;
    const INTCLEAR: usize = 0x0c;
    const BAUDDIV: usize = 0x10;
    const STATE_TX_FULL: u32 = 1 << 0;
    const STATE_RX_FULL: u32 = 1 << 1;
    const CTRL_TX_EN: u32 = 1 << 0;
    const CTRL_RX_EN: u32 = 1 << 1;
    const CTRL_RX_INT_EN: u32 = 1 << 3;
    const INT_RX: u32 = 1 << 1;

    const fn uart0() -> Self {
        Self { base: 0x4000_4000 }
    }

    /// 115200 baud from the 25 MHz peripheral clock, RX interrupt on.
    fn enable(&self) {
        self.write(Self::BAUDDIV, 25_000_000 / 115_200);
        self.write(
            Self::CTRL,
            Self::CTRL_TX_EN | Self::CTRL_RX_EN | Self::CTRL_RX_INT_EN,
        );
    }

    fn read(&self, off: usize) -> u32 {
        // SAFETY: a register of the UART0 block, a valid MMIO address on this board.
        unsafe { read_volatile((self.base + off) as *const u32) }
    }

    fn write(&self, off: usize, v: u32) {
        // SAFETY: as above.
        unsafe { write_volatile((self.base + off) as *mut u32, v) }
    }

    fn rx_byte(&self) -> Option<u8> {
        (self.read(Self::STATE) & Self::STATE_RX_FULL != 0).then(|| self.read(Self::DATA) as u8)
    }
}

/// This board for the main loop: UART0's transmit side and an instruction counter from the
/// free-running 24-bit SysTick.
struct Mps2 {
    uart: Uart,
    last: u32,
    ticks: u32,
}

impl Board for Mps2 {
    fn try_tx(&mut self, b: u8) -> bool {
        let ready = self.uart.read(Uart::STATE) & Uart::STATE_TX_FULL == 0;
        if ready {
            self.uart.write(Uart::DATA, u32::from(b));
        }
        ready
    }

    fn now(&mut self) -> u32 {
        let cur = cortex_m::peripheral::SYST::get_current();
        // SysTick counts down from 0xff_ffff.
        let elapsed = self.last.wrapping_sub(cur) & 0x00ff_ffff;
        self.last = cur;
        self.ticks = self.ticks.wrapping_add(elapsed);
        self.ticks.wrapping_mul(INSTRUCTIONS_PER_TICK)
    }
}

/// Where the machine leaves this boot's random seed (`memory.x`, `BOOTSEED`), then the three
/// words of the warm-reset counter ([`skyroad_firmware::boot::next_reset_count`]).
const BOOT_SEED: usize = 0x203f_fff0;

/// This boot's identifier: a hash of the seed the machine wrote before reset (QEMU's loader
/// device, from the host's random numbers: `-device loader,addr=0x203ffff0,data=N,data-len=4`)
/// and the count of warm resets since (the loader writes the same seed again at each system
/// reset; the count, in RAM nothing zeroes, makes each reset's identifier new). `None` when
/// the RAM holds no seed (an emulator started without one): a signed build then refuses
/// signed commands.
fn boot_id() -> Option<u32> {
    let word = |i: usize| (BOOT_SEED + 4 * i) as *mut u32;
    // SAFETY: word-aligned addresses inside the RAM region `memory.x` reserves for them,
    // outside every section and the stack; nothing else reads or writes them.
    let (seed, kept) = unsafe {
        (
            core::ptr::read_volatile(word(0)),
            [1, 2, 3].map(|i| core::ptr::read_volatile(word(i))),
        )
    };
    let (resets, keep) = skyroad_firmware::boot::next_reset_count(kept);
    for (i, w) in keep.into_iter().enumerate() {
        // SAFETY: as above.
        unsafe { core::ptr::write_volatile(word(i + 1), w) };
    }
    skyroad_firmware::boot::from_seed(seed, resets)
}

extern "C" {
    /// The lowest address the stack may reach: the end of `.bss` and `.uninit`
    /// (cortex-m-rt's linker script).
    static _stack_end: u32;
}

#[entry]
fn main() -> ! {
    let mut cp = cortex_m::Peripherals::take().unwrap_or_else(|| fail("peripherals taken", stop));
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(0x00ff_ffff);
    cp.SYST.clear_current();
    cp.SYST.enable_counter();

    // Painted before start-up: the peak covers the graph's check and attach as well as the
    // main loop (a command's stack), and start-up's own is logged.
    skyroad_board::paint_stack(core::ptr::addr_of!(_stack_end) as u32);
    let (sup, g, link, tx) = start_up(boot_id());
    defmt::info!("start-up stack: {=u32} B", skyroad_board::stack_peak());
    let uart = Uart::uart0();
    uart.enable();
    // SAFETY: the handler (`DefaultHandler` below) only touches the RX ring under a critical
    // section and the UART's RX registers, which the main loop does not read.
    unsafe { cortex_m::peripheral::NVIC::unmask(Uart0Rx) };
    let mut board = Mps2 {
        uart,
        last: cortex_m::peripheral::SYST::get_current(),
        ticks: 0,
    };
    skyroad_board::run(&mut board, sup, &g, link, tx)
}

/// External interrupts: UART0 RX moves every received byte into the RX ring.
#[exception]
unsafe fn DefaultHandler(irqn: i16) {
    if irqn != 0 {
        skyroad_board::unexpected_interrupt();
        return;
    }
    let uart = Uart::uart0();
    uart.write(Uart::INTCLEAR, Uart::INT_RX);
    skyroad_board::rx_interrupt(|| uart.rx_byte());
}

/// Ends the run: QEMU exits non-zero (semihosting); real hardware resets.
fn stop() -> ! {
    #[cfg(not(feature = "rtt"))]
    cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_FAILURE);
    cortex_m::peripheral::SCB::sys_reset()
}
