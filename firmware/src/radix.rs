//! The open list of both searches: a radix heap (Ahuja, Mehlhorn, Orlin and Tarjan, 1990)
//! over `C` slots with decrease-key, in fixed memory.
//!
//! A* and SIPP pop keys that never fall below the last one popped (their heuristics are
//! consistent), which is all a radix heap asks. A key goes into the bucket of the highest
//! bit in which it differs from the last key popped (bucket 0: equal to it): a `clz` and a
//! link into the bucket's list. A pop takes bucket 0's first slot; when bucket 0 is empty it
//! first empties the lowest full bucket, whose least key becomes the last, into the buckets
//! below (each key moves down at least one bucket each time, so at most 32 times in all).
//! Buckets are doubly linked lists through the slots, so a decrease-key is an unlink and a
//! link, and a slot is in the queue at most once (no stale entries).
//!
//! Bucket 0 is last in, first out: of equal keys the slot queued last is popped first. A
//! search queues the successors of the slot it expands, so among equal f-scores it goes on
//! from the deepest, the classic tie-break towards larger g.
//!
//! It replaced four-ary heaps in both searches, whose pops (a sift down their levels) were
//! each search's costliest step: docs/real-cities.md, "Search budgets", has the measurements.
//!
//! A key below the last popped one, which only rounding can make in A* (`f = g + h` in
//! `f32`), is queued as if equal to it.

/// No slot: the neighbours of a bucket's first and last slots, an empty bucket's head.
const NONE: u16 = u16::MAX;

/// The key [`RadixHeap::pop`] leaves on a slot it returns: closed. No key a search queues
/// has it (A*'s keys are the bits of non-negative finite or infinite `f32`s, SIPP's are
/// steps, which it caps below it).
pub const CLOSED: u32 = u32::MAX;

/// Buckets: keys equal to the last popped, then one per highest differing bit.
const BUCKETS: usize = 33;

/// A radix heap over slots `0..C` (at most 65 535): 8 bytes a slot and 80 more on the MCU
/// (88 on a 64-bit host).
///
/// All zero bytes when new ([`RadixHeap::new`], so that a static of it is in `.bss`);
/// [`RadixHeap::clear`] makes it an empty queue before a search.
#[derive(Clone)]
pub struct RadixHeap<const C: usize> {
    /// Per slot: its key and its bucket's links, side by side so that one range check
    /// reaches all three (three arrays took three, measured: 4% of a search).
    slot: [Slot; C],
    /// Per bucket: its first slot, [`NONE`] if empty.
    head: [u16; BUCKETS],
    /// Bit `b - 1` set when bucket `b` (1 to 32) holds a slot.
    full: u32,
    /// The last key popped (0 before the first).
    last: u32,
    /// Slots queued.
    len: usize,
}

/// A slot's entry in the heap.
#[derive(Clone, Copy)]
struct Slot {
    /// Its key while queued, [`CLOSED`] once popped.
    key: u32,
    /// The next slot in its bucket ([`NONE`] for the last).
    next: u16,
    /// The previous slot in its bucket ([`NONE`] for the first).
    prev: u16,
}

impl Slot {
    const ZERO: Self = Self {
        key: 0,
        next: 0,
        prev: 0,
    };
}

impl<const C: usize> Default for RadixHeap<C> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const C: usize> RadixHeap<C> {
    /// Slots are `u16` below `C`, [`NONE`] above them.
    const C_FITS: () = assert!(C <= u16::MAX as usize, "C above 65 535");

    /// All zero bytes: not yet a queue ([`RadixHeap::clear`] makes it one).
    pub const fn new() -> Self {
        #[allow(clippy::let_unit_value)]
        let () = Self::C_FITS;
        Self {
            slot: [Slot::ZERO; C],
            head: [0; BUCKETS],
            full: 0,
            last: 0,
            len: 0,
        }
    }

    /// An empty queue (the slots' keys are left as they were).
    pub fn clear(&mut self) {
        self.head = [NONE; BUCKETS];
        self.full = 0;
        self.last = 0;
        self.len = 0;
    }

