//! Reserving in time: SIPP plans each request's windows (a window of ticks a segment,
//! hovering and ground delay where the airframe allows), the reservation table holds them,
//! and late flights are re-timed every step.

use super::*;

/// Reserving in time: the window table (`WINDOWS` windows held at once) and SIPP's scratch
/// (`STATES` planner states a search), for `SEGS` segments; 7 bytes a segment, 12 a window
/// and 32 a state. No A* slots: this policy plans with SIPP alone.
#[derive(Clone)]
pub struct TimeWindows<const SEGS: usize, const WINDOWS: usize, const STATES: usize> {
    table: ReservationTable<SEGS, WINDOWS>,
    sipp: SippScratch<SEGS, STATES>,
}

impl<const SEGS: usize, const WINDOWS: usize, const STATES: usize> Policy
    for TimeWindows<SEGS, WINDOWS, STATES>
{
    const SEGMENTS: usize = SEGS;
    const IN_TIME: bool = true;
    const NEW: Self = Self {
        table: ReservationTable::new(),
        sipp: SippScratch::new(),
    };
}

#[allow(private_interfaces)]
impl<const SEGS: usize, const WINDOWS: usize, const STATES: usize> sealed::Reserve
    for TimeWindows<SEGS, WINDOWS, STATES>
{
    fn attach(&mut self, cfg: &Config, _flights: usize) -> Result<u32, CapacityError> {
        let Reservation::TimeWindows { tick_ms, .. } = cfg.reservation else {
            return Err(CapacityError::WholePath);
        };
        if WINDOWS == 0
            || STATES == 0
            || cfg.motion != Motion::Physical
            || tick_ms == 0
            || cfg.dt_ms % tick_ms != 0
        {
            return Err(CapacityError::TimeWindows);
        }
        self.table.clear();
        Ok(cfg.dt_ms / tick_ms)
    }

    fn plan<const PATH: usize>(
        &mut self,
        g: &GraphView<'_>,
        air: &Airspace<'_>,
        req: Request,
        tag: u8,
        room: impl FnOnce(usize) -> bool,
    ) -> Result<Plan<PATH>, Rejected> {
        let ask = time_ask(air.cfg, air.k, air.ticks_per_step, req)?;
        let owner = air.owner;
        let plan = match self.sipp.search::<WINDOWS, PATH>(
            g,
            &self.table,
            &ask,
            |s: Seg| open(owner, s),
            air.cfg.search_budget,
        ) {
            Ok(p) => p,
            Err(SippError::NoPlan) => return Err(Rejected::NoPath),
            Err(SippError::NotASegment) => {
                let end = if u32::from(ask.start) >= air.segments {
                    End::Start
                } else {
                    End::Goal
                };
                return Err(Rejected::Search(SearchError::NotASegment(end)));
            }
            Err(e) => return Err(Rejected::Plan(e)),
        };
        // A plan the wire cannot tell (a gap or a window over 65 535 ticks) is no plan.
        let mut prev = ask.now;
        for (_, a, b) in plan.windows(0) {
            if a.since(prev) > u32::from(u16::MAX) || b.since(a) > u32::from(u16::MAX) {
                return Err(Rejected::NoPath);
            }
            prev = a;
        }
        // Checked before the windows are held: the path store then finds the room.
        if !room(plan.path.len()) {
            return Err(Rejected::PathsFull);
        }
        match self.table.reserve(tag, plan.windows(0)) {
            Ok(()) => {}
            Err(ReserveError::PoolFull { .. }) => return Err(Rejected::WindowsFull),
            // SIPP plans around every held window: a conflict cannot happen.
            Err(_) => return Err(Rejected::NoPath),
        }
        let arrival = plan.arrive.last().copied().unwrap_or(ask.now);
        Ok(Plan {
            planned_ticks: Some(arrival.saturating_add(1).since(ask.now)),
            path: plan.path,
        })
    }

    fn hold(&mut self, _owner: &mut [u8], _slot: usize, _path: &[Seg]) {}

    fn release(&mut self, _owner: &mut [u8], slot: usize, path: &[Seg]) -> usize {
        self.table.release(slot as u8 + 1, path)
    }

    fn holder(&self, _owner: &[u8], s: Seg, now: Tick) -> u8 {
        self.table
            .windows(s)
            .find(|w| w.start <= now && now < w.end)
            .map_or(0, |w| w.owner)
    }

    /// The `n`-th of the flight's windows on `path[i]` for its `n`-th visit there (a plan
    /// may pass a segment twice).
    fn window(&self, tag: u8, path: &[Seg], i: usize) -> Option<(Seg, Tick, Tick)> {
        let s = *path.get(i)?;
        let visit = path.get(..i)?.iter().filter(|&&x| x == s).count();
        // Windows leave the pool in time order (the passed ones first), so the visits
        // whose windows are gone are the first ones.
        let visits = path.iter().filter(|&&x| x == s).count();
        let held = self.table.windows(s).filter(|w| w.owner == tag).count();
        let gone = visits.saturating_sub(held);
        self.table
            .windows(s)
            .filter(|w| w.owner == tag)
            .nth(visit.checked_sub(gone)?)
            .map(|w| (s, w.start, w.end))
    }

    fn restore_windows(
        &mut self,
        tag: u8,
        wanted: impl Iterator<Item = (Seg, Tick, Tick)> + Clone,
    ) -> Option<Result<(), ReserveError>> {
        Some(self.table.reserve(tag, wanted))
    }

    fn step<const S: usize, const F: usize, const PA: usize, const Q: usize, const PO: usize>(
        sup: &mut Supervisor<S, F, PA, Q, Self, PO>,
        g: &GraphView<'_>,
        moved: bool,
        release: bool,
        report: &mut StepReport,
        ev: &mut Events<'_>,
    ) where
        Self: Policy,
    {
        sup.step_in_time(g, moved, release, report, ev);
    }
}

