//! `--link sim`: the firmware's own link handler and supervisor, in-process, behind an
//! in-memory byte link that can drop, flip, duplicate and delay bytes.

use std::collections::VecDeque;
use std::io;
use std::time::Duration;

use anyhow::Context;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use skyroad_firmware::link::{Tx, TxFull, EVENT_QUEUE};
use skyroad_firmware::supervisor::Flight;
use skyroad_firmware::{
    Config, Link, Request, Reservation, Seg, Supervisor, Tick, TimeWindows, WholePath,
    REFERENCE_FLIGHTS, REFERENCE_PATH, REFERENCE_QUEUE, REFERENCE_STATES, REFERENCE_WINDOWS,
};
use skyroad_shared::GraphView;

use super::Transport;

/// Byte faults: each byte, in each direction, is hit with probability `rate`; a hit byte is
/// dropped, has one bit flipped, is duplicated, or is delayed to the end of its chunk, with
/// equal odds.
#[derive(Clone, Debug)]
pub struct Faults {
    rate: f64,
    rng: ChaCha8Rng,
    /// Bytes hit so far, per kind: dropped, flipped, duplicated, delayed.
    pub hits: [u64; 4],
}

impl Faults {
    /// Faults at `rate` per byte from a seed (deterministic).
    pub fn new(rate: f64, seed: u64) -> Self {
        Self {
            rate,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_fa17),
            hits: [0; 4],
        }
    }

    fn apply(&mut self, bytes: &[u8], out: &mut Vec<u8>) {
        let mut held = Vec::new();
        for &b in bytes {
            if self.rate <= 0.0 || self.rng.random::<f64>() >= self.rate {
                out.push(b);
                continue;
            }
            let kind = self.rng.random_range(0..4usize);
            self.hits[kind] += 1;
            match kind {
                0 => {}
                1 => out.push(b ^ (1 << self.rng.random_range(0..8))),
                2 => out.extend_from_slice(&[b, b]),
                _ => held.push(b),
            }
        }
        out.extend_from_slice(&held);
    }
}

struct Bytes<'a>(&'a mut Vec<u8>);

impl Tx for Bytes<'_> {
    fn send(&mut self, frame: &[u8]) -> Result<(), TxFull> {
        self.0.extend_from_slice(frame);
        Ok(())
    }
}

/// Segments the host's supervisor holds: 65 535, the most a graph the firmware reads may have
/// (a segment is a [`Seg`], and `u16::MAX` is no segment), so the host runs any such graph
/// (the paper's own discretisation of the example city, one cell a segment, is 17 575),
/// where a board holds what its graph has and the reference configuration 16 384. The segment capacity only sizes per-segment tables:
/// what a supervisor decides does not depend on it.
pub const HOST_SEGMENTS: usize = Seg::MAX as usize;

/// The supervisor behind a [`SimLink`]: the reference configuration's path and queue sizes,
/// [`HOST_SEGMENTS`] segments and `F` flight slots,
/// built for the reservation policy its settings name (the boards choose theirs by feature):
/// the whole-path lock with memory no search of it runs out of (an A* slot for every
/// segment: `C`), or reserving in time with `W` windows and `S` planner states; and the
/// largest path store (`P`). The host has the RAM; `bench firmware` compares a device's
/// outcomes with it.
pub enum SimSupervisor<
    const F: usize,
    const W: usize,
    const S: usize,
    const C: usize = HOST_SEGMENTS,
    const P: usize = { u16::MAX as usize },
> {
    /// The paper's whole-path lock.
    WholePath(Box<SimWholePath<F, C, P>>),
    /// Reserving in time.
    TimeWindows(Box<SimTimeWindows<F, W, S, P>>),
}

/// [`SimSupervisor`]'s whole-path build.
pub type SimWholePath<const F: usize, const C: usize, const P: usize> =
    Supervisor<HOST_SEGMENTS, F, REFERENCE_PATH, REFERENCE_QUEUE, WholePath<HOST_SEGMENTS, C>, P>;

/// [`SimSupervisor`]'s build reserving in time.
pub type SimTimeWindows<const F: usize, const W: usize, const S: usize, const P: usize> =
    Supervisor<
        HOST_SEGMENTS,
        F,
        REFERENCE_PATH,
        REFERENCE_QUEUE,
        TimeWindows<HOST_SEGMENTS, W, S>,
        P,
    >;

/// `$body` with `$s` bound to whichever supervisor `$sup` holds.
macro_rules! either {
    ($sup:expr, $s:ident => $body:expr) => {
        match $sup {
            SimSupervisor::WholePath($s) => $body,
            SimSupervisor::TimeWindows($s) => $body,
        }
    };
}

