//! Safe interval path planning (SIPP; Phillips and Likhachev 2011) over the segment graph and
//! a [`ReservationTable`]: the earliest-arrival plan of a flight that may wait on the ground
//! before take-off and hover in a segment (a multirotor), without sharing a tick of any
//! segment with a window already held (the `TimeWindows` policy's search).
//!
//! # The plan and the windows it holds
//! Time is in ticks of reserving in time ([`Tick`], `dt` seconds each: several to a
//! supervisor step; the names below say "step" for one of them, as the search knows no
//! other). Crossing from segment `a`'s centre to `b`'s takes
//! `d(a, b) = max(1, ceil(metric(c_a, c_b) / (v dt)))` ticks ([`steps_between`]). A plan is a path
//! `s_0 .. s_n` with arrival times `T_i` at the centres and departures `D_i >= T_i` (hovering
//! when later), `T_{i+1} = D_i + d(s_i, s_{i+1})`; `T_0 >= now` (a later take-off is ground
//! delay). The flight holds `s_0` over `[T_0, T_1)`, each `s_i` over `[D_{i-1}, T_{i+1})` (from
//! leaving the previous centre to reaching the next one: both segments during a crossing) and
//! the goal over `[D_{n-1}, T_n + 1)`, each widened by the headway `h` on both sides
//! ([`Plan::windows`]). A plan is valid when none of its windows shares a step with a held
//! one.
//!
//! # The search
//! A state is a segment and one of its safe intervals (the gaps between held windows); its
//! value the earliest arrival at the centre within that interval. With hovering, an earlier
//! arrival is never worse (the flight can wait), so one value per state is enough. A flight
//! that cannot hover ([`Ask::hover`] false: a fixed wing) leaves each centre on arrival, and
//! a later arrival can fit a gap an earlier one misses, so its states are (segment, arrival
//! step) instead, every take-off step up to [`Ask::latest_takeoff`] one of them: exact, and
//! bounded by the scratch and the budget. A* over
//! these states with `f = T + floor(bound / (v dt))` (the horizontal-plus-climb and landmark bounds in
//! steps: consistent, as `d` rounds up) finds the earliest arrival at the goal. From a state
//! `(a, [i0, i1), T_a)` to a safe interval `[j0, j1)` of a successor `b`, the earliest
//! departure is `D = max(T_a, j0 + h)` (so `b`'s window starts inside the gap; `j0 = 0` has no
//! window before it and needs no headway); the move is
//! possible when `a` stays free until the flight reaches `b` (`D + d + h <= i1`) and `b` at
//! least one step after (`D + d + 1 + h <= j1`).
//!
//! Scratch: [`SippScratch`], 32 bytes a state (`STATES` of them) plus 5 bytes a segment (its
//! first state and its heuristic, computed once per search; [`SippScratch::BYTES`]); more
//! states than that is the typed [`SippError::StatesFull`].
//!
//! The supervisor's `TimeWindows` policy calls it (`supervisor/windows.rs`), and re-times
//! late flights there.

use heapless::Vec;
use skyroad_shared::GraphView;

use crate::astar::{heuristic, metric, Alt, Seg};
use crate::radix::{RadixHeap, CLOSED};
use crate::reservations::ReservationTable;
use crate::time::Tick;

const NONE: u16 = u16::MAX;

/// Steps from `a`'s centre to `b`'s at `speed_m_s`, steps of `dt_s` seconds: at least 1.
pub fn steps_between(g: &GraphView<'_>, a: Seg, b: Seg, speed_m_s: f32, dt_s: f32) -> u32 {
    let (ca, cb) = (
        g.center(u32::from(a)).unwrap_or([0.0; 3]),
        g.center(u32::from(b)).unwrap_or([0.0; 3]),
    );
    crossing_steps(ca, cb, speed_m_s * dt_s)
}

/// [`steps_between`] from the two centres and the metres flown a step.
#[inline]
fn crossing_steps(ca: [f32; 3], cb: [f32; 3], per_step: f32) -> u32 {
    if per_step.is_nan() || per_step <= 0.0 {
        return u32::MAX;
    }
    // `as` saturates: a crossing longer than u32::MAX steps is u32::MAX.
    ceil_steps(metric(ca, cb) / per_step).max(1)
}