/// What SIPP is asked for `req` at step `k`: take-off from now until the request's wait runs
/// out (`submitted + max_wait`), at the request's speed, in ticks.
fn time_ask(cfg: &Config, k: Step, ticks_per_step: u32, req: Request) -> Result<Ask, Rejected> {
    let Reservation::TimeWindows {
        tick_ms,
        headway_ticks,
    } = cfg.reservation
    else {
        return Err(Rejected::NoPath);
    };
    let tick = |k: Step| Tick::of_step(k, ticks_per_step);
    let (Ok(start), Ok(goal)) = (Seg::try_from(req.start), Seg::try_from(req.goal)) else {
        let end = if Seg::try_from(req.start).is_err() {
            End::Start
        } else {
            End::Goal
        };
        return Err(Rejected::Search(SearchError::NotASegment(end)));
    };
    let v = match req.speed_cm_s {
        0 => cfg.max_speed_cm_s,
        v => v,
    };
    let now = tick(k);
    let latest_takeoff = tick(req.submitted.saturating_add(cfg.no_path.max_wait())).max(now);
    Ok(Ask {
        start,
        goal,
        now,
        speed_m_s: cm_s(v),
        dt_s: tick_ms as f32 / 1000.0,
        headway: headway_ticks,
        // The search ends sooner on its states and budget; this only keeps sums finite.
        horizon: latest_takeoff.saturating_add(1 << 24),
        latest_takeoff,
        hover: req.airframe.hovers(),
    })
}

