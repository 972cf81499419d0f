//! The skyroad C-UTM ground station on QEMU's `mps2-an386` (Cortex-M4F, ARM AN386).
//!
//! The graph is in flash (`include_bytes!`, chosen at build time, see `build.rs`); the
//! supervisor ([`ReferenceSupervisor`]) and the link handler live in statics handed out once.
//! CMSDK APB UART0 (0x4000_4000) receives by interrupt (IRQ 0) into a ring, so bytes that
//! arrive while the supervisor searches are kept; the main loop hands them to the link
//! handler in chunks, and replies queue in a transmit ring that drains whenever the UART can
//! take a byte. The core sleeps (WFI) when there is nothing to do.
//!
//! SysTick runs free on the core clock; with QEMU's `-icount shift=0` one tick is 40
//! instructions, so the link handler's cost figures ([`Command::Cost`]) are instructions.
//!
//! Logs are defmt, over semihosting (feature `semihosting`, the default, for QEMU) or RTT
//! (feature `rtt`, real hardware). A panic or a HardFault logs and ends QEMU with a non-zero
//! status (semihosting exit), so a test never hangs; on hardware (`rtt`) it resets the MCU.
//!
//! [`Command::Cost`]: skyroad_shared::protocol::Command::Cost
#![no_std]
#![no_main]

use core::cell::RefCell;
use core::ptr::{read_volatile, write_volatile};
use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m::interrupt::InterruptNumber;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::{entry, exception, ExceptionFrame};
use critical_section::Mutex;
use heapless::Deque;
use skyroad_firmware::link::{Tx, TxFull};
use skyroad_firmware::{Config, Link, ReferenceSupervisor};
use skyroad_shared::GraphView;
use static_cell::ConstStaticCell;

#[cfg(feature = "rtt")]
use defmt_rtt as _;
#[cfg(all(feature = "semihosting", not(feature = "rtt")))]
use defmt_semihosting as _;

/// The graph in flash.
static GRAPH: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/graph.bin"));

/// The signing key, when provisioned at build time (`SKYROAD_KEY_FILE`).
mod key {
    include!(concat!(env!("OUT_DIR"), "/key.rs"));
}

/// All zero bytes (`Config::UNSET`, empty slots): in `.bss`, not a 244 KiB image in flash;
/// the settings come with `attach_with`.
static SUPERVISOR: ConstStaticCell<ReferenceSupervisor> =
    ConstStaticCell::new(ReferenceSupervisor::new(Config::UNSET));
static LINK: ConstStaticCell<Link> = ConstStaticCell::new(Link::new());
static TX_RING: ConstStaticCell<TxRing> = ConstStaticCell::new(TxRing(Deque::new()));

/// Bytes waiting for the UART: room for several of the largest frames.
const TX_RING_BYTES: usize = 4096;
/// Bytes received and not yet handled: a whole largest frame and then some.
const RX_RING_BYTES: usize = 2048;

/// Filled by the UART0 RX interrupt, emptied by the main loop.
static RX_RING: Mutex<RefCell<Deque<u8, RX_RING_BYTES>>> = Mutex::new(RefCell::new(Deque::new()));
/// Bytes lost because the RX ring was full.
static RX_OVERRUNS: AtomicU32 = AtomicU32::new(0);
/// Interrupts other than UART0 RX taken (none are enabled).
static UNEXPECTED_IRQS: AtomicU32 = AtomicU32::new(0);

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

struct TxRing(Deque<u8, TX_RING_BYTES>);

impl Tx for TxRing {
    fn send(&mut self, frame: &[u8]) -> Result<(), TxFull> {
        if self.0.capacity() - self.0.len() < frame.len() {
            return Err(TxFull);
        }
        for &b in frame {
            // Cannot fail: the room was checked.
            let _ = self.0.push_back(b);
        }
        Ok(())
    }
}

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

    fn tx_ready(&self) -> bool {
        self.read(Self::STATE) & Self::STATE_TX_FULL == 0
    }
}

/// A wrapping instruction counter from the free-running 24-bit SysTick.
struct Clock {
    last: u32,
    ticks: u32,
}

impl Clock {
    fn now(&mut self) -> u32 {
        let cur = cortex_m::peripheral::SYST::get_current();
        // SysTick counts down from 0xff_ffff.
        let elapsed = self.last.wrapping_sub(cur) & 0x00ff_ffff;
        self.last = cur;
        self.ticks = self.ticks.wrapping_add(elapsed);
        self.ticks.wrapping_mul(INSTRUCTIONS_PER_TICK)
    }
}

/// Where the machine leaves this boot's random seed (`memory.x`, `BOOTSEED`).
const BOOT_SEED: usize = 0x203f_fff0;

