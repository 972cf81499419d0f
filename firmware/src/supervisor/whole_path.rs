//! The paper's policy, the whole-path lock: a request's optimal path by A* over the
//! accessible segments (W), every segment of it held from allocation (W-bar gains it) until
//! the release step after the flight passed it (Rule 2).

use super::*;

/// The whole-path lock, with the A*'s scratch: `SEGS` segments, `SEARCH` slots (the most
/// segments one search may reach; a search that would reach more is refused,
/// [`SearchError::ScratchFull`]).
#[derive(Clone)]
pub struct WholePath<const SEGS: usize, const SEARCH: usize = SEGS> {
    scratch: SearchScratch<SEGS, SEARCH>,
}

/// Whether segment `s` is in W (neither closed nor held): what the search may use.
fn accessible(owner: &[u8], s: Seg) -> bool {
    owner.get(usize::from(s)) == Some(&0)
}

/// The segments of `segments` that flight `slot` holds leave W-bar (a closed one stays
/// closed); how many.
pub(super) fn release(owner: &mut [u8], slot: usize, segments: &[Seg]) -> u16 {
    let tag = slot as u8 + 1;
    let mut freed = 0;
    for &s in segments {
        if let Some(o) = owner.get_mut(usize::from(s)) {
            if *o & OWNER_MASK == tag {
                *o &= CLOSED_BIT;
                freed += 1;
            }
        }
    }
    freed
}

impl<const SEGS: usize, const SEARCH: usize> Policy for WholePath<SEGS, SEARCH> {
    const SEGMENTS: usize = SEGS;
    const IN_TIME: bool = false;
    const NEW: Self = Self {
        scratch: SearchScratch::new(),
    };
}

#[allow(private_interfaces)]
impl<const SEGS: usize, const SEARCH: usize> sealed::Reserve for WholePath<SEGS, SEARCH> {
    fn attach(&mut self, cfg: &Config, flights: usize) -> Result<u32, CapacityError> {
        match cfg.reservation {
            Reservation::WholePath if flights > MAX_FLIGHTS => Err(CapacityError::Flights {
                capacity: flights,
                most: MAX_FLIGHTS,
            }),
            Reservation::WholePath => Ok(0),
            Reservation::TimeWindows { .. } => Err(CapacityError::TimeWindows),
        }
    }

    fn plan<const PATH: usize>(
        &mut self,
        g: &GraphView<'_>,
        air: &Airspace<'_>,
        req: Request,
        _tag: u8,
        _room: impl FnOnce(usize) -> bool,
    ) -> Result<Plan<PATH>, Rejected> {
        let mut path: Vec<Seg, PATH> = Vec::new();
        let owner = air.owner;
        match self.scratch.search(
            g,
            req.start,
            req.goal,
            |s| accessible(owner, s),
            air.cfg.search_budget,
            &mut path,
        ) {
            Ok(_) => Ok(Plan {
                path,
                planned_ticks: None,
            }),
            Err(SearchError::NoPath) => Err(Rejected::NoPath),
            // A held start or goal may free up later: treat like no path now.
            Err(SearchError::Inaccessible(End::Start | End::Goal)) if !closed_end(air, req) => {
                Err(Rejected::NoPath)
            }
            Err(e) => Err(Rejected::Search(e)),
        }
    }

    fn hold(&mut self, owner: &mut [u8], slot: usize, path: &[Seg]) {
        for &s in path {
            if let Some(o) = owner.get_mut(usize::from(s)) {
                *o = slot as u8 + 1;
            }
        }
    }

    fn release(&mut self, owner: &mut [u8], slot: usize, path: &[Seg]) -> usize {
        usize::from(release(owner, slot, path))
    }

    fn holder(&self, owner: &[u8], s: Seg, _now: Tick) -> u8 {
        owner.get(usize::from(s)).copied().unwrap_or(0) & OWNER_MASK
    }

    fn window(&self, _tag: u8, _path: &[Seg], _i: usize) -> Option<(Seg, Tick, Tick)> {
        None
    }

    fn restore_windows(
        &mut self,
        _tag: u8,
        _wanted: impl Iterator<Item = (Seg, Tick, Tick)> + Clone,
    ) -> Option<Result<(), ReserveError>> {
        None
    }

    /// Conformance at every step the clock moves; at a release step, in phases: per flight,
    /// its travelled segments leave W-bar, an overdue flight is told, a finished one frees
    /// its slot; then the waiting requests are retried in submission order.
    fn step<
        const S: usize,
        const FLIGHTS: usize,
        const PATH: usize,
        const QUEUE: usize,
        const POOL: usize,
    >(
        sup: &mut Supervisor<S, FLIGHTS, PATH, QUEUE, Self, POOL>,
        g: &GraphView<'_>,
        moved: bool,
        release: bool,
        report: &mut StepReport,
        ev: &mut Events<'_>,
    ) where
        Self: Policy,
    {
        if moved {
            sup.watch_conformance(ev);
        }
        if release {
            report.released = true;
            for slot in 0..FLIGHTS {
                sup.release_travelled(slot, report, ev);
                sup.flag_overdue(slot, ev);
                sup.free_if_finished(slot);
            }
            sup.retry_waiting(g, report, ev);
        }
    }
}

/// Whether the request's start or goal is closed (not only held).
fn closed_end(air: &Airspace<'_>, req: Request) -> bool {
    let closed = |s: u32| u16::try_from(s).is_ok_and(|s| air.closed(s));
    closed(req.start) || closed(req.goal)
}