    /// Slots queued.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no slot is queued.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Slot `n`'s key: its queued key, [`CLOSED`] once popped, or whatever it last held
    /// before this search (the caller knows which slots it queued).
    #[inline(always)]
    pub fn key(&self, n: usize) -> u32 {
        self.slot.get(n).map_or(CLOSED, |s| s.key)
    }

    /// The bucket of key `k`: 0 when at most the last popped key, else the highest bit in
    /// which they differ, plus one.
    #[inline(always)]
    fn bucket(&self, k: u32) -> usize {
        (u32::BITS - (k.max(self.last) ^ self.last).leading_zeros()) as usize
    }

    /// Puts slot `n` with key `k` first in its bucket.
    #[inline(always)]
    fn link(&mut self, n: u16, k: u32) {
        let b = self.bucket(k);
        let Some(h) = self.head.get_mut(b) else {
            return;
        };
        let first = *h;
        *h = n;
        if let Some(s) = self.slot.get_mut(usize::from(n)) {
            *s = Slot {
                key: k,
                next: first,
                prev: NONE,
            };
        }
        if let Some(s) = self.slot.get_mut(usize::from(first)) {
            s.prev = n;
        }
        if b > 0 {
            self.full |= 1 << (b - 1);
        }
    }

    /// Takes queued slot `n` out of its bucket.
    #[inline(always)]
    fn unlink(&mut self, n: u16) {
        let Some(&Slot {
            key: k,
            next: nx,
            prev: pv,
        }) = self.slot.get(usize::from(n))
        else {
            return;
        };
        if pv == NONE {
            let b = self.bucket(k);
            if let Some(h) = self.head.get_mut(b) {
                *h = nx;
            }
            if nx == NONE && b > 0 {
                self.full &= !(1 << (b - 1));
            }
        } else if let Some(s) = self.slot.get_mut(usize::from(pv)) {
            s.next = nx;
        }
        if let Some(s) = self.slot.get_mut(usize::from(nx)) {
            s.prev = pv;
        }
    }

    /// Queues slot `n` (not queued now) with key `k`.
    #[inline(always)]
    pub fn push(&mut self, n: u16, k: u32) {
        if usize::from(n) < C {
            self.len += 1;
            self.link(n, k);
        }
    }

    /// Gives queued slot `n` the smaller key `k`.
    #[inline(always)]
    pub fn decrease(&mut self, n: u16, k: u32) {
        self.unlink(n);
        self.link(n, k);
    }