/// This boot's identifier: the seed the machine wrote before reset (QEMU's loader device,
/// from the host's random numbers). An emulator started without one leaves the RAM zeroed:
/// then the hosts still see the restart (the device answers `NoSession` and says `fresh`).
fn boot_id() -> u32 {
    // SAFETY: a word-aligned address inside the RAM region `memory.x` reserves for it,
    // outside every section and the stack; reading it has no side effect.
    unsafe { core::ptr::read_volatile(BOOT_SEED as *const u32) }
}

/// Bytes below the stack pointer after start-up painted with [`PAINT`]: more than the stack's
/// budget (the QEMU tests hold the peak under 32 KiB), so a peak below it is measured exactly;
/// a deeper one reads as all of it.
const STACK_PAINT: u32 = 64 * 1024;
/// The word the unused stack holds.
const PAINT: u32 = 0x5ca1_ab1e;
/// The lowest painted address (0: nothing painted).
static PAINT_BOTTOM: AtomicU32 = AtomicU32::new(0);

extern "C" {
    /// The top of the stack (cortex-m-rt's linker script: the end of RAM).
    static _stack_start: u32;
    /// Its lowest possible address: the end of `.bss` and `.uninit`.
    static _stack_end: u32;
}

/// Paints the stack below this function's own frame, down to [`STACK_PAINT`] under it or
/// the end of the static RAM, whichever is higher.
#[inline(never)]
fn paint_stack() {
    let sp = cortex_m::register::msp::read();
    let floor = core::ptr::addr_of!(_stack_end) as u32;
    let bottom = (sp.saturating_sub(STACK_PAINT).max(floor) + 3) & !3;
    let end = sp.saturating_sub(64) & !3;
    let mut a = bottom;
    while a < end {
        // SAFETY: a word between the end of the statics and 64 bytes below this function's
        // stack pointer: stack no frame uses yet, and nothing else owns it.
        unsafe { write_volatile(a as *mut u32, PAINT) };
        a += 4;
    }
    PAINT_BOTTOM.store(bottom, Ordering::Relaxed);
}

/// Bytes of stack used at most since start-up: from the top down to the lowest word no
/// longer [`PAINT`] (`Status`'s `stack_peak`).
fn stack_peak() -> u32 {
    let bottom = PAINT_BOTTOM.load(Ordering::Relaxed);
    if bottom == 0 {
        return 0;
    }
    let top = core::ptr::addr_of!(_stack_start) as u32;
    let mut a = bottom;
    // SAFETY: reads of words of the painted range, RAM below the stack's top.
    while a < top && unsafe { read_volatile(a as *const u32) } == PAINT {
        a += 4;
    }
    top - a
}