impl<const F: usize, const W: usize, const S: usize, const C: usize, const P: usize>
    SimSupervisor<F, W, S, C, P>
{
    /// A fresh supervisor of the policy `cfg.reservation` names, in its box.
    ///
    /// Made on a thread of its own with room for it: an unoptimised build makes the value
    /// on the stack before moving it into the box, and at [`HOST_SEGMENTS`] it is larger
    /// than a test thread's 2 MiB stack (an optimised build writes it in place).
    fn new(cfg: Config) -> anyhow::Result<Self> {
        // Both arms' temporaries may share the closure's frame: room for the two at once,
        // twice over (the value and its move into the box), and a margin.
        let bytes = std::mem::size_of::<SimWholePath<F, C, P>>()
            + std::mem::size_of::<SimTimeWindows<F, W, S, P>>();
        let stack = 2 * bytes + (1 << 20);
        let made = std::thread::Builder::new()
            .name("sim-supervisor".into())
            .stack_size(stack)
            .spawn(move || match cfg.reservation {
                Reservation::WholePath => Self::WholePath(Box::new(Supervisor::new(cfg))),
                Reservation::TimeWindows { .. } => {
                    Self::TimeWindows(Box::new(Supervisor::new(cfg)))
                }
            })
            .with_context(|| {
                format!("starting a thread with a {stack}-byte stack to make the simulated supervisor in")
            })?;
        Ok(made
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic)))
    }

    fn attach(
        &mut self,
        g: &GraphView<'_>,
    ) -> Result<(), skyroad_firmware::supervisor::CapacityError> {
        either!(self, s => s.attach(g))
    }

    /// The flights in the airspace (or arrived and not yet fully released).
    pub fn flights(&self) -> Box<dyn Iterator<Item = &Flight> + '_> {
        either!(self, s => Box::new(s.flights()))
    }

    /// The flight of a UAS.
    pub fn flight(&self, uas: u32) -> Option<&Flight> {
        either!(self, s => s.flight(uas))
    }

    /// A flight's path.
    pub fn path(&self, f: &Flight) -> &[Seg] {
        either!(self, s => s.path(f))
    }

    /// The flight slot of a UAS.
    pub fn slot_of_uas(&self, uas: u32) -> Option<usize> {
        either!(self, s => s.slot_of_uas(uas))
    }

    /// Requests waiting for a path, in the order they will be retried.
    pub fn waiting(&self) -> Box<dyn Iterator<Item = &Request> + '_> {
        either!(self, s => Box::new(s.waiting()))
    }

    /// How many closures cover a segment.
    pub fn closures_of(&self, seg: Seg) -> u8 {
        either!(self, s => s.closures_of(seg))
    }

    /// The current step.
    pub fn now(&self) -> u32 {
        either!(self, s => s.now().get())
    }

    /// The window a flight holds on path position `i` (reserving in time).
    pub fn window_of(&self, uas: u32, i: usize) -> Option<(Seg, Tick, Tick)> {
        either!(self, s => s.window_of(uas, i))
    }

    /// The flight holding a segment now.
    pub fn owner_of(&self, seg: Seg) -> Option<u32> {
        either!(self, s => s.owner_of(seg))
    }
}

/// A [`SimLink`] with a graph-sized board build's default search slots and path store
/// (`skyroad_firmware::BOARD_SEARCH`, `BOARD_POOL`; a graph of at least `BOARD_SEARCH`
/// segments): the host model of what that firmware decides, which the QEMU tests hold it
/// to. The plain [`SimLink`]'s searches never run out of memory.
pub type BoardSimLink<'g> = SimLink<
    'g,
    REFERENCE_FLIGHTS,
    REFERENCE_WINDOWS,
    EVENT_QUEUE,
    REFERENCE_STATES,
    { skyroad_firmware::BOARD_SEARCH },
    { skyroad_firmware::BOARD_POOL },
>;

/// The in-process ground station: the reference firmware configuration over `graph` (with
/// room for [`HOST_SEGMENTS`] segments, where the reference holds 16 384), or with more flight
/// slots, windows, queued events and planner states (`F`, `W`, `E`, `S`:
/// `bench policy --slots most`).
pub struct SimLink<
    'g,
    const F: usize = REFERENCE_FLIGHTS,
    const W: usize = REFERENCE_WINDOWS,
    const E: usize = EVENT_QUEUE,
    const S: usize = REFERENCE_STATES,
    const C: usize = HOST_SEGMENTS,
    const P: usize = { u16::MAX as usize },
> {
    graph: GraphView<'g>,
    sup: SimSupervisor<F, W, S, C, P>,
    link: Box<Link<E>>,
    faults: Option<Faults>,
    to_host: VecDeque<u8>,
    scratch: Vec<u8>,
    key: Option<skyroad_shared::sign::Key>,
    restarts: Restarts,
    frames_in: u64,
}