/// `ceil(x)` as a tick for `x >= 0` (`as` saturates: NaN is 0, past `u32::MAX` is it): a
/// conversion and a compare (VCVT on the FPU), where libm's `ceilf` takes its bits apart in
/// about twenty instructions, on every successor a search looks at.
#[inline]
fn ceil_steps(x: f32) -> u32 {
    let t = x as u32;
    if (t as f32) < x {
        t.saturating_add(1)
    } else {
        t
    }
}

/// What a flight asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ask {
    /// Start segment.
    pub start: Seg,
    /// Goal segment.
    pub goal: Seg,
    /// Earliest take-off tick.
    pub now: Tick,
    /// Speed, m/s (> 0).
    pub speed_m_s: f32,
    /// A tick, seconds (> 0).
    pub dt_s: f32,
    /// Ticks kept clear before and after each window.
    pub headway: u32,
    /// Latest arrival at the goal considered (the search gives up past it).
    pub horizon: Tick,
    /// Latest take-off (the most ground delay the flight accepts is `latest_takeoff - now`).
    pub latest_takeoff: Tick,
    /// Whether the flight may hover (wait in a segment): a multirotor can, a fixed wing not.
    pub hover: bool,
}

/// Why no plan was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SippError {
    /// Start or goal is not a segment of the graph (or past the scratch).
    NotASegment,
    /// Speed or step not a positive number.
    BadSpeed,
    /// No valid plan arrives by the horizon.
    NoPlan,
    /// More states than the scratch holds.
    StatesFull,
    /// The expansion budget ran out.
    BudgetExhausted,
    /// The plan has more segments than the path capacity.
    PathTooLong,
}

/// A plan: segments with their arrival and departure ticks.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Plan<const P: usize> {
    /// The path, start first.
    pub path: Vec<Seg, P>,
    /// Arrival at each segment's centre.
    pub arrive: Vec<Tick, P>,
    /// Departure from each segment's centre (the goal's is its arrival).
    pub depart: Vec<Tick, P>,
}

impl<const P: usize> Plan<P> {
    /// The windows the plan holds, `(segment, start, end)`, headway included (see the
    /// module documentation).
    pub fn windows(&self, headway: u32) -> impl Iterator<Item = (Seg, Tick, Tick)> + Clone + '_ {
        let n = self.path.len();
        (0..n).map(move |i| {
            let at = |v: &Vec<Tick, P>, j: usize| v.get(j).copied().unwrap_or(Tick::ZERO);
            let start = if i == 0 {
                at(&self.arrive, 0)
            } else {
                at(&self.depart, i - 1)
            };
            let end = if i + 1 < n {
                at(&self.arrive, i + 1)
            } else {
                at(&self.arrive, i).saturating_add(1)
            };
            (
                self.path.get(i).copied().unwrap_or(0),
                start.saturating_sub(headway),
                end.saturating_add(headway),
            )
        })
    }
}

#[derive(Clone, Copy)]
struct State {
    seg: Seg,
    /// The safe interval `[from, until)` the state lies in.
    from: Tick,
    until: Tick,
    /// Earliest arrival at the centre found.
    arrive: Tick,
    /// Departure from the parent (the start of this segment's window, before headway).
    entered: Tick,
    parent: u16,
    /// Next state of the same segment in this search. (Whether it was expanded is its key in
    /// the open list: [`CLOSED`].)
    next: u16,
}

const ZERO: State = State {
    seg: 0,
    from: Tick::ZERO,
    until: Tick::ZERO,
    arrive: Tick::ZERO,
    entered: Tick::ZERO,
    parent: 0,
    next: 0,
};

const BLANK: State = State {
    seg: 0,
    from: Tick::ZERO,
    until: Tick::ZERO,
    arrive: Tick::ZERO,
    entered: Tick::ZERO,
    parent: NONE,
    next: NONE,
};

