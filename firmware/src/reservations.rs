//! Reservations in time (the `TimeWindows` policy's table): per segment, the
//! windows of time flights hold it, sorted and never overlapping, in one fixed-capacity pool.
//!
//! A window is the half-open range of ticks ([`Tick`]) `[start, end)` during which one flight (its slot) may
//! be in the segment, headway included by whoever computes it. Each segment has a singly
//! linked list of windows sorted by start, threaded through [`ReservationTable`]'s pool of
//! `CAP` nodes; free nodes form a second list. Memory: 2 bytes a segment (list head) and 12
//! bytes a window ([`ReservationTable::BYTES`]); nothing is allocated, and a full pool is a
//! typed refusal ([`ReserveError::PoolFull`]) that changes nothing.
//!
//! What the search needs is the gaps: [`ReservationTable::safe_intervals`] yields a segment's
//! safe intervals (the maximal free tick ranges, the last one open-ended), the states of SIPP
//! (Phillips and Likhachev, "SIPP: Safe Interval Path Planning for Dynamic Environments",
//! 2011).

use crate::astar::Seg;
use crate::time::Tick;

/// No node (list end); node `i` is stored as `i + 1`.
const NIL: u16 = 0;

/// A flight's hold on a segment: ticks `start..end`, by flight slot `owner`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Window {
    /// First tick held.
    pub start: Tick,
    /// First tick no longer held (`end > start`).
    pub end: Tick,
    /// The flight's slot.
    pub owner: u8,
}

impl Window {
    /// Whether the two share a tick.
    pub fn overlaps(&self, start: Tick, end: Tick) -> bool {
        self.start < end && start < self.end
    }
}

