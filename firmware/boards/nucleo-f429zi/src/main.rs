//! The skyroad C-UTM ground station on ST's NUCLEO-F429ZI (STM32F429ZI: Cortex-M4F at
//! 168 MHz, 2 MiB of flash, 192 KiB of SRAM and 64 KiB of core-coupled RAM).
//!
//! Only this board's pins, clocks and drivers are here; the start-up, the main loop and the
//! receive ring are `skyroad-board`'s (`../common`), the same as the QEMU board's.
//!
//! - **Link**: USART3 on PD8 (TX) and PD9 (RX), wired to the on-board ST-LINK's virtual COM
//!   port: the host sees it as `/dev/ttyACM0` (115200 8N1). It receives by interrupt
//!   (RXNE) into the shared ring, so bytes that arrive while the supervisor searches are
//!   kept; replies drain from the transmit ring as the USART takes them.
//! - **Clocks**: the ST-LINK's 8 MHz clock output (HSE bypass) to a 168 MHz core, with the
//!   48 MHz clock the TRNG needs.
//! - **Boot id**: a word from the TRNG at every reset, so the host sees a restart and a
//!   signed session recorded on one boot is refused on the next. The words are checked as
//!   the reference manual asks (no error flag, the first word only compared with the next,
//!   consecutive words different); a generator that keeps failing leaves the board without
//!   a boot id, and a signed build then refuses signed commands (`NoBootId`).
//! - **Watchdog**: the independent watchdog (its own 32 kHz oscillator), started once the
//!   start-up is over with a 1 s period and fed once a pass of the main loop: a command that
//!   hangs the loop resets the board, and the host restores it (`docs/protocol.md`,
//!   "Restarts"). The slowest command measured is under 20 ms at this clock (a city's worst
//!   allocation, `bench firmware`).
//! - **Cost figures** ([`Command::Cost`]) are core cycles, from the DWT cycle counter.
//! - **Logs**: defmt over RTT (`probe-rs run` prints them). A panic or a HardFault logs and
//!   resets the MCU.
//!
//! [`Command::Cost`]: skyroad_shared::protocol::Command::Cost
#![no_std]
#![no_main]

use core::cell::RefCell;

use cortex_m_rt::{entry, exception};
use critical_section::Mutex;
use defmt_rtt as _;
use skyroad_board::{fail, Board};
use stm32f4xx_hal::{
    interrupt, nb, pac,
    prelude::*,
    rcc,
    serial::{self, Serial},
    watchdog::IndependentWatchdog,
};

skyroad_board::board!(stop);

/// The link's USART.
type LinkUsart = pac::USART3;

/// USART3's receiving half, for its interrupt.
static RX: Mutex<RefCell<Option<serial::Rx<LinkUsart>>>> = Mutex::new(RefCell::new(None));

/// The watchdog's period, milliseconds.
const WATCHDOG_MS: u32 = 1_000;

/// The start of the core-coupled RAM: the lowest address the stack may reach (`memory.x`).
const CCM_START: u32 = 0x1000_0000;

/// This board for the main loop.
struct Nucleo {
    tx: serial::Tx<LinkUsart>,
    watchdog: IndependentWatchdog,
}

impl Board for Nucleo {
    fn try_tx(&mut self, b: u8) -> bool {
        self.tx.write(b).is_ok()
    }

    fn now(&mut self) -> u32 {
        cortex_m::peripheral::DWT::cycle_count()
    }

    fn feed(&mut self) {
        self.watchdog.feed();
    }
}

/// What [`init`] sets up.
struct Peripherals {
    tx: serial::Tx<LinkUsart>,
    rx: serial::Rx<LinkUsart>,
    watchdog: IndependentWatchdog,
    boot: Option<u32>,
}