/// Working memory of a SIPP search: `STATES` states, `SEGS` segments.
#[derive(Clone)]
pub struct SippScratch<const SEGS: usize, const STATES: usize> {
    states: [State; STATES],
    len: usize,
    /// Per segment touched in this search (where `stamp` matches): its first state (or
    /// `NONE`) and its heuristic, steps to the goal (capped at `u16::MAX`: still a lower
    /// bound), computed once per search and segment.
    first: [u16; SEGS],
    h: [u16; SEGS],
    stamp: [u8; SEGS],
    generation: u8,
    /// Open list: the states not yet expanded by f (`arrive + h`, steps), a [`RadixHeap`]: of
    /// equal f the state reached last is expanded first. An improved state's f is lowered in
    /// place.
    open: RadixHeap<STATES>,
}

impl<const SEGS: usize, const STATES: usize> Default for SippScratch<SEGS, STATES> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const SEGS: usize, const STATES: usize> SippScratch<SEGS, STATES> {
    /// Bytes of RAM the scratch occupies.
    pub const BYTES: usize = core::mem::size_of::<Self>();

    /// Fresh scratch.
    pub const fn new() -> Self {
        // All zero bytes (a static of it, or of a supervisor holding it, goes in `.bss`): a
        // state is written before it is read, and `first` is read only where `stamp` says
        // this search wrote it.
        Self {
            states: [ZERO; STATES],
            len: 0,
            first: [0; SEGS],
            h: [0; SEGS],
            stamp: [0; SEGS],
            generation: 0,
            open: RadixHeap::new(),
        }
    }

    /// Marks `s` touched by this search (no state yet) and returns its heuristic, computing
    /// it with `h` the first time.
    fn touch(&mut self, s: Seg, h: impl FnOnce() -> u32) -> u32 {
        let i = usize::from(s);
        if self.stamp.get(i) == Some(&self.generation) {
            return self.h.get(i).copied().map_or(0, u32::from);
        }
        let v = h().min(u32::from(u16::MAX)) as u16;
        if let (Some(st), Some(fi), Some(hv)) = (
            self.stamp.get_mut(i),
            self.first.get_mut(i),
            self.h.get_mut(i),
        ) {
            *st = self.generation;
            *fi = NONE;
            *hv = v;
        }
        u32::from(v)
    }

    /// The first state of `s`, which this search has touched ([`SippScratch::touch`]: both
    /// callers of [`SippScratch::reach`] touch the segment first, so its `first` is this
    /// search's and the stamp need not be read again).
    fn first_of(&self, s: Seg) -> u16 {
        let i = usize::from(s);
        debug_assert_eq!(self.stamp.get(i), Some(&self.generation));
        self.first.get(i).copied().unwrap_or(NONE)
    }

    /// The state of `s` in the safe interval starting at `from`, if reached.
    fn find(&self, s: Seg, from: Tick) -> Option<u16> {
        let mut at = self.first_of(s);
        while let Some(st) = self.states.get(usize::from(at)) {
            if st.from == from {
                return Some(at);
            }
            at = st.next;
        }
        None
    }

    /// Records reaching `s`'s safe interval `[from, until)` at `arrive`, having left the
    /// parent at `entered`; keeps the earlier of two arrivals.
    #[allow(clippy::too_many_arguments)]
    fn reach(
        &mut self,
        s: Seg,
        (from, until): (Tick, Tick),
        arrive: Tick,
        entered: Tick,
        parent: u16,
        f: Tick,
    ) -> Result<(), SippError> {
        let (i, queued) = match self.find(s, from) {
            Some(i) => {
                let st = self.states.get(usize::from(i)).copied().unwrap_or(BLANK);
                if st.arrive <= arrive || self.open.key(usize::from(i)) == CLOSED {
                    return Ok(());
                }
                (i, true)
            }
            None => {
                if self.len >= STATES || self.len >= usize::from(NONE) {
                    return Err(SippError::StatesFull);
                }
                let i = self.len as u16;
                self.len += 1;
                // `s` was touched (its heuristic known): link the state in.
                let next = self.first_of(s);
                if let Some(fi) = self.first.get_mut(usize::from(s)) {
                    *fi = i;
                }
                if let Some(st) = self.states.get_mut(usize::from(i)) {
                    st.next = next;
                }
                (i, false)
            }
        };
        if let Some(st) = self.states.get_mut(usize::from(i)) {
            let next = st.next;
            *st = State {
                seg: s,
                from,
                until,
                arrive,
                entered,
                parent,
                next,
            };
        }
        // A key of `CLOSED` would read as expanded: a saturated f stays just below it.
        let f = f.get().min(CLOSED - 1);
        if queued {
            self.open.decrease(i, f);
        } else {
            self.open.push(i, f);
        }
        Ok(())
    }

