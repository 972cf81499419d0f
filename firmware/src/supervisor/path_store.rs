//! The path store all flights share, and the named references into the flight table that
//! restoring keeps.

use super::*;

/// A flight slot in a field that may name none: the slot plus one, 0 for none, so that a
/// supervisor's all-zero bytes (its `.bss` image) name none. The same number is the slot's tag
/// in the per-segment owner bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct SlotRef(u16);

impl SlotRef {
    /// No slot.
    pub(super) const NONE: Self = Self(0);

    /// Slot `slot` (below [`MAX_FLIGHTS_IN_TIME`], so its tag fits a byte).
    pub(super) fn of(slot: usize) -> Self {
        Self(slot as u16 + 1)
    }

    /// The slot, if any.
    pub(super) fn get(self) -> Option<usize> {
        usize::from(self.0).checked_sub(1)
    }

    /// The slot's owner tag (its number plus one).
    pub(super) fn tag(self) -> u8 {
        self.0 as u8
    }
}

/// Restoring: the flight whose path is still arriving and the length it will have.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct Restoring {
    pub(super) slot: SlotRef,
    pub(super) len: u16,
}

impl Restoring {
    /// No flight's path is arriving.
    pub(super) const NONE: Self = Self {
        slot: SlotRef::NONE,
        len: 0,
    };

    /// The run flight `f` in slot `slot` takes in the path store: its path, or the whole
    /// length its path will have while it is being restored.
    fn extent(self, f: &Flight, slot: usize) -> u16 {
        if usize::from(self.slot.0) == slot + 1 {
            self.len.max(f.len)
        } else {
            f.len
        }
    }
}

/// Restoring in time: the flight whose windows are still arriving, the next path position,
/// and the start of the last window (the first's is relative to the allocation step's tick).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct RestoringWindows {
    pub(super) slot: SlotRef,
    pub(super) next: u16,
    pub(super) last: Tick,
}

impl RestoringWindows {
    /// No flight's windows are arriving.
    pub(super) const NONE: Self = Self {
        slot: SlotRef::NONE,
        next: 0,
        last: Tick::ZERO,
    };
}

/// The path store: every flight's path is a run of it ([`Flight`]'s `at` and `len`), handed
/// out at its end and packed down when the end lacks room ([`PathStore::room_for`]): one
/// store of `POOL` segments for all instead of `PATH` segments a flight, as paths are mostly
/// far shorter than the longest one allowed.
#[derive(Clone)]
pub(super) struct PathStore<const POOL: usize> {
    segs: [Seg; POOL],
    /// Runs end below this (with gaps where finished flights were).
    end: u16,
}

impl<const POOL: usize> PathStore<POOL> {
    /// An empty store (all zero bytes).
    pub(super) const fn new() -> Self {
        Self {
            segs: [0; POOL],
            end: 0,
        }
    }

    /// Empties the store.
    pub(super) fn clear(&mut self) {
        self.end = 0;
    }

    /// Flight `f`'s path (empty for a flight whose run is not in this store).
    pub(super) fn run(&self, f: &Flight) -> &[Seg] {
        let at = usize::from(f.at);
        self.segs.get(at..at + usize::from(f.len)).unwrap_or(&[])
    }

    /// Writes `segs` into the store from position `at`.
    pub(super) fn write(&mut self, at: usize, segs: &[Seg]) {
        for (d, &s) in self.segs.iter_mut().skip(at).zip(segs) {
            *d = s;
        }
    }

    /// Path segments the flights hold in the store: their runs, the one being restored at
    /// the length it will have.
    pub(super) fn held(&self, flights: &[Option<Flight>], restoring: Restoring) -> usize {
        flights
            .iter()
            .enumerate()
            .filter_map(|(i, f)| Some(usize::from(restoring.extent(f.as_ref()?, i))))
            .sum()
    }

    /// Room for a path of `len` segments at the store's end, after packing the flights'
    /// paths down if the end lacks it; `None` (nothing changed but the packing) if the store
    /// cannot hold it.
    pub(super) fn room_for(
        &mut self,
        len: usize,
        flights: &mut [Option<Flight>],
        restoring: Restoring,
    ) -> Option<u16> {
        if usize::from(self.end) + len > POOL {
            self.pack(flights, restoring);
        }
        let at = usize::from(self.end);
        if at + len > POOL {
            return None;
        }
        self.end = (at + len) as u16;
        Some(at as u16)
    }