/// The clocks, the cycle counter, the boot id, USART3 and the watchdog (started). Runs once,
/// before the main loop; out of line, so that the HAL's own checks in its clock set-up (its
/// PLL divider search, an RNG clock assertion: constant inputs here, so they hold) are this
/// function's, the start-up-only sites `scripts/check-no-panic --start-up` allows.
#[inline(never)]
fn init() -> Peripherals {
    let Some(dp) = pac::Peripherals::take() else {
        fail("device peripherals taken", stop)
    };
    let Some(mut cp) = cortex_m::Peripherals::take() else {
        fail("core peripherals taken", stop)
    };
    let mut rcc = dp.RCC.freeze(
        rcc::Config::hse(8.MHz())
            .bypass_hse_oscillator()
            .sysclk(168.MHz())
            .require_pll48clk(),
    );
    cp.DCB.enable_trace();
    cp.DWT.enable_cycle_counter();
    // The HAL enables the generator's clock; the words are read here, with the reference
    // manual's checks (`skyroad_firmware::boot::from_trng`).
    let rng = dp.RNG.constrain(&mut rcc).release();
    let boot = skyroad_firmware::boot::from_trng(|| trng_word(&rng), || trng_restart(&rng));
    let gpiod = dp.GPIOD.split(&mut rcc);
    let Ok(mut usart) = Serial::new(
        dp.USART3,
        (gpiod.pd8, gpiod.pd9),
        serial::Config::default().baudrate(115_200.bps()),
        &mut rcc,
    ) else {
        fail("USART3 cannot run at 115200 baud from these clocks", stop)
    };
    usart.listen(serial::Event::RxNotEmpty);
    let (tx, rx) = usart.split();
    let mut watchdog = IndependentWatchdog::new(dp.IWDG);
    // Halted by a debugger, the core would miss its feeds: the watchdog stops with it.
    watchdog.stop_on_debug(&dp.DBGMCU, true);
    // Started here, the rest of the start-up (the graph's CRC over its megabyte, the
    // supervisor's attach) runs under it too: tens of milliseconds at 168 MHz.
    watchdog.start(WATCHDOG_MS.millis());
    Peripherals {
        tx,
        rx,
        watchdog,
        boot,
    }
}

/// Status reads [`trng_word`] waits for a word: one comes every 40 periods of the 48 MHz
/// clock, under 200 core cycles; a generator whose clock is not running must not hang the
/// boot (the watchdog is not started yet).
const TRNG_POLLS: u32 = 100_000;

/// The TRNG's next word, or `None` when it is not to be used: a seed or clock error flagged
/// before or after the read (RM0090, 24.3.1: a word read while SECS or CECS is set is not
/// random), or no word within [`TRNG_POLLS`].
fn trng_word(rng: &pac::RNG) -> Option<u32> {
    let bad = |sr: &pac::rng::sr::R| sr.secs().bit() || sr.cecs().bit() || sr.seis().bit();
    for _ in 0..TRNG_POLLS {
        let sr = rng.sr().read();
        if bad(&sr) {
            return None;
        }
        if sr.drdy().bit() {
            let word = rng.dr().read().rndata().bits();
            return (!bad(&rng.sr().read())).then_some(word);
        }
    }
    None
}

/// Restarts the TRNG after an error (RM0090, 24.3.2: clear SEIS, then disable and enable the
/// generator); the words after it are checked again.
fn trng_restart(rng: &pac::RNG) {
    rng.sr().modify(|_, w| w.seis().clear().ceis().clear());
    rng.cr().modify(|_, w| w.rngen().clear_bit());
    rng.cr().modify(|_, w| w.rngen().set_bit());
}

#[entry]
fn main() -> ! {
    let p = init();
    // Painted before start-up: the peak covers the graph's check and attach as well as the
    // main loop (a command's stack), and start-up's own is logged.
    skyroad_board::paint_stack(CCM_START);
    let (sup, g, link, tx_ring) = start_up(p.boot);
    defmt::info!("start-up stack: {=u32} B", skyroad_board::stack_peak());
    critical_section::with(|cs| {
        if let Ok(mut slot) = RX.borrow(cs).try_borrow_mut() {
            *slot = Some(p.rx);
        }
    });
    // SAFETY: the handler (`USART3` below) only touches the RX ring and USART3's receiving
    // half, under a critical section; the main loop uses the transmitting half alone.
    unsafe { pac::NVIC::unmask(pac::Interrupt::USART3) };
    let mut board = Nucleo {
        tx: p.tx,
        watchdog: p.watchdog,
    };
    skyroad_board::run(&mut board, sup, &g, link, tx_ring)
}

/// USART3: every received byte into the RX ring. A byte received with an error (overrun,
/// framing, noise, parity) is dropped; reading it clears the error, and the link's CRC and
/// retries recover the frame.
#[interrupt]
fn USART3() {
    critical_section::with(|cs| {
        let Ok(mut rx) = RX.borrow(cs).try_borrow_mut() else {
            return;
        };
        let Some(rx) = rx.as_mut() else {
            return;
        };
        skyroad_board::rx_interrupt(|| loop {
            match rx.read() {
                Ok(b) => return Some(b),
                Err(nb::Error::WouldBlock) => return None,
                Err(nb::Error::Other(_)) => {}
            }
        });
    });
}

/// Any other interrupt (none is enabled): counted, logged by the main loop.
#[exception]
unsafe fn DefaultHandler(_irqn: i16) {
    skyroad_board::unexpected_interrupt();
}

/// Resets the MCU (the host sees a new boot).
fn stop() -> ! {
    cortex_m::peripheral::SCB::sys_reset()
}