#[entry]
fn main() -> ! {
    let mut cp = cortex_m::Peripherals::take().unwrap_or_else(|| fail("peripherals taken"));
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(0x00ff_ffff);
    cp.SYST.clear_current();
    cp.SYST.enable_counter();

    let g = match GraphView::from_bytes(GRAPH) {
        Ok(g) => g,
        Err(e) => fail_with("graph in flash is invalid", e),
    };
    let sup = SUPERVISOR
        .try_take()
        .unwrap_or_else(|| fail("supervisor taken twice"));
    // The time model and the reservation policy are build choices (features `physical` and
    // `time-windows`); the hello tells the host. The windows' settings are `bench policy`'s.
    let config = Config {
        motion: if cfg!(feature = "physical") {
            skyroad_firmware::motion::Motion::Physical
        } else {
            skyroad_firmware::motion::Motion::Paper
        },
        reservation: if cfg!(feature = "time-windows") {
            skyroad_firmware::Reservation::TimeWindows {
                tick_ms: 100,
                headway_ticks: 10,
            }
        } else {
            skyroad_firmware::Reservation::WholePath
        },
        ..Config::DEFAULT
    };
    if let Err(e) = sup.attach_with(&g, config) {
        fail_with("graph does not fit the supervisor", e);
    }
    let link = LINK.try_take().unwrap_or_else(|| fail("link taken twice"));
    // Set at run time, so the link stays in .bss (a key in the static would put all of it
    // in flash).
    link.set_key(key::KEY.map(skyroad_shared::sign::Key::new));
    let boot = boot_id();
    link.set_boot(boot);
    link.set_stack_probe(stack_peak);
    defmt::info!("boot {=u32:#010x}", boot);
    let tx = TX_RING
        .try_take()
        .unwrap_or_else(|| fail("transmit ring taken twice"));
    defmt::info!(
        "skyroad ground station: graph crc {=u32:#010x}, {=u32} segments, {=u32} edges; RAM: supervisor {=usize} B, link {=usize} B; flash: graph {=usize} B",
        g.header().crc,
        g.segment_count(),
        g.edge_count(),
        ReferenceSupervisor::BYTES,
        <Link>::BYTES,
        GRAPH.len()
    );
    // Painted once start-up is over: the peak is the main loop's, the stack a command can
    // take. (Start-up has a frame of its own that this does not see: `attach_with`
    // switching the supervisor's work area to reservations in time builds it on the stack,
    // about 250 KB; README, "No panic path, and the stack".)
    paint_stack();
    let uart = Uart::uart0();
    uart.enable();
    // SAFETY: the handler (`DefaultHandler` below) only touches the RX ring under a critical
    // section and the UART's RX registers, which the main loop does not read.
    unsafe { cortex_m::peripheral::NVIC::unmask(Uart0Rx) };
    let mut clock = Clock {
        last: cortex_m::peripheral::SYST::get_current(),
        ticks: 0,
    };
    let mut chunk = [0u8; 64];
    let (mut overruns, mut unexpected) = (0, 0);
    loop {
        let lost = RX_OVERRUNS.load(Ordering::Relaxed);
        if lost != overruns {
            defmt::warn!("RX ring full: {=u32} bytes lost so far", lost);
            overruns = lost;
        }
        let odd = UNEXPECTED_IRQS.load(Ordering::Relaxed);
        if odd != unexpected {
            defmt::warn!("{=u32} unexpected interrupts so far", odd);
            unexpected = odd;
        }
        // No panic path after start-up (scripts/check-no-panic): the ring's `RefCell` is
        // only ever borrowed inside a critical section on this one core, so `try_` borrows
        // cannot fail, and the chunk is filled through iterators.
        let n = critical_section::with(|cs| {
            let Ok(mut rx) = RX_RING.borrow(cs).try_borrow_mut() else {
                return 0;
            };
            let mut n = 0;
            for (slot, b) in chunk.iter_mut().zip(core::iter::from_fn(|| rx.pop_front())) {
                *slot = b;
                n += 1;
            }
            n
        });
        if let Some(bytes) = chunk.get(..n).filter(|b| !b.is_empty()) {
            link.receive_timed(sup, &g, bytes, tx, &mut || clock.now());
        }
        while uart.tx_ready() {
            match tx.0.pop_front() {
                Some(b) => uart.write(Uart::DATA, u32::from(b)),
                None => break,
            }
        }
        // Sleep until the next byte, unless there is work: with interrupts masked, so a byte
        // that arrives between the check and the WFI still wakes it.
        cortex_m::interrupt::disable();
        let idle = tx.0.is_empty()
            && critical_section::with(|cs| {
                RX_RING
                    .borrow(cs)
                    .try_borrow()
                    .is_ok_and(|rx| rx.is_empty())
            });
        if idle {
            cortex_m::asm::wfi();
        }
        // SAFETY: re-enables what was disabled just above; nothing here relies on it staying off.
        unsafe { cortex_m::interrupt::enable() };
    }
}

/// External interrupts: UART0 RX moves every received byte into the RX ring.
#[exception]
unsafe fn DefaultHandler(irqn: i16) {
    if irqn != 0 {
        // Counted, and logged by the main loop: only one context logs, so the logger's own
        // re-entrancy panic cannot be reached (scripts/check-no-panic).
        UNEXPECTED_IRQS.fetch_add(1, Ordering::Relaxed);
        return;
    }
    let uart = Uart::uart0();
    uart.write(Uart::INTCLEAR, Uart::INT_RX);
    critical_section::with(|cs| {
        let Ok(mut rx) = RX_RING.borrow(cs).try_borrow_mut() else {
            return;
        };
        while let Some(b) = uart.rx_byte() {
            if rx.push_back(b).is_err() {
                RX_OVERRUNS.fetch_add(1, Ordering::Relaxed);
            }
        }
    });
}

fn fail(what: &str) -> ! {
    defmt::error!("fatal: {=str}", what);
    stop()
}

fn fail_with(what: &str, e: impl defmt::Format) -> ! {
    defmt::error!("fatal: {=str}: {}", what, e);
    stop()
}

/// Ends the run: QEMU exits non-zero (semihosting); real hardware resets.
fn stop() -> ! {
    #[cfg(not(feature = "rtt"))]
    cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_FAILURE);
    cortex_m::peripheral::SCB::sys_reset()
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    defmt::error!("panic: {}", defmt::Display2Format(info));
    stop()
}

#[exception]
unsafe fn HardFault(ef: &ExceptionFrame) -> ! {
    defmt::error!("HardFault at pc {=u32:#010x}", ef.pc());
    stop()
}
