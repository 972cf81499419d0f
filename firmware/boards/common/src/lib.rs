//! What every skyroad ground-station board shares: the start-up after the clocks and pins
//! (the graph attached, the link's key, boot id and stack probe), the main loop (received
//! bytes to the link handler, replies out of the transmit ring, the watchdog fed, the core
//! asleep when there is nothing to do), the receive ring its UART interrupt fills, and the
//! stack's paint and high-water mark. A board package adds only its pins, clocks and
//! drivers behind [`Board`], and its `memory.x`; `build.rs` here is every board's build
//! script (the graph, the signing key and the supervisor's capacities).
//!
//! The time model and the reservation policy are build choices (features `physical` and
//! `time-windows`, which each board forwards); the hello tells the host.
#![no_std]
#![deny(missing_docs)]

use core::cell::RefCell;
use core::ptr::{read_volatile, write_volatile};
use core::sync::atomic::{AtomicU32, Ordering};

use critical_section::Mutex;
use heapless::Deque;
use skyroad_firmware::link::Station;
use skyroad_firmware::link::{Tx, TxFull};
use skyroad_firmware::{Config, Link};
use skyroad_shared::GraphView;

pub use skyroad_firmware;
pub use skyroad_shared;
pub use static_cell;

/// What every board's `main.rs` declares the same way, from what the build script wrote into
/// its `OUT_DIR`: `GRAPH` (the graph in flash), `capacity::BoardSupervisor` (the supervisor
/// sized at build time), `key::KEY` (the signing key, when provisioned), the statics handed
/// out once (`SUPERVISOR`, all zero bytes, in `.bss`; `LINK`; `TX_RING`), and the panic and
/// HardFault handlers, which log and call the board's `stop`; and `start_up(boot)`, which
/// takes the statics and runs [`start`] on them (`boot`: this boot's identifier, `None`
/// when the board has none it can vouch for).
#[macro_export]
macro_rules! board {
    ($stop:ident) => {
        /// The graph in flash (`SKYROAD_GRAPH` at build time).
        static GRAPH: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/graph.bin"));

        /// The supervisor's capacities, chosen at build time (`../common/build.rs`): the
        /// graph's segments, and flights, path length and queue from the build settings.
        mod capacity {
            include!(concat!(env!("OUT_DIR"), "/capacity.rs"));
        }

        /// The signing key, when provisioned at build time (`SKYROAD_KEY_FILE`).
        mod key {
            include!(concat!(env!("OUT_DIR"), "/key.rs"));
        }

        /// All zero bytes (`Config::UNSET`, empty slots): in `.bss`, not an image of its size
        /// in flash; the settings come with `attach_with`.
        static SUPERVISOR: $crate::static_cell::ConstStaticCell<capacity::BoardSupervisor> =
            $crate::static_cell::ConstStaticCell::new(capacity::BoardSupervisor::new(
                $crate::skyroad_firmware::Config::UNSET,
            ));
        static LINK: $crate::static_cell::ConstStaticCell<$crate::skyroad_firmware::Link> =
            $crate::static_cell::ConstStaticCell::new($crate::skyroad_firmware::Link::new());
        static TX_RING: $crate::static_cell::ConstStaticCell<$crate::TxRing> =
            $crate::static_cell::ConstStaticCell::new($crate::TxRing::new());

        /// The statics, each taken once, and the shared start-up on them
        /// ([`skyroad_board::start`](crate::start)): the graph attached, the link given the
        /// key, `boot` and the stack probe.
        fn start_up(
            boot: Option<u32>,
        ) -> (
            &'static mut capacity::BoardSupervisor,
            $crate::skyroad_shared::GraphView<'static>,
            &'static mut $crate::skyroad_firmware::Link,
            &'static mut $crate::TxRing,
        ) {
            let sup = SUPERVISOR
                .try_take()
                .unwrap_or_else(|| $crate::fail("supervisor taken twice", $stop));
            let link = LINK
                .try_take()
                .unwrap_or_else(|| $crate::fail("link taken twice", $stop));
            let tx = TX_RING
                .try_take()
                .unwrap_or_else(|| $crate::fail("transmit ring taken twice", $stop));
            let g = $crate::start(GRAPH, sup, link, key::KEY, boot, $stop);
            (sup, g, link, tx)
        }

        #[panic_handler]
        fn panic(info: &core::panic::PanicInfo) -> ! {
            defmt::error!("panic: {}", defmt::Display2Format(info));
            $stop()
        }

        #[cortex_m_rt::exception]
        unsafe fn HardFault(ef: &cortex_m_rt::ExceptionFrame) -> ! {
            defmt::error!("HardFault at pc {=u32:#010x}", ef.pc());
            $stop()
        }
    };
}