    /// Takes the queued slot of least key (of equal keys, the one queued last) and closes
    /// it: returns it and its key.
    pub fn pop(&mut self) -> Option<(u16, u32)> {
        if self.len == 0 {
            return None;
        }
        if self.head.first() == Some(&NONE) {
            // Bucket 0 is empty: the lowest full bucket's least key becomes the last, and
            // its slots go to the buckets below (those of that key to bucket 0).
            if self.full == 0 {
                return None;
            }
            let b = self.full.trailing_zeros() as usize + 1;
            let first = self.head.get(b).copied().unwrap_or(NONE);
            let (mut least, mut tail) = (u32::MAX, NONE);
            let mut x = first;
            for _ in 0..C {
                let Some(&Slot {
                    key: k, next: nx, ..
                }) = self.slot.get(usize::from(x))
                else {
                    break;
                };
                least = least.min(k);
                tail = x;
                x = nx;
            }
            if let Some(h) = self.head.get_mut(b) {
                *h = NONE;
            }
            self.full &= !(1 << (b - 1));
            self.last = least;
            // From the last to the first, each put first in its new bucket: the buckets
            // below were empty, so each keeps the order of queueing, latest first.
            let mut x = tail;
            for _ in 0..C {
                let Some(&Slot {
                    key: k, prev: pv, ..
                }) = self.slot.get(usize::from(x))
                else {
                    break;
                };
                self.link(x, k);
                x = pv;
            }
        }
        let top = self.head.first().copied().unwrap_or(NONE);
        let s = self.slot.get_mut(usize::from(top))?;
        let (popped, nx) = (s.key, s.next);
        s.key = CLOSED;
        if let Some(h) = self.head.first_mut() {
            *h = nx;
        }
        if let Some(s) = self.slot.get_mut(usize::from(nx)) {
            s.prev = NONE;
        }
        self.len -= 1;
        Some((top, popped))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    extern crate std;
    use std::collections::BTreeSet;
    use std::vec::Vec as StdVec;

    #[derive(Clone, Debug)]
    enum Op {
        /// Queue a new slot at `last + delta`.
        Push(u32),
        /// Lower the key of the queued slot of this rank (mod the queued count) by up to
        /// this much, never below the last popped.
        Decrease(usize, u32),
        Pop,
    }

    fn op() -> impl Strategy<Value = Op> {
        prop_oneof![
            (0u32..1 << 20).prop_map(Op::Push),
            (0u32..40).prop_map(Op::Push),
            (any::<usize>(), 0u32..1 << 20).prop_map(|(r, d)| Op::Decrease(r, d)),
            Just(Op::Pop),
        ]
    }

    skyroad_shared::seeded_proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]
        /// Against an ordered set under monotone use (keys never below the last popped):
        /// every pop is a least key, of equal keys the one queued last.
        #[test]
        fn pops_the_least_key_the_latest_of_equals(ops in proptest::collection::vec(op(), 1..300)) {
            const C: usize = 256;
            let mut h = RadixHeap::<C>::new();
            h.clear();
            // The model: (key, -order, slot) so the least is the least key queued last.
            let mut model: BTreeSet<(u32, i64, u16)> = BTreeSet::new();
            let mut keys: StdVec<Option<(u32, i64)>> = std::vec![None; C];
            let (mut last, mut used, mut order) = (0u32, 0usize, 0i64);
            for op in ops {
                match op {
                    Op::Push(d) if used < C => {
                        let k = last + d;
                        let n = used as u16;
                        used += 1;
                        order += 1;
                        h.push(n, k);
                        keys[usize::from(n)] = Some((k, -order));
                        model.insert((k, -order, n));
                    }
                    Op::Decrease(r, d) if !model.is_empty() => {
                        let &(k, o, n) = model.iter().nth(r % model.len()).unwrap();
                        let nk = k.saturating_sub(d).max(last);
                        order += 1;
                        model.remove(&(k, o, n));
                        model.insert((nk, -order, n));
                        keys[usize::from(n)] = Some((nk, -order));
                        h.decrease(n, nk);
                    }
                    Op::Pop => {
                        let want = model.iter().next().copied();
                        let got = h.pop();
                        prop_assert_eq!(got.map(|(n, k)| (k, n)), want.map(|(k, _, n)| (k, n)));
                        if let Some(w) = want {
                            model.remove(&w);
                            last = w.0;
                            prop_assert_eq!(h.key(usize::from(w.2)), CLOSED);
                        }
                    }
                    _ => {}
                }
                prop_assert_eq!(h.len(), model.len());
            }
            while let Some(w) = model.iter().next().copied() {
                prop_assert_eq!(h.pop(), Some((w.2, w.0)));
                model.remove(&w);
            }
            prop_assert_eq!(h.pop(), None);
        }
    }

    #[test]
    fn a_key_below_the_last_pops_next() {
        let mut h = RadixHeap::<4>::new();
        h.clear();
        h.push(0, 10);
        h.push(1, 20);
        assert_eq!(h.pop(), Some((0, 10)));
        h.push(2, 9);
        assert_eq!(h.pop(), Some((2, 9)));
        assert_eq!(h.pop(), Some((1, 20)));
        assert_eq!(h.pop(), None);
    }

    #[test]
    fn a_new_heap_is_all_zero_bytes_and_eight_a_slot() {
        let h = RadixHeap::<8>::new();
        assert!(h.slot.iter().all(|s| (s.key, s.next, s.prev) == (0, 0, 0)));
        assert!(h.head.iter().all(|&v| v == 0));
        assert_eq!((h.full, h.last, h.len), (0, 0, 0));
        const { assert!(core::mem::size_of::<RadixHeap<1024>>() <= 8 * 1024 + 88) };
    }
}