    /// Moves every flight's run down to the start of the store, in store order, closing the
    /// gaps finished flights left: O(FLIGHTS^2 + POOL), once in a while (the store's end
    /// moves only up between packings).
    fn pack(&mut self, flights: &mut [Option<Flight>], restoring: Restoring) {
        // Runs are disjoint; each moves down to `end`, lowest first, so a forward copy
        // never overwrites a run not yet moved. `floor`: runs that started below it moved.
        let (mut floor, mut end) = (0usize, 0usize);
        loop {
            let mut lowest: Option<(usize, usize)> = None;
            for (i, f) in flights.iter().enumerate() {
                if let Some(f) = f {
                    let a = usize::from(f.at);
                    if a >= floor && lowest.is_none_or(|(b, _)| a < b) {
                        lowest = Some((a, i));
                    }
                }
            }
            let Some((a, i)) = lowest else { break };
            let Some(Some(f)) = flights.get_mut(i) else {
                break;
            };
            let n = usize::from(restoring.extent(f, i));
            for j in 0..n {
                let v = self.segs.get(a + j).copied().unwrap_or(0);
                if let Some(d) = self.segs.get_mut(end + j) {
                    *d = v;
                }
            }
            f.at = end as u16;
            floor = a + 1;
            end += n;
        }
        self.end = end as u16;
    }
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
    /// Flight `f`'s path, start and goal included (empty for a flight of another
    /// supervisor).
    pub fn path(&self, f: &Flight) -> &[Seg] {
        self.paths.run(f)
    }

    /// Path segments the flights hold in the store, of `POOL`.
    pub fn paths_held(&self) -> usize {
        self.paths.held(&self.flights, self.restoring)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::supervisor::tests::*;

    #[test]
    fn the_path_store_packs_finished_paths_away_and_refuses_what_cannot_fit() {
        // A line 0 -> 1 -> ... -> 11, and a store of 10 path segments.
        let bytes = crate::astar::tests::line_graph(12);
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut s = Box::new(Supervisor::<16, 4, 32, 4, WholePath<16>, 10>::new(
            Config::DEFAULT,
        ));
        s.attach(&g).unwrap();
        let ok = |len| RequestReply::Allocated {
            t_max: len,
            t_check: Step(len),
            len: len as u16,
        };
        assert_eq!(s.submit(&g, req(1, 0, 3, Step(0))).unwrap(), ok(4));
        assert_eq!(s.submit(&g, req(2, 4, 7, Step(0))).unwrap(), ok(4));
        // 8 held and 3 more: refused at once, nothing held, nothing queued.
        assert_eq!(
            s.submit(&g, req(3, 8, 10, Step(0))).unwrap(),
            RequestReply::Rejected(Rejected::PathsFull)
        );
        assert_eq!(
            (s.owner_of(8), s.waiting().count(), s.paths_held()),
            (None, 0, 8)
        );
        // Once flight 1 is gone its run is a gap at the store's start: flight 3 fits only
        // after the store is packed, and every path reads as it was allocated.
        s.cancel(1).unwrap();
        assert_eq!(s.submit(&g, req(3, 8, 10, Step(0))).unwrap(), ok(3));
        assert_eq!(s.path(s.flight(2).unwrap()), &[4, 5, 6, 7]);
        assert_eq!(s.path(s.flight(3).unwrap()), &[8, 9, 10]);
        assert_eq!(s.paths_held(), 7);
        assert_eq!(s.submit(&g, req(4, 0, 2, Step(0))).unwrap(), ok(3));
        assert_eq!(s.path(s.flight(4).unwrap()), &[0, 1, 2]);
        assert_eq!(
            s.submit(&g, req(5, 11, 11, Step(0))).unwrap(),
            RequestReply::Rejected(Rejected::PathsFull)
        );
        for (uas, path) in [
            (2, [4, 5, 6, 7].as_slice()),
            (3, &[8, 9, 10]),
            (4, &[0, 1, 2]),
        ] {
            let f = s.flight(uas).unwrap();
            assert_eq!(s.path(f), path);
            assert!(path.iter().all(|&x| s.owner_of(x) == Some(uas)));
        }
    }
}