impl<
        const SEGS: usize,
        const FLIGHTS: usize,
        const PATH: usize,
        const QUEUE: usize,
        P: Policy,
        const POOL: usize,
    > Supervisor<SEGS, FLIGHTS, PATH, QUEUE, P, POOL>
{
    /// The windows a flight holds, in path order: `(segment, start, end)` in ticks of
    /// [`Reservation::TimeWindows`]'s `tick_ms` (empty under the whole-path lock, where the
    /// path is held from allocation until its release). A window that has left the pool (its
    /// headway passed) is skipped; [`Supervisor::window_of`] tells them by position.
    pub fn windows_of(&self, uas: UasId) -> impl Iterator<Item = (Seg, Tick, Tick)> + '_ {
        let n = self.flight(uas).map_or(0, |f| usize::from(f.len));
        (0..n).filter_map(move |i| self.window_of(uas, i))
    }

    /// The window a flight holds on path position `i`, `None` once it has left the pool
    /// (or with no such flight or position, or under the whole-path lock).
    pub fn window_of(&self, uas: UasId, i: usize) -> Option<(Seg, Tick, Tick)> {
        let slot = self.slot_of(uas)?;
        let f = self.flights.get(slot)?.as_ref()?;
        self.window_at(slot as u8 + 1, self.paths.run(f), i)
    }

    /// Flight `tag`'s window on `path[i]` (see `Reserve::window`).
    pub(super) fn window_at(&self, tag: u8, path: &[Seg], i: usize) -> Option<(Seg, Tick, Tick)> {
        self.policy.window(tag, path, i)
    }

    /// Ticks kept between two flights' windows (reservations in time; 0 otherwise).
    pub(super) fn headway_ticks(&self) -> u32 {
        match self.cfg.reservation {
            Reservation::WholePath => 0,
            Reservation::TimeWindows { headway_ticks, .. } => headway_ticks,
        }
    }

    /// Step `k` in ticks of the windows (reservations in time; 0 under the whole-path
    /// lock).
    pub fn ticks(&self, k: Step) -> Tick {
        Tick::of_step(k, self.ticks_per_step)
    }
}

