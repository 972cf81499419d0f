//! The path store all flights share: room for a path, and packing it.

use super::*;

impl<
        const SEGS: usize,
        const FLIGHTS: usize,
        const PATH: usize,
        const QUEUE: usize,
        const WINDOWS: usize,
        const STATES: usize,
        const SEARCH: usize,
        const POOL: usize,
    > Supervisor<SEGS, FLIGHTS, PATH, QUEUE, WINDOWS, STATES, SEARCH, POOL>
{
    /// Flight `f`'s path, start and goal included (empty for a flight of another
    /// supervisor).
    pub fn path(&self, f: &Flight) -> &[Seg] {
        path_in(&self.paths, f)
    }

    /// Path segments the flights hold in the store, of `POOL`.
    pub fn paths_held(&self) -> usize {
        paths_held(&self.flights, self.restoring)
    }

    /// Room for a path of `len` segments at the store's end, after packing the flights' paths
    /// down if the end lacks it; `None` (nothing changed but the packing) if the store
    /// cannot hold it.
    pub(super) fn room_for(&mut self, len: usize) -> Option<u16> {
        if usize::from(self.paths_end) + len > POOL {
            self.pack_paths();
        }
        let at = usize::from(self.paths_end);
        if at + len > POOL {
            return None;
        }
        self.paths_end = (at + len) as u16;
        Some(at as u16)
    }

    /// Moves every flight's run down to the start of the store, in store order, closing the
    /// gaps finished flights left: O(FLIGHTS^2 + POOL), once in a while (the store's end
    /// moves only up between packings).
    pub(super) fn pack_paths(&mut self) {
        let restoring = self.restoring;
        // Runs are disjoint; each moves down to `end`, lowest first, so a forward copy
        // never overwrites a run not yet moved. `floor`: runs that started below it moved.
        let (mut floor, mut end) = (0usize, 0usize);
        loop {
            let mut lowest: Option<(usize, usize)> = None;
            for (i, f) in self.flights.iter().enumerate() {
                if let Some(f) = f {
                    let a = usize::from(f.at);
                    if a >= floor && lowest.is_none_or(|(b, _)| a < b) {
                        lowest = Some((a, i));
                    }
                }
            }
            let Some((a, i)) = lowest else { break };
            let Some(Some(f)) = self.flights.get_mut(i) else {
                break;
            };
            let n = usize::from(extent(f, i, restoring));
            for j in 0..n {
                let v = self.paths.get(a + j).copied().unwrap_or(0);
                if let Some(d) = self.paths.get_mut(end + j) {
                    *d = v;
                }
            }
            f.at = end as u16;
            floor = a + 1;
            end += n;
        }
        self.paths_end = end as u16;
    }
}