    /// The earliest-arrival plan for `ask` around the windows of `table` (see the module
    /// documentation), or why there is none. Only segments for which `usable` is true are
    /// entered (the supervisor's closed ones are not); an unusable start or goal is
    /// [`SippError::NoPlan`].
    pub fn search<const CAP: usize, const P: usize>(
        &mut self,
        g: &GraphView<'_>,
        table: &ReservationTable<SEGS, CAP>,
        ask: &Ask,
        usable: impl Fn(Seg) -> bool,
        budget: u32,
    ) -> Result<Plan<P>, SippError> {
        let n = g.segment_count();
        let in_graph = |s: Seg| u32::from(s) < n && usize::from(s) < SEGS;
        if !in_graph(ask.start) || !in_graph(ask.goal) {
            return Err(SippError::NotASegment);
        }
        if !usable(ask.start) || !usable(ask.goal) {
            return Err(SippError::NoPlan);
        }
        let ok = |s: Seg| in_graph(s) && usable(s);
        let per_step = ask.speed_m_s * ask.dt_s;
        if per_step.is_nan() || per_step <= 0.0 || per_step.is_infinite() {
            return Err(SippError::BadSpeed);
        }
        self.len = 0;
        self.open.clear();
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.stamp = [0; SEGS];
            self.generation = 1;
        }
        let goal_c = g.center(u32::from(ask.goal)).unwrap_or([0.0; 3]);
        let landmarks = g.landmarks().map(|l| Alt::new(l, u32::from(ask.goal)));
        let h_steps = |s: Seg, c: [f32; 3]| -> u32 {
            let mut m = heuristic(c, goal_c);
            if let Some(alt) = &landmarks {
                // Not `f32::max`: its NaN rule makes it a libm call on the MCU.
                let b = alt.bound(s);
                if b > m {
                    m = b;
                }
            }
            // Rounded down: a lower bound on the steps left, and consistent with `d`, which
            // rounds up.
            // `as` truncates, which is the floor of a bound that is never negative.
            (m / per_step) as u32
        };
        let hw = ask.headway;
        // A window's last tick and the headway after it (saturating: a headway of u32::MAX
        // ticks is nonsense, not a panic).
        let hw1 = hw.saturating_add(1);
        // The first step a window may start in the gap from `from`: `hw` after the held
        // window before it (none before step 0, where the headway is cut off).
        let opens = |from: Tick| {
            if from == Tick::ZERO {
                Tick::ZERO
            } else {
                from.saturating_add(hw)
            }
        };
        let latest = ask.latest_takeoff.min(ask.horizon);
        let start_c = g.center(u32::from(ask.start)).unwrap_or([0.0; 3]);
        let h_start = self.touch(ask.start, || h_steps(ask.start, start_c));
        for (from, until) in table.safe_intervals(ask.start) {
            let t0 = ask.now.max(opens(from));
            if t0 >= until || t0 > latest {
                continue;
            }
            if ask.hover {
                // Hovering over the start is as good as a later take-off in the same gap.
                let f = t0.saturating_add(h_start);
                self.reach(ask.start, (from, until), t0, t0, NONE, f)?;
            } else {
                // Without hovering each take-off step is its own state (keyed by it).
                for t in t0.get()..until.min(latest.saturating_add(1)).get() {
                    let t = Tick(t);
                    let f = t.saturating_add(h_start);
                    self.reach(ask.start, (t, until), t, t, NONE, f)?;
                }
            }
        }
        let mut expansions = 0u32;
        while let Some((i, _)) = self.open.pop() {
            let Some(st) = self.states.get(usize::from(i)).copied() else {
                break;
            };
            if st.seg == ask.goal && st.arrive.saturating_add(hw1) <= st.until {
                return self.plan(i);
            }
            if expansions >= budget {
                return Err(SippError::BudgetExhausted);
            }
            expansions += 1;
            // Each centre read once an expansion and once a successor.
            let ca = g.center(u32::from(st.seg)).unwrap_or([0.0; 3]);
            for b in g.successors(u32::from(st.seg)) {
                let Ok(b) = Seg::try_from(b) else { continue };
                if !ok(b) {
                    continue;
                }
                let cb = g.center(u32::from(b)).unwrap_or([0.0; 3]);
                let d = crossing_steps(ca, cb, per_step);
                // Once per segment and search: the bound reads a landmark row.
                let h_b = self.touch(b, || h_steps(b, cb));
                for (j0, j1) in table.safe_intervals(b) {
                    let dep = st.arrive.max(opens(j0));
                    // Without hovering the flight leaves on arrival: only the gap it enters
                    // then will do.
                    if !ask.hover && dep != st.arrive {
                        break;
                    }
                    let arrive = dep.saturating_add(d);
                    // `a` free until the flight reaches `b`: later gaps of `b` only start
                    // later, so none of them fits either.
                    if arrive.saturating_add(hw) > st.until {
                        break;
                    }
                    if arrive.saturating_add(hw1) > j1 || arrive > ask.horizon {
                        continue;
                    }
                    let f = arrive.saturating_add(h_b);
                    // A flight that cannot wait is not better off arriving earlier (it may
                    // miss a gap a later arrival fits): its states are keyed by arrival.
                    let key = if ask.hover { j0 } else { arrive };
                    self.reach(b, (key, j1), arrive, dep, i, f)?;
                }
            }
        }
        Err(SippError::NoPlan)
    }

    /// Walks the parents back from state `last` into a plan.
    fn plan<const P: usize>(&self, last: u16) -> Result<Plan<P>, SippError> {
        let mut len = 0usize;
        let mut at = last;
        while let Some(st) = self.states.get(usize::from(at)) {
            len += 1;
            if len > STATES {
                break;
            }
            at = st.parent;
        }
        if len > P {
            return Err(SippError::PathTooLong);
        }
        let mut plan = Plan {
            path: Vec::new(),
            arrive: Vec::new(),
            depart: Vec::new(),
        };
        for _ in 0..len {
            let _ = (
                plan.path.push(0),
                plan.arrive.push(Tick::ZERO),
                plan.depart.push(Tick::ZERO),
            );
        }
        let mut at = last;
        let mut depart_here = None;
        for i in (0..len).rev() {
            let Some(st) = self.states.get(usize::from(at)).copied() else {
                break;
            };
            if let (Some(p), Some(a), Some(d)) = (
                plan.path.get_mut(i),
                plan.arrive.get_mut(i),
                plan.depart.get_mut(i),
            ) {
                *p = st.seg;
                *a = st.arrive;
                *d = depart_here.unwrap_or(st.arrive);
            }
            depart_here = Some(st.entered);
            at = st.parent;
        }
        Ok(plan)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::astar::tests::random_graph;
    use proptest::prelude::*;
    extern crate std;
    use std::collections::BTreeMap;
    use std::vec::Vec as StdVec;

    type Table = ReservationTable<12, 64>;

    /// The earliest arrival by brute force over every (segment, arrival, window start)
    /// with every departure up to the horizon: the model of the module documentation
    /// written out directly, without safe intervals.
    pub(crate) fn brute_force<const S: usize, const C: usize>(
        g: &GraphView<'_>,
        t: &ReservationTable<S, C>,
        ask: &Ask,
    ) -> Option<Tick> {
        let hw = ask.headway;
        let free = |s: Seg, a: Tick, b: Tick| {
            t.conflict(s, a.saturating_sub(hw), b.saturating_add(hw))
                .is_none()
        };
        // (segment, arrival, window start before headway) -> reached.
        let mut seen: BTreeMap<(Seg, Tick, Tick), ()> = BTreeMap::new();
        let mut frontier: StdVec<(Seg, Tick, Tick)> = (ask.now.0
            ..=ask.latest_takeoff.min(ask.horizon).0)
            .map(|t0| (ask.start, Tick(t0), Tick(t0)))
            .collect();
        let mut best: Option<Tick> = None;
        while let Some((a, ta, ea)) = frontier.pop() {
            if seen.insert((a, ta, ea), ()).is_some() {
                continue;
            }
            if a == ask.goal && free(a, ea, ta.saturating_add(1)) {
                best = Some(best.map_or(ta, |b: Tick| b.min(ta)));
            }
            for b in g.successors(u32::from(a)) {
                let b = b as Seg;
                let d = steps_between(g, a, b, ask.speed_m_s, ask.dt_s);
                let last = if ask.hover { ask.horizon } else { ta };
                for dep in (ta.0..=last.0).map(Tick) {
                    let tb = dep.saturating_add(d);
                    if tb > ask.horizon {
                        break;
                    }
                    // `a` held from its window start until the flight reaches `b`.
                    if !free(a, ea, tb) {
                        break;
                    }
                    frontier.push((b, tb, dep));
                }
            }
        }
        best
    }

    /// A line 0 -> 1 -> 2, centres 10 m apart at 10 m/s: one step a crossing. Segment 1 is
    /// held over steps 1..10, so the flight cannot cross it first (its window would be
    /// [0, 2)); it waits (on the ground or hovering over 0) and holds 1 from step 10.
    #[test]
    fn a_flight_waits_for_a_held_segment_and_keeps_clear_of_it() {
        let centres = [[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]];
        let bytes = random_graph(3, &[(0, 1), (1, 2)], &centres);
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut t = Table::new();
        let ask = Ask {
            start: 0,
            goal: 2,
            now: Tick(0),
            speed_m_s: 10.0,
            dt_s: 1.0,
            headway: 0,
            horizon: Tick(100),
            latest_takeoff: Tick(100),
            hover: true,
        };
        let mut scratch = SippScratch::<12, 64>::new();
        let free = scratch
            .search::<64, 8>(&g, &t, &ask, |_| true, 1000)
            .unwrap();
        assert_eq!(free.arrive.as_slice(), [Tick(0), Tick(1), Tick(2)]);
        t.reserve(7, [(1, Tick(1), Tick(10))].into_iter()).unwrap();
        let plan = scratch
            .search::<64, 8>(&g, &t, &ask, |_| true, 1000)
            .unwrap();
        assert_eq!(plan.arrive.last(), Some(&Tick(12)));
        assert_eq!(plan.depart[0], Tick(10));
        assert!(plan
            .windows(0)
            .all(|(s, a, b)| t.conflict(s, a, b).is_none()));
        // A fixed wing cannot hover over 0: it waits on the ground and takes off at 10. Each
        // take-off step is a state: 100 of them would not fit these 64 (a typed refusal).
        let fixed = Ask {
            hover: false,
            ..ask
        };
        assert_eq!(
            scratch.search::<64, 8>(&g, &t, &fixed, |_| true, 1000),
            Err(SippError::StatesFull)
        );
        let fixed = Ask {
            latest_takeoff: Tick(20),
            ..fixed
        };
        let plan = scratch
            .search::<64, 8>(&g, &t, &fixed, |_| true, 1000)
            .unwrap();
        assert_eq!(plan.arrive.as_slice(), [Tick(10), Tick(11), Tick(12)]);
        assert_eq!(plan.depart, plan.arrive);
        // Unless it may not wait that long on the ground.
        let fixed = Ask {
            latest_takeoff: Tick(5),
            ..fixed
        };
        assert_eq!(
            scratch.search::<64, 8>(&g, &t, &fixed, |_| true, 1000),
            Err(SippError::NoPlan)
        );
        // With two steps of headway the window of 1 starts at 12, so it arrives at 14.
        let ask = Ask { headway: 2, ..ask };
        let plan = scratch
            .search::<64, 8>(&g, &t, &ask, |_| true, 1000)
            .unwrap();
        assert_eq!(plan.arrive.last(), Some(&Tick(14)));
        assert!(plan
            .windows(2)
            .all(|(s, a, b)| t.conflict(s, a, b).is_none()));
        // Held for good from step 1: no plan by the horizon.
        t.reserve(8, [(1, Tick(10), Tick(200))].into_iter())
            .unwrap();
        assert_eq!(
            scratch.search::<64, 8>(&g, &t, &ask, |_| true, 1000),
            Err(SippError::NoPlan)
        );
    }

    #[test]
    fn thirty_seven_bytes_a_state_and_three_a_segment() {
        const { assert!(SippScratch::<16_384, 8_192>::BYTES <= 32 * 8_192 + 5 * 16_384 + 120) };
    }

    skyroad_shared::seeded_proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        /// On small random graphs with random held windows, SIPP's arrival equals the brute
        /// force's earliest, and its plan's windows are free (the table takes them).
        #[test]
        fn earliest_arrival_equals_brute_force(
            n in 2usize..8,
            edges in proptest::collection::vec((any::<u16>(), any::<u16>()), 1..30),
            centres in proptest::collection::vec((0f32..40.0, 0f32..40.0), 8),
            held in proptest::collection::vec((0u16..12, 0u32..30, 1u32..8), 0..12),
            s in any::<u16>(), goal in any::<u16>(),
            now in 0u32..5, headway in 0u32..2,
            hover in any::<bool>(), delay in 0u32..40,
            floors in 1usize..3,
        ) {
            let centres: StdVec<[f32; 2]> = centres.iter().map(|&(x, y)| [x, y]).collect();
            // On one floor or two (hops priced as flown, the heuristic with the climb).
            let bytes =
                crate::astar::tests::random_floors_with_landmarks(n, &edges, &centres, 0, floors);
            let g = GraphView::from_bytes(&bytes).unwrap();
            let mut t = Table::new();
            for (i, &(seg, a, d)) in held.iter().enumerate() {
                let _ = t.reserve(i as u8 + 100, [(seg % n as u16, Tick(a), Tick(a + d))].into_iter());
            }
            let ask = Ask {
                start: s % n as u16,
                goal: goal % n as u16,
                now: Tick(now),
                speed_m_s: 10.0,
                dt_s: 1.0,
                headway,
                horizon: Tick(40),
                latest_takeoff: Tick(now + delay),
                hover,
            };
            let mut scratch = SippScratch::<12, 256>::new();
            let ours = scratch.search::<64, 64>(&g, &t, &ask, |_| true, 100_000);
            let want = brute_force(&g, &t, &ask);
            match (ours, want) {
                (Ok(plan), Some(best)) => {
                    prop_assert_eq!(*plan.arrive.last().unwrap(), best);
                    prop_assert_eq!(plan.path[0], ask.start);
                    prop_assert_eq!(*plan.path.last().unwrap(), ask.goal);
                    prop_assert!(plan.arrive[0] >= Tick(now));
                    prop_assert!(plan.arrive[0] <= Tick(now + delay));
                    for i in 0..plan.path.len() {
                        prop_assert!(plan.depart[i] >= plan.arrive[i]);
                        if !hover {
                            prop_assert_eq!(plan.depart[i], plan.arrive[i]);
                        }
                        if i + 1 < plan.path.len() {
                            let (a, b) = (plan.path[i], plan.path[i + 1]);
                            prop_assert!(g.successors(u32::from(a)).any(|x| x == u32::from(b)));
                            prop_assert_eq!(plan.arrive[i + 1], plan.depart[i].saturating_add(steps_between(&g, a, b, 10.0, 1.0)));
                        }
                    }
                    // Its windows are free of every held one (merged per segment where the
                    // plan passes a segment twice).
                    for (seg, a, b) in plan.windows(headway) {
                        prop_assert_eq!(t.conflict(seg, a, b), None, "segment {} {}..{}", seg, a, b);
                    }
                }
                (Err(SippError::NoPlan), None) => {}
                (o, w) => prop_assert!(false, "sipp {:?}, brute force {:?}", o, w),
            }
        }
    }

    #[test]
    fn a_new_scratch_is_all_zero_bytes() {
        // A board's supervisor is a static of all zero bytes (in `.bss`, no image in
        // flash): its policy's `NEW` is built from this `new()`, which must stay all zeros.
        let s = SippScratch::<8, 4>::new();
        assert!(s.states.iter().all(|st| st.seg == 0
            && st.from == Tick::ZERO
            && st.until == Tick::ZERO
            && st.arrive == Tick::ZERO
            && st.entered == Tick::ZERO
            && st.parent == 0
            && st.next == 0));
        assert!(s.first.iter().chain(&s.h).all(|&v| v == 0));
        assert!(s.stamp.iter().all(|&v| v == 0) && s.generation == 0);
        assert_eq!((s.len, s.open.len()), (0, 0));
    }
}