/// Why windows were not reserved. Nothing changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ReserveError {
    /// The segment id is past the table's segments.
    NotASegment(Seg),
    /// An empty window (`end <= start`).
    Empty {
        /// The segment.
        segment: Seg,
    },
    /// The window overlaps one already held (or another of the same request).
    Conflict {
        /// The segment.
        segment: Seg,
        /// The window in the way.
        held: Window,
    },
    /// Not enough free windows in the pool.
    PoolFull {
        /// Windows asked for.
        needed: usize,
        /// Free in the pool.
        free: usize,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Node {
    start: Tick,
    end: Tick,
    next: u16,
    owner: u8,
}

const EMPTY: Node = Node {
    start: Tick::ZERO,
    end: Tick::ZERO,
    next: NIL,
    owner: 0,
};

/// Every segment's windows, sorted and disjoint, in a pool of `CAP` (at most 65 535).
#[derive(Clone)]
pub struct ReservationTable<const SEGS: usize, const CAP: usize> {
    head: [u16; SEGS],
    nodes: [Node; CAP],
    /// Freed nodes, linked through `next`.
    free: u16,
    /// Nodes `fresh..CAP` were never used (so a new table is all zero bytes, `.bss`).
    fresh: u16,
    used: usize,
}

impl<const SEGS: usize, const CAP: usize> Default for ReservationTable<SEGS, CAP> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const SEGS: usize, const CAP: usize> ReservationTable<SEGS, CAP> {
    const CAP_FITS: () = assert!(CAP < u16::MAX as usize, "CAP must be under 65 535");

    /// Bytes of RAM the table occupies.
    pub const BYTES: usize = core::mem::size_of::<Self>();

    /// An empty table, every node free.
    pub const fn new() -> Self {
        #[allow(clippy::let_unit_value)]
        let () = Self::CAP_FITS;
        Self {
            head: [NIL; SEGS],
            nodes: [EMPTY; CAP],
            free: NIL,
            fresh: 0,
            used: 0,
        }
    }

    /// Empties the table in place, as [`ReservationTable::new`] makes it (without building
    /// a new one on the stack: a table is tens of KiB). The nodes' bytes stay; every node is
    /// fresh again, and a fresh node is written whole before it is read.
    pub fn clear(&mut self) {
        self.head.fill(NIL);
        self.free = NIL;
        self.fresh = 0;
        self.used = 0;
    }

    /// Windows held.
    pub fn used(&self) -> usize {
        self.used
    }

    /// Windows free.
    pub fn free(&self) -> usize {
        CAP - self.used
    }

    fn node(&self, link: u16) -> Option<&Node> {
        usize::from(link)
            .checked_sub(1)
            .and_then(|i| self.nodes.get(i))
    }

    fn node_mut(&mut self, link: u16) -> Option<&mut Node> {
        usize::from(link)
            .checked_sub(1)
            .and_then(|i| self.nodes.get_mut(i))
    }

    /// Segment `s`'s windows in order of start.
    pub fn windows(&self, s: Seg) -> Windows<'_, SEGS, CAP> {
        Windows {
            table: self,
            at: self.head.get(usize::from(s)).copied().unwrap_or(NIL),
        }
    }

    /// The first window of `s` that shares a tick with `start..end`.
    pub fn conflict(&self, s: Seg, start: Tick, end: Tick) -> Option<Window> {
        self.windows(s)
            .take_while(|w| w.start < end)
            .find(|w| w.overlaps(start, end))
    }

    /// Segment `s`'s safe intervals: the maximal tick ranges `[from, until)` no window holds,
    /// in order, the last with `until == Tick::MAX` (open-ended).
    pub fn safe_intervals(&self, s: Seg) -> SafeIntervals<'_, SEGS, CAP> {
        SafeIntervals {
            windows: self.windows(s),
            from: Tick::ZERO,
            done: false,
        }
    }

    /// Reserves every `(segment, start, end)` for flight `owner`, or none: a window that is
    /// empty, names no segment, overlaps a held one or another of `wanted`, or more windows
    /// than the pool has free, is refused and the table left as it was.
    ///
    /// Each window is checked against the table and linked in at once, so that the later
    /// ones are checked against it too (one pass, where checking each against all before it
    /// took a pass each); a refusal unlinks those already in.
    #[inline(never)]
    pub fn reserve(
        &mut self,
        owner: u8,
        wanted: impl Iterator<Item = (Seg, Tick, Tick)> + Clone,
    ) -> Result<(), ReserveError> {
        let needed = wanted.clone().count();
        if needed > self.free() {
            // Refused either way: a window's own fault first, as below, else the pool.
            self.check(owner, wanted)?;
            return Err(ReserveError::PoolFull {
                needed,
                free: self.free(),
            });
        }
        for (i, (s, start, end)) in wanted.clone().enumerate() {
            if let Err(e) = self.check_one(s, start, end) {
                // Nothing of this owner overlapped these windows before (each was checked),
                // so the window of this owner starting there is the one linked above.
                for (t, a, _) in wanted.take(i) {
                    self.remove_where(t, |n| n.owner == owner && n.start == a);
                }
                return Err(e);
            }
            self.insert(s, start, end, owner);
        }
        Ok(())
    }

    /// Window `start..end` of `s` on its own: a segment, not empty, overlapping no window held.
    fn check_one(&self, s: Seg, start: Tick, end: Tick) -> Result<(), ReserveError> {
        if usize::from(s) >= SEGS {
            return Err(ReserveError::NotASegment(s));
        }
        if end <= start {
            return Err(ReserveError::Empty { segment: s });
        }
        match self.conflict(s, start, end) {
            Some(held) => Err(ReserveError::Conflict { segment: s, held }),
            None => Ok(()),
        }
    }

    /// The refusal [`ReservationTable::reserve`] gives `wanted` before the pool's, if any,
    /// without changing the table.
    fn check(
        &self,
        owner: u8,
        wanted: impl Iterator<Item = (Seg, Tick, Tick)> + Clone,
    ) -> Result<(), ReserveError> {
        for (i, (s, start, end)) in wanted.clone().enumerate() {
            self.check_one(s, start, end)?;
            // Two of this request on one segment (a path visits a segment once, but the
            // table does not rely on it).
            if let Some((_, a, b)) = wanted
                .clone()
                .take(i)
                .find(|&(t, a, b)| t == s && a < end && start < b)
            {
                return Err(ReserveError::Conflict {
                    segment: s,
                    held: Window {
                        start: a,
                        end: b,
                        owner,
                    },
                });
            }
        }
        Ok(())
    }

    /// Links a checked window into `s`'s list (a free node exists, nothing overlaps).
    fn insert(&mut self, s: Seg, start: Tick, end: Tick, owner: u8) {
        let new = match self.node(self.free).copied() {
            Some(n) => core::mem::replace(&mut self.free, n.next),
            None if usize::from(self.fresh) < CAP => {
                self.fresh += 1;
                self.fresh
            }
            None => return,
        };
        // The link that will point at the new node: the head, or the last window starting
        // before it.
        let mut prev: Option<u16> = None;
        let mut at = self.head.get(usize::from(s)).copied().unwrap_or(NIL);
        while let Some(w) = self.node(at) {
            if w.start >= start {
                break;
            }
            prev = Some(at);
            at = w.next;
        }
        if let Some(node) = self.node_mut(new) {
            *node = Node {
                start,
                end,
                next: at,
                owner,
            };
        }
        match prev {
            Some(p) => {
                if let Some(pn) = self.node_mut(p) {
                    pn.next = new;
                }
            }
            None => {
                if let Some(h) = self.head.get_mut(usize::from(s)) {
                    *h = new;
                }
            }
        }
        self.used += 1;
    }

    /// Drops the windows of `s` for which `drop` is true; how many.
    fn remove_where(&mut self, s: Seg, drop: impl Fn(&Node) -> bool) -> usize {
        let mut removed = 0;
        let mut prev: Option<u16> = None;
        let mut at = self.head.get(usize::from(s)).copied().unwrap_or(NIL);
        while let Some(n) = self.node(at).copied() {
            if drop(&n) {
                match prev {
                    Some(p) => {
                        if let Some(pn) = self.node_mut(p) {
                            pn.next = n.next;
                        }
                    }
                    None => {
                        if let Some(h) = self.head.get_mut(usize::from(s)) {
                            *h = n.next;
                        }
                    }
                }
                let free = self.free;
                if let Some(node) = self.node_mut(at) {
                    *node = Node {
                        next: free,
                        ..EMPTY
                    };
                }
                self.free = at;
                self.used -= 1;
                removed += 1;
            } else {
                prev = Some(at);
            }
            at = n.next;
        }
        removed
    }

    /// Releases flight `owner`'s windows on `segments` (its path); how many.
    pub fn release(&mut self, owner: u8, segments: &[Seg]) -> usize {
        segments
            .iter()
            .map(|&s| self.remove_where(s, |n| n.owner == owner))
            .sum()
    }

    /// Drops flight `owner`'s windows on `segments` that start after `now` (not yet
    /// entered); how many.
    pub fn release_after(&mut self, owner: u8, now: Tick, segments: &[Seg]) -> usize {
        segments
            .iter()
            .map(|&s| self.remove_where(s, |n| n.owner == owner && n.start > now))
            .sum()
    }

    /// Whether flight `owner` holds any window on `segments`.
    pub fn holds_any(&self, owner: u8, segments: &[Seg]) -> bool {
        segments
            .iter()
            .any(|&s| self.windows(s).any(|w| w.owner == owner))
    }

    /// Drops flight `owner`'s windows on `segments` that end at or before `now`; how many.
    pub fn expire_of(&mut self, owner: u8, now: Tick, segments: &[Seg]) -> usize {
        segments
            .iter()
            .map(|&s| self.remove_where(s, |n| n.owner == owner && n.end <= now))
            .sum()
    }

    /// The first window of `s` held by a flight other than `owner` that shares a tick with
    /// `start..end`.
    pub fn conflict_except(&self, owner: u8, s: Seg, start: Tick, end: Tick) -> Option<Window> {
        self.windows(s)
            .take_while(|w| w.start < end)
            .find(|w| w.owner != owner && w.overlaps(start, end))
    }

    /// Moves flight `owner`'s windows: each `(segment, old_start, new_start, new_end)` replaces
    /// its window of that segment starting at `old_start`, or nothing changes. Refused when a
    /// new window is empty, is not held now, or comes within `headway` of another flight's.
    pub fn retime(
        &mut self,
        owner: u8,
        moves: &[(Seg, Tick, Tick, Tick)],
        headway: u32,
    ) -> Result<(), ReserveError> {
        for &(s, old, start, end) in moves {
            if usize::from(s) >= SEGS {
                return Err(ReserveError::NotASegment(s));
            }
            if end <= start || !self.windows(s).any(|w| w.owner == owner && w.start == old) {
                return Err(ReserveError::Empty { segment: s });
            }
            let (a, b) = (start.saturating_sub(headway), end.saturating_add(headway));
            if let Some(held) = self.conflict_except(owner, s, a, b) {
                return Err(ReserveError::Conflict { segment: s, held });
            }
        }
        // One out, one in: the pool never runs short.
        for &(s, old, start, end) in moves {
            if self.remove_where(s, |n| n.owner == owner && n.start == old) > 0 {
                self.insert(s, start, end, owner);
            }
        }
        Ok(())
    }

    /// Drops the windows on `segments` that end at or before `now` (passed); how many.
    pub fn expire(&mut self, now: Tick, segments: &[Seg]) -> usize {
        segments
            .iter()
            .map(|&s| self.remove_where(s, |n| n.end <= now))
            .sum()
    }
}