/// Bytes waiting for the UART: room for several of the largest frames.
pub const TX_RING_BYTES: usize = 4096;
/// Bytes received and not yet handled: a whole largest frame and then some.
pub const RX_RING_BYTES: usize = 2048;

/// Filled by the board's UART receive interrupt ([`rx_interrupt`]), emptied by the main loop.
static RX_RING: Mutex<RefCell<Deque<u8, RX_RING_BYTES>>> = Mutex::new(RefCell::new(Deque::new()));
/// Bytes lost because the RX ring was full.
static RX_OVERRUNS: AtomicU32 = AtomicU32::new(0);
/// Interrupts the board did not expect ([`unexpected_interrupt`]).
static UNEXPECTED_IRQS: AtomicU32 = AtomicU32::new(0);

/// Replies waiting for the UART: the link handler queues whole frames, the main loop drains
/// them a byte at a time as the UART takes them.
pub struct TxRing(Deque<u8, TX_RING_BYTES>);

impl TxRing {
    /// An empty ring (`const`: it lives in a static, in `.bss`).
    pub const fn new() -> Self {
        Self(Deque::new())
    }
}

impl Default for TxRing {
    fn default() -> Self {
        Self::new()
    }
}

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

/// The board's UART receive interrupt: moves every byte `next` yields into the RX ring (a
/// byte that finds it full is counted and dropped; the link's CRC and retries recover).
pub fn rx_interrupt(mut next: impl FnMut() -> Option<u8>) {
    critical_section::with(|cs| {
        let Ok(mut rx) = RX_RING.borrow(cs).try_borrow_mut() else {
            return;
        };
        while let Some(b) = next() {
            if rx.push_back(b).is_err() {
                RX_OVERRUNS.fetch_add(1, Ordering::Relaxed);
            }
        }
    });
}

/// An interrupt the board did not expect: counted, and logged by the main loop (only one
/// context logs, so the logger's own re-entrancy panic cannot be reached:
/// `scripts/check-no-panic`).
pub fn unexpected_interrupt() {
    UNEXPECTED_IRQS.fetch_add(1, Ordering::Relaxed);
}

/// What a board gives the main loop: its UART's transmit side, a clock and a watchdog.
pub trait Board {
    /// Hands the UART one byte if it can take it now: false when it is still busy.
    fn try_tx(&mut self, b: u8) -> bool;
    /// A free-running count of the core's work for the link's cost figures
    /// ([`skyroad_shared::protocol::Command::Cost`]): instructions under QEMU's `-icount`,
    /// cycles on hardware.
    fn now(&mut self) -> u32;
    /// Feeds the watchdog, once a pass of the main loop: a command that hangs the loop
    /// resets the board (the host sees a new boot and restores it). Nothing without one.
    fn feed(&mut self) {}
}

/// The supervisor's settings for this build: the paper's motion and whole-path lock by
/// default, physical motion with feature `physical`, reservations in time (windows in tenths
/// of a second, a headway of one second: `bench policy`'s settings) with `time-windows`.
pub fn config() -> Config {
    Config {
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
    }
}

/// Logs `what` and stops the board with `stop`.
pub fn fail(what: &str, stop: fn() -> !) -> ! {
    defmt::error!("fatal: {=str}", what);
    stop()
}

/// Logs `what` and the error `e`, and stops the board with `stop`.
pub fn fail_with(what: &str, e: impl defmt::Format, stop: fn() -> !) -> ! {
    defmt::error!("fatal: {=str}: {}", what, e);
    stop()
}