/// When the simulated device restarts (losing its RAM, as a watchdog reset or a power cut
/// does): at the host's `n`th send (from 1), before the bytes reach it (`before`), or after it
/// executed them and before its reply leaves (`after`: the reply is lost).
#[derive(Clone, Debug, Default)]
pub struct Restarts {
    /// Sends lost with the device.
    pub before: std::collections::BTreeSet<u64>,
    /// Sends executed, their reply lost.
    pub after: std::collections::BTreeSet<u64>,
    /// Restarts so far.
    pub done: u32,
}

impl<'g> SimLink<'g> {
    /// A ground station running `graph` with settings `cfg`, fresh from reset: the
    /// reference firmware's configuration, [`HOST_SEGMENTS`] segments.
    pub fn new(graph: GraphView<'g>, cfg: Config, faults: Option<Faults>) -> anyhow::Result<Self> {
        Self::with_capacity(graph, cfg, faults)
    }
}

impl<
        'g,
        const F: usize,
        const W: usize,
        const E: usize,
        const S: usize,
        const C: usize,
        const P: usize,
    > SimLink<'g, F, W, E, S, C, P>
{
    /// [`SimLink::new`] with `F` flight slots, `W` time windows, `E` queued events and `S`
    /// planner states.
    pub fn with_capacity(
        graph: GraphView<'g>,
        cfg: Config,
        faults: Option<Faults>,
    ) -> anyhow::Result<Self> {
        let mut sup = SimSupervisor::<F, W, S, C, P>::new(cfg)?;
        sup.attach(&graph)
            .map_err(|e| anyhow::anyhow!("the graph does not fit the firmware: {e}"))?;
        let mut link = Box::new(Link::new());
        link.set_boot(rand::random());
        Ok(Self {
            graph,
            sup,
            link,
            faults,
            to_host: VecDeque::new(),
            scratch: Vec::new(),
            key: None,
            restarts: Restarts::default(),
            frames_in: 0,
        })
    }

    /// The same device provisioned with `key`: it accepts only frames signed with it and
    /// signs its replies (a fresh link, before any session).
    pub fn with_key(mut self, key: skyroad_shared::sign::Key) -> Self {
        let boot = self.link.boot();
        *self.link = Link::with_key(Some(key.clone()));
        self.link.set_boot(boot);
        self.key = Some(key);
        self
    }

    /// The same device, restarting as `plan` says.
    pub fn with_restarts(mut self, plan: Restarts) -> Self {
        self.restarts = plan;
        self
    }

    /// Restarts so far.
    pub fn restarts(&self) -> u32 {
        self.restarts.done
    }

    /// Restarts the device now: its supervisor back to its initial state, a new link (no
    /// session, no timestamps seen) with a new boot identifier, nothing in flight.
    pub fn restart(&mut self) {
        // The graph was attached at creation: attaching it again cannot fail.
        let _ = self.sup.attach(&self.graph);
        *self.link = Link::with_key(self.key.clone());
        self.link.set_boot(rand::random());
        self.to_host.clear();
        self.restarts.done += 1;
    }

    /// The supervisor behind the link (for tests that check its state directly).
    pub fn supervisor(&self) -> &SimSupervisor<F, W, S, C, P> {
        &self.sup
    }

    /// The link handler's counters.
    pub fn link(&self) -> &Link<E> {
        &self.link
    }

    /// Fault counters, if faults are on.
    pub fn faults(&self) -> Option<&Faults> {
        self.faults.as_ref()
    }
}

impl<
        const F: usize,
        const W: usize,
        const E: usize,
        const S: usize,
        const C: usize,
        const P: usize,
    > Transport for SimLink<'_, F, W, E, S, C, P>
{
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.frames_in += 1;
        if self.restarts.before.contains(&self.frames_in) {
            self.restart();
            return Ok(());
        }
        let mut inbound = Vec::with_capacity(bytes.len());
        match &mut self.faults {
            Some(f) => f.apply(bytes, &mut inbound),
            None => inbound.extend_from_slice(bytes),
        }
        let mut out = std::mem::take(&mut self.scratch);
        out.clear();
        let (link, graph) = (&mut self.link, &self.graph);
        either!(&mut self.sup, s => link.receive(&mut **s, graph, &inbound, &mut Bytes(&mut out)));
        if self.restarts.after.contains(&self.frames_in) {
            self.restart();
            self.scratch = out;
            return Ok(());
        }
        match &mut self.faults {
            Some(f) => {
                let mut hit = Vec::with_capacity(out.len());
                f.apply(&out, &mut hit);
                self.to_host.extend(hit);
            }
            None => self.to_host.extend(&out),
        }
        self.scratch = out;
        Ok(())
    }

    fn recv(&mut self, buf: &mut [u8], _timeout: Duration) -> io::Result<usize> {
        let n = buf.len().min(self.to_host.len());
        for (slot, b) in buf.iter_mut().zip(self.to_host.drain(..n)) {
            *slot = b;
        }
        Ok(n)
    }

    fn synchronous(&self) -> bool {
        true
    }
}