impl<
        const SEGS: usize,
        const FLIGHTS: usize,
        const PATH: usize,
        const QUEUE: usize,
        const TS: usize,
        const WINDOWS: usize,
        const STATES: usize,
        const POOL: usize,
    > Supervisor<SEGS, FLIGHTS, PATH, QUEUE, TimeWindows<TS, WINDOWS, STATES>, POOL>
{
    /// [`Supervisor::step`] under reservations in time, after the clock moved (`moved`): at
    /// every step, late flights are re-timed or told ([`Supervisor::retime_late`]) and a
    /// finished flight returns what is left of its windows and its slot at once; at a
    /// release step, every flight's windows that have ended leave the pool and overdue
    /// flights are told; waiting requests are retried at a release step and at any step
    /// that freed windows or a slot (nothing else can give them a plan).
    pub(super) fn step_in_time(
        &mut self,
        g: &GraphView<'_>,
        moved: bool,
        release: bool,
        report: &mut StepReport,
        ev: &mut Events<'_>,
    ) {
        if !moved {
            return;
        }
        self.retime_late(g, ev);
        let now = self.ticks(self.k);
        let mut freed_any = false;
        for slot in 0..FLIGHTS {
            let Some(Some(f)) = self.flights.get(slot) else {
                continue;
            };
            let (uas, from, len) = (f.request.uas, f.released, f.len);
            if f.done() {
                // Landed (or at its goal): the windows it will not enter go now; the others
                // stay until their headway has passed, and then the slot is free (its tag
                // must not meet a window of its last flight).
                let ended = now.saturating_sub(self.headway_ticks());
                let tag = slot as u8 + 1;
                let (t, Some(Some(f))) = (&mut self.policy, self.flights.get(slot)) else {
                    continue;
                };
                let mut freed = t.table.release_after(tag, now, self.paths.run(f));
                freed += t.table.expire_of(tag, ended, self.paths.run(f));
                freed_any |= freed > 0;
                report.segments_released += freed as u32;
                if !t.table.holds_any(tag, self.paths.run(f)) {
                    let _ = self.free_slot(slot);
                    freed_any = true;
                    ev.emit(Event::Released {
                        uas,
                        from,
                        segments: len.saturating_sub(from),
                    });
                }
                continue;
            }
            if release {
                // A window stays until its headway has passed too: a plan made now must keep
                // clear of it. The window of the segment the flight is in stays, ended or
                // not: a flight late there (and not re-timed) is still there.
                let ended = now.saturating_sub(self.headway_ticks());
                if let (t, Some(Some(f))) = (&mut self.policy, self.flights.get(slot)) {
                    let here = usize::from(f.completed).min(usize::from(f.len).saturating_sub(1));
                    let current = self.paths.run(f).get(here).copied();
                    for s in self.paths.run(f).get(..here).unwrap_or(&[]) {
                        if Some(*s) != current {
                            let _ =
                                t.table
                                    .expire_of(slot as u8 + 1, ended, core::slice::from_ref(s));
                        }
                    }
                }
                self.flag_overdue(slot, ev);
            }
        }
        if release {
            report.released = true;
        }
        if release || freed_any {
            self.retry_waiting(g, report, ev);
        }
    }

    /// Reservations in time: the latest tick at which flight `slot`'s windows have it where
    /// it last reported (`reported_m` along the centre polyline): on a leg from centre `j`
    /// to `j + 1` the plan leaves `j` at the start of window `j + 1` and reaches `j + 1` at
    /// the end of window `j`, at a steady speed between; at a centre it hovers until it
    /// leaves. With it, the path position of that centre or of the leg's first segment.
    /// `None` without windows.
    pub(super) fn planned_tick(&self, g: &GraphView<'_>, slot: usize) -> Option<(usize, Tick)> {
        let f = self.flights.get(slot)?.as_ref()?;
        let (tag, path, m) = (slot as u8 + 1, self.paths.run(f), f.reported_m);
        let centre = |s: Seg| g.center(u32::from(s)).unwrap_or([0.0; 3]);
        // A report at a centre, give or take the rounding of the host's sums.
        const AT_CENTRE_M: f32 = 0.05;
        let mut along = 0.0f32;
        // Only the leg it is on is looked up: windows of segments passed may have left the
        // pool already.
        for (j, pair) in path.windows(2).enumerate() {
            let (&a, &b) = (pair.first()?, pair.get(1)?);
            let hop = metric(centre(a), centre(b));
            if m <= along + AT_CENTRE_M {
                return self
                    .window_at(tag, path, j + 1)
                    .map(|(_, leave, _)| (j, leave));
            }
            if m < along + hop {
                let (_, leave, _) = self.window_at(tag, path, j + 1)?;
                // The window it is leaving, gone when the flight is far behind: then the
                // plan had it leave `j` at the latest.
                let Some((_, _, reach)) = self.window_at(tag, path, j) else {
                    return Some((j, leave));
                };
                let part = (m - along) / hop;
                // Rounded up: a report on plan is never taken for one a tick late.
                let t = Tick(leave.get() + libm::ceilf(part * reach.since(leave) as f32) as u32);
                return Some((j, t));
            }
            along += hop;
        }
        // At the goal: the plan has it there from the end of the window before it.
        let last = path.len().checked_sub(1)?;
        self.window_at(tag, path, last)
            .map(|(_, _, end)| (last, end.saturating_sub(1)))
    }

    /// Reservations in time, every step: a flight behind its plan (now later than the
    /// latest tick its windows have it where it last reported, [`Supervisor::planned_tick`])
    /// is re-timed: from the path position `j` of the centre it is at or of the leg it is on,
    /// the end of window `j` and of every later window moves as many ticks later, and the
    /// start of every window after `j`, but the start of window `j + 1` when it has begun
    /// (the flight, on the leg, may be in that segment already): the departure from centre
    /// `j` and every time after it, so the plan then has it where it is, when no
    /// other flight holds those segments then (headway included): [`Event::Retimed`]. When
    /// another does, the flight keeps its windows and is told which flight is in the way
    /// ([`Event::Conflict`], once until a re-timing succeeds), and its lateness is judged as
    /// under the whole-path lock (Nonconforming past `nonconforming_after_s`, Contingent past
    /// `contingent_after_s`).
    pub(super) fn retime_late(&mut self, g: &GraphView<'_>, ev: &mut Events<'_>) {
        let now = self.ticks(self.k);
        let Reservation::TimeWindows {
            tick_ms,
            headway_ticks,
        } = self.cfg.reservation
        else {
            return;
        };
        let (tol, cont) = (
            self.cfg.nonconforming_after_s as f32,
            self.cfg.contingent_after_s as f32,
        );
        for slot in 0..FLIGHTS {
            let Some(Some(f)) = self.flights.get(slot) else {
                continue;
            };
            if f.done() {
                continue;
            }
            let Some((i, planned)) = self.planned_tick(g, slot) else {
                continue;
            };
            let tag = slot as u8 + 1;
            let (uas, was) = (f.request.uas, f.conformance());
            let mut late = now.since(planned);
            // Its window there is gone only for a flight that left the pool's bookkeeping
            // behind (it is past the position); nothing to move then.
            if late > 0 && self.window_at(tag, self.paths.run(f), i).is_some() {
                let mut moves: Vec<(Seg, Tick, Tick, Tick), PATH> = Vec::new();
                for j in i..usize::from(f.len) {
                    if let Some((s, a, b)) = self.window_at(tag, self.paths.run(f), j) {
                        // The flight is in segment `i` or, on the leg from centre `i` past
                        // its middle, in segment `i + 1`, whose window began when the plan
                        // had it leave `i`: those windows keep their start (the next one
                        // only if begun). Moving it later would leave the flight in a
                        // segment before its window, where another flight's may be held.
                        // Later windows it cannot be in yet: they move whole (and stay
                        // apart from its earlier windows of the same segment).
                        let keep = j == i || (j == i + 1 && a <= now);
                        let start = if keep { a } else { a.saturating_add(late) };
                        let _ = moves.push((s, a, start, b.saturating_add(late)));
                    }
                }
                match self.policy.table.retime(tag, &moves, headway_ticks) {
                    Ok(()) => {
                        let (from, ticks) = (i as u16, late);
                        late = 0;
                        ev.emit(Event::Retimed { uas, from, ticks });
                        if let Some(Some(f)) = self.flights.get_mut(slot) {
                            f.flags &= !Flight::CONFLICT;
                        }
                    }
                    Err(crate::reservations::ReserveError::Conflict { segment, held }) => {
                        let with = self.uas_of_tag(held.owner).unwrap_or(0);
                        if let Some(Some(f)) = self.flights.get_mut(slot) {
                            if f.flags & Flight::CONFLICT == 0 {
                                f.flags |= Flight::CONFLICT;
                                ev.emit(Event::Conflict { uas, segment, with });
                            }
                        }
                    }
                    Err(_) => {}
                }
            }
            let late_s = late as f32 * tick_ms as f32 / 1000.0;
            let standing = motion::judge(was, late_s, tol, cont);
            if standing == was {
                continue;
            }
            if let Some(Some(f)) = self.flights.get_mut(slot) {
                f.set_conformance(standing);
            }
            ev.emit(standing_event(uas, standing, late_s));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::supervisor::tests::*;
    use proptest::prelude::*;

    type Tw = Supervisor<12, 6, 12, 4, TimeWindows<12, 96, 512>>;

    /// What the model test does to a supervisor reserving in time.
    #[derive(Clone, Debug)]
    enum Op {
        /// A new UAS asks from segment `start` to `goal` (each modulo the segments).
        Submit {
            start: u16,
            goal: u16,
            fixed_wing: bool,
        },
        /// The clock moves one step (refused past a release step, as it should be).
        Step,
        /// Flight `which` (modulo the flights) lands.
        Arrive { which: u16 },
        /// Flight `which` reports `by` metres more (late, mostly: re-timed).
        Progress { which: u16, by: u16 },
    }

    fn op() -> impl Strategy<Value = Op> {
        prop_oneof![
            3 => (any::<u16>(), any::<u16>(), any::<bool>())
                .prop_map(|(start, goal, fixed_wing)| Op::Submit { start, goal, fixed_wing }),
            1 => Just(Op::Step),
            1 => any::<u16>().prop_map(|which| Op::Arrive { which }),
            1 => (any::<u16>(), any::<u16>()).prop_map(|(which, by)| Op::Progress { which, by }),
        ]
    }

    /// One case: the supervisor, its graph and settings, and what happened.
    struct Run<'g> {
        s: Box<Tw>,
        g: GraphView<'g>,
        cfg: Config,
        headway: u32,
        next_uas: UasId,
        /// Allocations checked against the brute force, re-timings seen.
        checked: usize,
        retimed: usize,
    }

    impl Run<'_> {
        fn flight_of(&self, which: u16) -> Option<UasId> {
            let uas: StdVec<UasId> = self.s.flights().map(|f| f.request.uas).collect();
            uas.get(usize::from(which) % uas.len().max(1)).copied()
        }

        /// Applies `op`; a submit's outcome is checked against a brute-force time-expanded
        /// search over the windows held before it (take-off within the wait, hovering only
        /// for a multirotor).
        fn apply(&mut self, op: Op) -> Result<(), TestCaseError> {
            let (g, n) = (self.g, self.g.segment_count());
            let mut ev = TestOutbox::new();
            match op {
                Op::Submit {
                    start,
                    goal,
                    fixed_wing,
                } => {
                    let req = Request {
                        uas: self.next_uas,
                        start: u32::from(start) % n,
                        goal: u32::from(goal) % n,
                        submitted: self.s.now(),
                        speed_cm_s: 0,
                        airframe: if fixed_wing {
                            Airframe::FIXED_WING
                        } else {
                            Airframe::MULTIROTOR
                        },
                    };
                    self.next_uas += 1;
                    // The windows held before, in a table of their own.
                    let mut t = ReservationTable::<12, 96>::new();
                    let uas: StdVec<UasId> = self.s.flights().map(|f| f.request.uas).collect();
                    for (i, &u) in uas.iter().enumerate() {
                        for w in self.s.windows_of(u) {
                            prop_assert_eq!(t.reserve(i as u8 + 1, [w].into_iter()), Ok(()));
                        }
                    }
                    let mut ask = time_ask(&self.cfg, self.s.now(), 2, req).unwrap();
                    ask.horizon = ask.latest_takeoff.saturating_add(80);
                    let want = crate::sipp::tests::brute_force(&g, &t, &ask);
                    match self.s.submit(&g, req).unwrap() {
                        RequestReply::Allocated { .. } => {
                            let last = self.s.windows_of(req.uas).last().unwrap();
                            let arrival = last.2.saturating_sub(1);
                            self.checked += 1;
                            match want {
                                Some(w) => prop_assert_eq!(arrival, w),
                                None => prop_assert!(arrival > ask.horizon),
                            }
                            let first = self.s.windows_of(req.uas).next().unwrap();
                            prop_assert!(first.1 >= ask.now && first.1 <= ask.latest_takeoff);
                        }
                        RequestReply::Queued | RequestReply::Rejected(Rejected::NoPath) => {
                            prop_assert_eq!(want, None)
                        }
                        RequestReply::Rejected(_) => {}
                    }
                }
                Op::Step => {
                    let k = self.s.now().saturating_add(1);
                    match self.s.step(&g, k, &mut ev) {
                        Ok(_) | Err(CommandError::SkipsReleaseStep { .. }) => {}
                        Err(e) => prop_assert!(false, "step: {:?}", e),
                    }
                    self.retimed += ev
                        .iter()
                        .filter(|e| matches!(e, Event::Retimed { .. }))
                        .count();
                }
                Op::Arrive { which } => {
                    if let Some(u) = self.flight_of(which) {
                        let _ = self.s.arrived(u);
                    }
                }
                Op::Progress { which, by } => {
                    if let Some(u) = self.flight_of(which) {
                        let m = self.s.flight(u).map_or(0.0, |f| f.reported_m) + f32::from(by % 8);
                        let _ = self.s.progress_m(&g, u, m);
                    }
                }
            }
            Ok(())
        }

        /// After every operation, late flights re-timed or not: no two flights' windows of
        /// a segment come within the headway of each other.
        fn check(&self) -> Result<(), TestCaseError> {
            let s = &self.s;
            let all: StdVec<(UasId, (Seg, Tick, Tick))> = s
                .flights()
                .flat_map(|f| s.windows_of(f.request.uas).map(move |w| (f.request.uas, w)))
                .collect();
            for (i, &(u, (seg, a0, a1))) in all.iter().enumerate() {
                for &(v, (t, b0, b1)) in &all[i + 1..] {
                    if u != v && seg == t {
                        prop_assert!(
                            a1.saturating_add(self.headway) <= b0
                                || b1.saturating_add(self.headway) <= a0,
                            "segment {}: UAS {} [{}, {}) and UAS {} [{}, {})",
                            seg,
                            u,
                            a0,
                            a1,
                            v,
                            b0,
                            b1
                        );
                    }
                }
            }
            Ok(())
        }
    }

    /// Reserving in time, on small random graphs: every allocation arrives as early as a
    /// brute-force time-expanded search allows, a request that waits or is refused for want
    /// of a plan has none ([`Run::apply`]), and windows stay apart ([`Run::check`]).
    #[test]
    fn time_windows_allocate_the_earliest_arrival_and_keep_flights_apart() {
        let strategy = (
            3usize..8,
            proptest::collection::vec((any::<u16>(), any::<u16>()), 4..30),
            proptest::collection::vec((0f32..40.0, 0f32..40.0), 8),
            proptest::collection::vec(op(), 1..40),
            0u32..3,
        );
        // How often the interesting things happened, over all cases.
        let (checked, retimed) = (core::cell::Cell::new(0), core::cell::Cell::new(0));
        // A fixed seed and a random one, half the cases each (`seeded_proptest!`).
        let config = || ProptestConfig::with_cases(150);
        for config in [
            skyroad_shared::seeded_proptest_config!(fixed, config()),
            skyroad_shared::seeded_proptest_config!(random, config()),
        ] {
            proptest::test_runner::TestRunner::new(config)
                .run(&strategy, |(n, edges, centres, ops, headway)| {
                    let centres: StdVec<[f32; 2]> = centres.iter().map(|&(x, y)| [x, y]).collect();
                    let bytes = random_graph(n, &edges, &centres);
                    let g = GraphView::from_bytes(&bytes).unwrap();
                    let cfg = Config {
                        n_t: 5,
                        motion: Motion::Physical,
                        no_path: NoPathPolicy::Wait { max_wait: 6 },
                        reservation: Reservation::TimeWindows {
                            tick_ms: 500,
                            headway_ticks: headway,
                        },
                        ..Config::DEFAULT
                    };
                    let mut run = Run {
                        s: Box::new(Tw::new(cfg)),
                        g,
                        cfg,
                        headway,
                        next_uas: 1,
                        checked: 0,
                        retimed: 0,
                    };
                    run.s.attach(&g).unwrap();
                    for op in ops {
                        run.apply(op)?;
                        run.check()?;
                    }
                    checked.set(checked.get() + run.checked);
                    retimed.set(retimed.get() + run.retimed);
                    Ok(())
                })
                .unwrap();
        }
        std::println!(
            "allocations checked {}, re-timings {}",
            checked.get(),
            retimed.get()
        );
        assert!(checked.get() > 300 && retimed.get() > 100);
    }
}