/// The start-up every board shares, once its clocks and pins are set: the graph in flash
/// validated and attached to the supervisor with [`config`]'s settings, the link given the
/// signing key, this boot's id (`None`: the board has none it can vouch for, and a signed
/// build then refuses signed commands) and the stack probe, and what the build holds logged. Stops
/// the board with `stop` when the graph is invalid or does not fit.
pub fn start<'g, Sup: Station>(
    graph: &'g [u8],
    sup: &mut Sup,
    link: &mut Link,
    key: Option<[u8; 32]>,
    boot: Option<u32>,
    stop: fn() -> !,
) -> GraphView<'g> {
    let g = match GraphView::from_bytes(graph) {
        Ok(g) => g,
        Err(e) => fail_with("graph in flash is invalid", e, stop),
    };
    if let Err(e) = sup.attach_with(&g, config()) {
        fail_with("graph does not fit the supervisor", e, stop);
    }
    // Set at run time, so the link stays in .bss (a key in the static would put all of it
    // in flash).
    let signed = key.is_some();
    link.set_key(key.map(skyroad_shared::sign::Key::new));
    match boot {
        Some(boot) => {
            link.set_boot(boot);
            defmt::info!("boot {=u32:#010x}", boot);
        }
        None => {
            link.set_no_boot_id();
            if signed {
                // Running signed with a boot id that could repeat would let a session
                // recorded now be replayed after the next boot: every signed command is
                // refused, by name, instead.
                defmt::error!("no boot id (no entropy source or seed at boot): signed commands are refused (NoBootId) until the board boots with one");
            } else {
                defmt::warn!("no boot id (no entropy source or seed at boot): boot 0");
            }
        }
    }
    link.set_stack_probe(stack_peak);
    defmt::info!(
        "skyroad ground station: graph crc {=u32:#010x}, {=u32} segments, {=u32} edges; RAM: supervisor {=usize} B ({=usize} segments, {=usize} flights, paths of {=usize}), link {=usize} B; flash: graph {=usize} B",
        g.header().crc,
        g.segment_count(),
        g.edge_count(),
        // The value's own size: the type's BYTES named with fewer than its eight
        // capacities gave the default search and pool sizes, not the board's.
        core::mem::size_of_val(sup),
        Sup::SEGMENTS,
        Sup::FLIGHTS,
        Sup::PATH,
        <Link>::BYTES,
        graph.len()
    );
    g
}

/// The main loop: received bytes (from the ring [`rx_interrupt`] fills) to the link handler
/// in chunks, replies out of `tx` whenever the UART can take a byte, the watchdog fed, and
/// the core asleep (WFI) when there is nothing to do. Never returns, and has no panic path
/// (`scripts/check-no-panic`).
pub fn run<B: Board, Sup: Station>(
    board: &mut B,
    sup: &mut Sup,
    g: &GraphView<'_>,
    link: &mut Link,
    tx: &mut TxRing,
) -> ! {
    let mut chunk = [0u8; 64];
    let (mut overruns, mut unexpected) = (0, 0);
    loop {
        board.feed();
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
        // The ring's `RefCell` is only ever borrowed inside a critical section on this one
        // core, so `try_` borrows cannot fail, and the chunk is filled through iterators.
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
            link.receive_timed(sup, g, bytes, tx, &mut || board.now());
        }
        while let Some(&b) = tx.0.front() {
            if !board.try_tx(b) {
                break;
            }
            let _ = tx.0.pop_front();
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

/// Bytes below the stack pointer painted with [`PAINT`] by [`paint_stack`]: more than the
/// stack's budget (the QEMU tests hold the peak under 32 KiB), so a peak below it is measured
/// exactly; a deeper one reads as all of it.
pub const STACK_PAINT: u32 = 64 * 1024;
/// The word the unused stack holds.
const PAINT: u32 = 0x5ca1_ab1e;
/// The lowest painted address (0: nothing painted).
static PAINT_BOTTOM: AtomicU32 = AtomicU32::new(0);

extern "C" {
    /// The top of the stack (cortex-m-rt's linker script: the end of RAM, or where the
    /// board's `memory.x` puts it).
    static _stack_start: u32;
}

/// Paints the stack below this function's own frame, down to [`STACK_PAINT`] under it or
/// `floor` (the lowest address the stack may use), whichever is higher. Called before the
/// start-up, so [`stack_peak`] covers it (the graph's check, attach) and the main loop (the
/// stack a command can take).
#[inline(never)]
pub fn paint_stack(floor: u32) {
    let sp = cortex_m::register::msp::read();
    let bottom = (sp.saturating_sub(STACK_PAINT).max(floor) + 3) & !3;
    let end = sp.saturating_sub(64) & !3;
    let mut a = bottom;
    while a < end {
        // SAFETY: a word between `floor` (below it the board keeps its statics) and 64 bytes
        // below this function's stack pointer: stack no frame uses yet, and nothing else
        // owns it.
        unsafe { write_volatile(a as *mut u32, PAINT) };
        a += 4;
    }
    PAINT_BOTTOM.store(bottom, Ordering::Relaxed);
}

/// Bytes of stack used at most since [`paint_stack`]: from the top down to the lowest word
/// no longer [`PAINT`] (`Status`'s `stack_peak`).
pub fn stack_peak() -> u32 {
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