/// A segment's windows in order ([`ReservationTable::windows`]).
pub struct Windows<'a, const SEGS: usize, const CAP: usize> {
    table: &'a ReservationTable<SEGS, CAP>,
    at: u16,
}

impl<const SEGS: usize, const CAP: usize> Iterator for Windows<'_, SEGS, CAP> {
    type Item = Window;
    fn next(&mut self) -> Option<Window> {
        let n = self.table.node(self.at)?;
        self.at = n.next;
        Some(Window {
            start: n.start,
            end: n.end,
            owner: n.owner,
        })
    }
}

/// A segment's safe intervals ([`ReservationTable::safe_intervals`]).
pub struct SafeIntervals<'a, const SEGS: usize, const CAP: usize> {
    windows: Windows<'a, SEGS, CAP>,
    from: Tick,
    done: bool,
}

impl<const SEGS: usize, const CAP: usize> Iterator for SafeIntervals<'_, SEGS, CAP> {
    type Item = (Tick, Tick);
    fn next(&mut self) -> Option<(Tick, Tick)> {
        if self.done {
            return None;
        }
        for w in self.windows.by_ref() {
            let gap = (self.from, w.start);
            self.from = self.from.max(w.end);
            if gap.0 < gap.1 {
                return Some(gap);
            }
        }
        self.done = true;
        Some((self.from, Tick::MAX))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    extern crate std;
    use std::vec::Vec as StdVec;

    type Table = ReservationTable<8, 12>;

    /// `(segment, start, end)` in ticks.
    fn tk((s, a, b): (Seg, u32, u32)) -> (Seg, Tick, Tick) {
        (s, Tick(a), Tick(b))
    }

    /// Windows `(segment, start, end)` to reserve, in ticks.
    fn ticks<const N: usize>(
        w: [(Seg, u32, u32); N],
    ) -> impl Iterator<Item = (Seg, Tick, Tick)> + Clone {
        w.into_iter().map(tk)
    }

    /// Safe intervals as plain numbers.
    fn gaps(t: &Table, s: Seg) -> StdVec<(u32, u32)> {
        t.safe_intervals(s).map(|(a, b)| (a.0, b.0)).collect()
    }

    /// The table's windows of every segment, as plain lists.
    fn lists(t: &Table) -> StdVec<StdVec<Window>> {
        (0..8).map(|s| t.windows(s).collect()).collect()
    }

    #[test]
    fn windows_stay_sorted_and_gaps_are_the_complement() {
        let mut t = Table::new();
        t.reserve(1, ticks([(3, 10, 20), (4, 20, 30)])).unwrap();
        t.reserve(2, ticks([(3, 30, 35), (3, 0, 5)])).unwrap();
        let w: StdVec<(u32, u32, u8)> = t
            .windows(3)
            .map(|w| (w.start.0, w.end.0, w.owner))
            .collect();
        assert_eq!(w, [(0, 5, 2), (10, 20, 1), (30, 35, 2)]);
        assert_eq!(gaps(&t, 3), [(5, 10), (20, 30), (35, u32::MAX)]);
        assert_eq!(gaps(&t, 0), [(0, u32::MAX)]);
        // Touching windows leave no gap between them.
        t.reserve(3, ticks([(3, 5, 10)])).unwrap();
        assert_eq!(gaps(&t, 3), [(20, 30), (35, u32::MAX)]);
        assert_eq!(t.used(), 5);
    }

    #[test]
    fn refusals_change_nothing() {
        let mut t = Table::new();
        t.reserve(1, ticks([(3, 10, 20)])).unwrap();
        let before = lists(&t);
        let held = Window {
            start: Tick(10),
            end: Tick(20),
            owner: 1,
        };
        // The first window is fine, the second overlaps: neither is kept.
        assert_eq!(
            t.reserve(2, ticks([(0, 0, 5), (3, 19, 25)])),
            Err(ReserveError::Conflict { segment: 3, held })
        );
        assert_eq!(
            t.reserve(2, ticks([(0, 0, 5), (0, 4, 6)])),
            Err(ReserveError::Conflict {
                segment: 0,
                held: Window {
                    start: Tick(0),
                    end: Tick(5),
                    owner: 2
                }
            })
        );
        assert_eq!(
            t.reserve(2, ticks([(0, 5, 5)])),
            Err(ReserveError::Empty { segment: 0 })
        );
        assert_eq!(
            t.reserve(2, ticks([(8, 0, 1)])),
            Err(ReserveError::NotASegment(8))
        );
        assert_eq!(
            t.reserve(2, (0..12u32).map(|i| tk((0, 10 * i, 10 * i + 1)))),
            Err(ReserveError::PoolFull {
                needed: 12,
                free: 11
            })
        );
        assert_eq!(lists(&t), before);
        assert_eq!(t.used(), 1);
        // And it all fits once the first is released.
        assert_eq!(t.release(1, &[3]), 1);
        t.reserve(2, (0..12u32).map(|i| tk((0, 10 * i, 10 * i + 1))))
            .unwrap();
        assert_eq!(t.free(), 0);
    }

    #[test]
    fn a_cleared_table_behaves_as_a_new_one() {
        let fill = |t: &mut Table| {
            t.reserve(1, (0..6u32).map(|i| tk((i as Seg, 10 * i, 10 * i + 5))))
                .unwrap();
            t.reserve(2, (0..6u32).map(|i| tk((i as Seg, 10 * i + 5, 10 * i + 9))))
                .unwrap();
        };
        let mut used = Table::new();
        fill(&mut used);
        assert_eq!(used.free(), 0);
        assert_eq!(used.release(1, &[0, 1]), 2);
        used.clear();
        assert_eq!((used.used(), used.free()), (0, 12));
        assert!((0..8).all(|s| used.windows(s).next().is_none()));
        // The same reservations then give the same lists and refusals as on a new table.
        let mut fresh = Table::new();
        fill(&mut used);
        fill(&mut fresh);
        assert_eq!(lists(&used), lists(&fresh));
        assert_eq!(
            used.reserve(3, ticks([(7, 0, 1)])),
            fresh.reserve(3, ticks([(7, 0, 1)]))
        );
    }

    #[test]
    fn two_bytes_a_segment_and_twelve_a_window() {
        type Reference = ReservationTable<16_384, 4_096>;
        const { assert!(Reference::BYTES <= 2 * 16_384 + 12 * 4_096 + 16) };
        // A new table is all zero bytes, so a static of it costs no flash (`.bss`).
        let t = Reference::new();
        assert_eq!((t.free, t.fresh, t.used), (NIL, 0, 0));
        assert!(t.head.iter().all(|&h| h == NIL) && t.nodes.iter().all(|n| *n == EMPTY));
        assert_eq!(
            EMPTY,
            Node {
                start: Tick(0),
                end: Tick(0),
                next: 0,
                owner: 0
            }
        );
    }

    #[derive(Clone, Debug)]
    enum Op {
        Reserve(u8, StdVec<(Seg, Tick, Tick)>),
        Release(u8, StdVec<Seg>),
        Expire(Tick, StdVec<Seg>),
    }

    fn op() -> impl Strategy<Value = Op> {
        let window = (0u16..8, 0u32..60, 1u32..12).prop_map(|(s, a, d)| tk((s, a, a + d)));
        prop_oneof![
            (1u8..5, proptest::collection::vec(window, 1..5)).prop_map(|(o, w)| Op::Reserve(o, w)),
            (1u8..5, proptest::collection::vec(0u16..8, 1..8)).prop_map(|(o, s)| Op::Release(o, s)),
            (0u32..70, proptest::collection::vec(0u16..8, 1..8))
                .prop_map(|(k, s)| Op::Expire(Tick(k), s)),
        ]
    }

    skyroad_shared::seeded_proptest! {
        /// Against a model (a plain list per segment): the same windows after every
        /// operation, sorted and disjoint, the pool's count exact, and a refusal exactly when
        /// the model says so.
        #[test]
        fn behaves_like_the_model(ops in proptest::collection::vec(op(), 1..60)) {
            let mut t = Table::new();
            let mut model: StdVec<StdVec<Window>> = std::vec![StdVec::new(); 8];
            for op in ops {
                match op {
                    Op::Reserve(o, w) => {
                        let clash = w.iter().enumerate().any(|(i, &(s, a, b))| {
                            model[usize::from(s)].iter().any(|x| x.overlaps(a, b))
                                || w[..i].iter().any(|&(t, c, d)| t == s && c < b && a < d)
                        });
                        let total: usize = model.iter().map(StdVec::len).sum();
                        let full = total + w.len() > 12;
                        let r = t.reserve(o, w.iter().copied());
                        prop_assert_eq!(r.is_ok(), !clash && !full, "{:?}", r);
                        if r.is_ok() {
                            for &(s, a, b) in &w {
                                model[usize::from(s)].push(Window { start: a, end: b, owner: o });
                            }
                        }
                    }
                    Op::Release(o, s) => {
                        let mut s = s;
                        s.sort_unstable();
                        s.dedup();
                        let n = t.release(o, &s);
                        let mut m = 0;
                        for &x in &s {
                            let l = &mut model[usize::from(x)];
                            m += l.iter().filter(|w| w.owner == o).count();
                            l.retain(|w| w.owner != o);
                        }
                        prop_assert_eq!(n, m);
                    }
                    Op::Expire(k, s) => {
                        let mut s = s;
                        s.sort_unstable();
                        s.dedup();
                        t.expire(k, &s);
                        for &x in &s {
                            model[usize::from(x)].retain(|w| w.end > k);
                        }
                    }
                }
                for (s, l) in model.iter_mut().enumerate() {
                    l.sort_by_key(|w| w.start);
                    let got: StdVec<Window> = t.windows(s as Seg).collect();
                    prop_assert_eq!(&got, l);
                    prop_assert!(got.windows(2).all(|p| p[0].end <= p[1].start));
                    // The safe intervals are exactly the ticks no window holds (to 80).
                    let gaps: StdVec<(Tick, Tick)> = t.safe_intervals(s as Seg).collect();
                    for k in (0..80).map(Tick) {
                        let held = got.iter().any(|w| w.start <= k && k < w.end);
                        let free = gaps.iter().any(|&(a, b)| a <= k && k < b);
                        prop_assert_eq!(held, !free, "segment {} tick {}", s, k.0);
                    }
                }
                prop_assert_eq!(t.used(), model.iter().map(StdVec::len).sum::<usize>());
            }
        }
    }
}
