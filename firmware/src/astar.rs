//! Bounded A* over the accessible segments (paper Eq. 4-6).
//!
//! The transition cost is the move as flown ([`metric`]): the distance between segment
//! centres along a floor (Eq. 6), and between floors the climb plus the offset flown along
//! each floor's axis. The heuristic is the larger of the horizontal distance to the goal plus
//! the climb ([`heuristic`]: the paper's Eq. 4 with the climb paid in full, as the metric pays
//! it) and, when the graph carries landmarks computed under the same metric, the ALT bound
//! from their stored distances
//! ([`skyroad_shared::graph::Landmarks`]): a few times fewer expansions on a city's skyroads,
//! where a trip costs about the sum of its sides. Both are consistent lower bounds on the
//! remaining cost (so is their maximum), so the first time the goal is popped its cost is
//! optimal.
//!
//! Working memory is [`SearchScratch`], fixed in advance by two const generics: `N`, the
//! most segments the graph may have (at most 65 535), which costs nothing, and `C`, the most
//! segments one search may reach, at 20 bytes each (segment, cost, parent, key, two bucket links,
//! two hash table entries).
//! Nothing is allocated; a search never panics; its time is bounded by an expansion budget
//! and its memory by `C` (a typed error past either).

use heapless::Vec;
use skyroad_shared::graph::{Landmarks, MAX_LANDMARKS, NO_DISTANCE};
use skyroad_shared::GraphView;

use crate::radix::{RadixHeap, CLOSED};

pub use crate::metric::{climb_point, heuristic, legs, metric, straight};
pub use skyroad_shared::Seg;

/// No slot: the start's parent.
const NONE: u16 = u16::MAX;

/// Which end of a request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum End {
    /// The start segment.
    Start,
    /// The goal segment.
    Goal,
}

/// Why a search found no path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum SearchError {
    /// The id is not a segment of the graph.
    NotASegment(End),
    /// The segment is closed or held by another flight.
    Inaccessible(End),
    /// Start and goal lie in different strongly connected components of the whole graph:
    /// no path will ever exist (answered from the stored component ids, without searching).
    DifferentComponents,
    /// No path through the accessible segments now.
    NoPath,
    /// A path exists but has more segments than the path capacity.
    PathTooLong {
        /// Segments on the path.
        needed: usize,
        /// Path capacity.
        capacity: usize,
    },
    /// The expansion budget ran out.
    BudgetExhausted {
        /// Expansions made.
        expansions: u32,
    },
    /// The search reached more segments than the scratch has slots for
    /// ([`SearchScratch::SLOTS`]).
    ScratchFull {
        /// Slots of the scratch.
        slots: usize,
    },
    /// The graph has more segments than the scratch was sized for.
    GraphTooLarge {
        /// Segments in the graph.
        segments: u32,
        /// Scratch capacity.
        capacity: usize,
    },
}

impl core::fmt::Display for SearchError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotASegment(e) => write!(f, "{e:?} is not a segment"),
            Self::Inaccessible(e) => write!(f, "{e:?} segment is closed or held"),
            Self::DifferentComponents => write!(f, "start and goal are never connected"),
            Self::NoPath => write!(f, "no path through the accessible segments now"),
            Self::PathTooLong { needed, capacity } => {
                write!(f, "path of {needed} segments exceeds capacity {capacity}")
            }
            Self::BudgetExhausted { expansions } => {
                write!(f, "search budget exhausted after {expansions} expansions")
            }
            Self::ScratchFull { slots } => {
                write!(f, "search reached more than its {slots} slots")
            }
            Self::GraphTooLarge { segments, capacity } => {
                write!(
                    f,
                    "graph of {segments} segments exceeds capacity {capacity}"
                )
            }
        }
    }
}

impl core::error::Error for SearchError {}

/// A path found.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Found {
    /// Sum of edge costs, metres.
    pub cost: f32,
    /// Nodes expanded.
    pub expansions: u32,
}

/// Working memory of the A*: 20 bytes per search slot (`C`, the most segments one search
/// may reach), whatever the graph's size (`N`, the most segments it may have, only bounds the
/// ids). Lives in a static on the MCU.
///
/// A search touches a few hundred segments of thousands, so the per-node state lives in `C`
/// slots, handed out in the order the search reaches segments, and an open-addressing hash
/// table of `2 C` entries (linear probing, at most half full) maps a segment to its slot.
/// The next search empties it by removing the last search's entries in the reverse order of
/// their insertion, which leaves linear probing's table exactly as before each insertion: a
/// few stores per slot used, not a sweep of the table. A search that would reach more than
/// `C` segments stops with [`SearchError::ScratchFull`] (the supervisor keeps its state and
/// lets the request wait, as for no path).
///
/// The open list is a [`RadixHeap`] of slots keyed by the bits of their non-negative `f32`
/// f-scores, which order as the floats do; it pops a least key, of equal keys the slot
/// reached last.
#[derive(Clone)]
pub struct SearchScratch<const N: usize, const C: usize = N> {
    /// The hash table, `2 C` entries in pairs: slot + 1 of a segment this search reached,
    /// 0 for none ([`SearchScratch::find`]).
    table: [[u16; 2]; C],
    /// Per slot: its segment, cost and parent, side by side so that one range check reaches
    /// all three (three arrays took three).
    node: [Node; C],
    /// The open slots by key (`f = g + h` as `f32::to_bits`; [`CLOSED`] once expanded).
    open: RadixHeap<C>,
    /// Slots handed out in this search.
    used: usize,
}

/// A search slot's state.
#[derive(Clone, Copy)]
struct Node {
    /// The cost of the best path to it found so far, metres.
    g: f32,
    /// Its segment.
    seg: u16,
    /// The slot it was reached from ([`NONE`] for the start).
    parent: u16,
}

impl Node {
    const ZERO: Self = Self {
        g: 0.0,
        seg: 0,
        parent: 0,
    };
}

/// The open list's key of a non-negative f-score (IEEE-754 bits of non-negative floats order as
/// the floats, +inf included).
fn key_of(f: f32) -> u32 {
    f.to_bits()
}

impl<const N: usize, const C: usize> Default for SearchScratch<N, C> {
    fn default() -> Self {
        Self::new()
    }
}

fn center(g: &GraphView<'_>, s: Seg) -> [f32; 3] {
    g.center(u32::from(s)).unwrap_or([0.0; 3])
}

/// The landmark (ALT) bound of a search's goal, two landmarks at a time.
///
/// The same bound as [`Landmarks::bound`], `max(0, D(L, t) - D(L, v), D(v, L) - D(t, L))`
/// over the landmarks, in whole units, bit for bit (a test checks it against that): the
/// search evaluates it for every segment it reaches, and on a Cortex-M4 the SIMD
/// instructions ([`pair_max`]) take two landmarks' four terms in 6 instructions where the
/// portable loop takes 22. Format 5's rows hold a pair's two `D(L, v)` as one word and its
/// two `D(v, L)` as the next ([`Landmarks::pairs`]); an older file's rows are paired here.
#[derive(Clone, Copy)]
pub(crate) struct Alt<'a> {
    landmarks: Landmarks<'a>,
    /// Per pair of landmarks, the goal's `[D(L, t)]` and `[D(t, L)]` as two `u16` lanes
    /// each (low lane the pair's first). A term that must not count has the value that
    /// saturates it to 0: `D(L, t)` unknown is 0, and the second of an odd count's last pair
    /// is 0 and [`NO_DISTANCE`]; so are both lanes of a pair past the count.
    goal: [[u32; 2]; MAX_LANDMARKS / 2],
    /// Bytes a row, when the bound reads rows through a window of eight pairs (rows in
    /// pairs and at least [`WINDOW_LANDMARKS`] landmarks); 0 otherwise.
    window: usize,
    /// [`Alt::goal`] for the window: an odd count's last landmark is alone in its row, so
    /// the word after its `[D(L, v), D(v, L)]` is not its `D(v, L)`; that term is off here
    /// and taken from `lone`.
    window_goal: [[u32; 2]; MAX_LANDMARKS / 2],
    /// An odd count's last landmark: its word's offset in the row and `D(t, L)`, or `None`.
    lone: Option<(usize, u32)>,
}

/// The fewest landmarks for which the bound reads eight pairs at once, those past the count
/// turned off by the goal's words, rather than pair by pair: the loop costs about as much
/// as the unrolled eight pairs at 12 (measured on the example city: 158 instructions a
/// bound for 15 landmarks pair by pair, 110 for 16 unrolled).
const WINDOW_LANDMARKS: usize = 12;

impl<'a> Alt<'a> {
    pub(crate) fn new(landmarks: Landmarks<'a>, t: u32) -> Self {
        let k = landmarks.count().min(MAX_LANDMARKS);
        let mut goal = [[0, u32::MAX]; MAX_LANDMARKS / 2];
        for j in 0..k {
            let (from_t, to_t) = landmarks
                .distances(j, t)
                .unwrap_or((NO_DISTANCE, NO_DISTANCE));
            let from_t = if from_t == NO_DISTANCE { 0 } else { from_t };
            if let Some(w) = goal.get_mut(j / 2) {
                let shift = 16 * (j % 2);
                w[0] = (w[0] & !(0xFFFF << shift)) | (u32::from(from_t) << shift);
                w[1] = (w[1] & !(0xFFFF << shift)) | (u32::from(to_t) << shift);
            }
        }
        let window = if landmarks.pairs() && k >= WINDOW_LANDMARKS {
            4 * k
        } else {
            0
        };
        let mut window_goal = goal;
        let mut lone = None;
        if k % 2 == 1 {
            if let Some(w) = window_goal.get_mut(k / 2) {
                lone = Some((8 * (k / 2), w[1] & 0xFFFF));
                w[1] |= 0xFFFF;
            }
        }
        Self {
            landmarks,
            goal,
            window,
            window_goal,
            lone,
        }
    }

    /// The bound for segment `v`, metres. A call of its own (`inline(never)`): inlined into
    /// the search, its registers spill around the whole loop, which cost 3% more on Lower
    /// Manhattan's worst allocation (measured with `bench firmware`).
    #[inline(never)]
    pub(crate) fn bound(&self, v: Seg) -> f32 {
        const ROW: usize = 8 * (MAX_LANDMARKS / 2);
        // A `u16` id times at most 64 cannot overflow: one range check finds the window (the
        // last rows of the section, whose window would run past it, go pair by pair).
        let at = usize::from(v) * self.window;
        let fixed = self
            .landmarks
            .rows()
            .get(at..at + ROW)
            .filter(|_| self.window > 0);
        if let Some(Ok(r)) = fixed.map(<&[u8; ROW]>::try_from) {
            // Eight pairs of a fixed array, unrolled, no checks (`j < 8`, so every index is
            // below 64: LLVM drops the checks, and `scripts/check-no-panic` would see one it
            // kept). Indexing: the iterator forms of this kept a compare and branch a pair
            // (+3% a search). With fewer than 16 landmarks the window runs into the next
            // row, whose words meet goal words that turn their terms off.
            let mut acc = 0u32;
            #[allow(clippy::indexing_slicing)]
            for (j, g) in self.window_goal.iter().enumerate() {
                let w = |i: usize| {
                    let o = 8 * j + 4 * i;
                    u32::from_le_bytes([r[o], r[o + 1], r[o + 2], r[o + 3]])
                };
                acc = pair_max(w(0), w(1), g[0], g[1], acc);
            }
            if let Some((o, to_t)) = self.lone {
                if let Some(&[a0, a1, a2, a3]) = r.get(o..o + 4) {
                    // D(v, L) - D(t, L) alone in the low lane.
                    let w = u32::from_le_bytes([a0, a1, a2, a3]);
                    acc = pair_max(0, w >> 16, 0, to_t | 0xFFFF_0000, acc);
                }
            }
            return self.metres(acc);
        }
        let row = self.landmarks.row(u32::from(v));
        let pairs = self.landmarks.pairs();
        let mut acc = 0u32;
        let mut words = row.chunks_exact(8);
        let mut goal = self.goal.iter();
        for (p, g) in (&mut words).zip(&mut goal) {
            if let Ok(&[a0, a1, a2, a3, b0, b1, b2, b3]) = <&[u8; 8]>::try_from(p) {
                let (w0, w1) = (
                    u32::from_le_bytes([a0, a1, a2, a3]),
                    u32::from_le_bytes([b0, b1, b2, b3]),
                );
                let (from, to) = if pairs {
                    (w0, w1)
                } else {
                    // Formats 3 and 4: `[D(L0, v), D(v, L0)]`, `[D(L1, v), D(v, L1)]`.
                    ((w0 & 0xFFFF) | (w1 << 16), (w0 >> 16) | (w1 & 0xFFFF_0000))
                };
                acc = pair_max(from, to, g[0], g[1], acc);
            }
        }
        // An odd count's last landmark, alone in either layout: its pair's second terms
        // are off.
        if let (Ok(a), Some(g)) = (<[u8; 4]>::try_from(words.remainder()), goal.next()) {
            let w = u32::from_le_bytes(a);
            acc = pair_max(w & 0xFFFF, w >> 16, g[0], g[1], acc);
        }
        self.metres(acc)
    }

    /// The larger lane of an accumulator of [`pair_max`], metres.
    fn metres(&self, acc: u32) -> f32 {
        let best = (acc & 0xFFFF).max(acc >> 16);
        // Exact in f32 with the writer's units (powers of two; distances below 2^16).
        best as f32 * self.landmarks.unit()
    }
}

/// `max` lane by lane of `acc` and two landmarks' terms: `from` holds their `D(L, v)` and
/// `to` their `D(v, L)` (low lane the first landmark's), `gf` and `gt` the goal's pair words
/// ([`Alt`]'s `goal`). The lanes are `u16`, each term saturated at 0 (UQSUB16), so no term
/// can go negative.
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[inline(always)]
#[allow(unsafe_code)]
fn pair_max(from: u32, to: u32, gf: u32, gt: u32, acc: u32) -> u32 {
    let mut acc = acc;
    // SAFETY: register-only DSP instructions (the eabihf Cortex-M targets, M4F and M7F,
    // have the DSP extension): no memory, no stack; they write the APSR's GE bits, which
    // the compiler does not keep values in (no `preserves_flags`). `f`, `t` and `x` are
    // outputs apart from every input (`out`, not `lateout`), so the inputs are intact
    // when read.
    unsafe {
        core::arch::asm!(
            // D(L, t) - D(L, v) and D(v, L) - D(t, L), saturated at 0.
            "uqsub16 {f}, {gf}, {from}",
            "uqsub16 {t}, {to}, {gt}",
            // The larger of the two, then of it and acc (USUB16 sets GE where the first
            // is not below the second; SEL picks by GE).
            "usub16 {x}, {f}, {t}",
            "sel {f}, {f}, {t}",
            "usub16 {x}, {f}, {acc}",
            "sel {acc}, {f}, {acc}",
            from = in(reg) from,
            to = in(reg) to,
            gf = in(reg) gf,
            gt = in(reg) gt,
            f = out(reg) _,
            t = out(reg) _,
            x = out(reg) _,
            acc = inout(reg) acc,
            options(pure, nomem, nostack),
        );
    }
    acc
}

/// [`pair_max`] lane by lane in portable Rust (the host's, and the tests').
#[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
fn pair_max(from: u32, to: u32, gf: u32, gt: u32, acc: u32) -> u32 {
    let lane = |w: u32, i: u32| (w >> (16 * i)) & 0xFFFF;
    let mut out = 0;
    for i in 0..2 {
        let f = lane(gf, i).saturating_sub(lane(from, i));
        let t = lane(to, i).saturating_sub(lane(gt, i));
        out |= f.max(t).max(lane(acc, i)) << (16 * i);
    }
    out
}

/// The search's estimate of the cost from segment `n` (centre `c`) to the goal (centre
/// `goal_c`): the larger of [`heuristic`] and, when the graph has landmarks, their bound.
/// Inlined into the loop, where the centre is already in registers; the landmark bound is a
/// call of its own (inlined, its registers spilled around the loop: measured).
#[inline(always)]
fn estimate(landmarks: Option<&Alt<'_>>, goal_c: [f32; 3], n: Seg, c: [f32; 3]) -> f32 {
    let e = heuristic(c, goal_c);
    match landmarks {
        // Not `f32::max`: its NaN rule makes it a libm call on the MCU.
        Some(alt) => {
            let b = alt.bound(n);
            if b > e {
                b
            } else {
                e
            }
        }
        None => e,
    }
}

impl<const N: usize, const C: usize> SearchScratch<N, C> {
    /// Slots are `u16` below `C`, [`NONE`] above them.
    const C_FITS: () = assert!(C <= u16::MAX as usize, "C above 65 535");

    /// Fresh scratch (`const`, so it can initialise a static): all zero bytes, so a static
    /// of it is in `.bss`: an empty hash table (0 is no entry), no slot used. Slot state is
    /// written before it is read.
    pub const fn new() -> Self {
        #[allow(clippy::let_unit_value)]
        let () = Self::C_FITS;
        Self {
            table: [[0; 2]; C],
            node: [Node::ZERO; C],
            open: RadixHeap::new(),
            used: 0,
        }
    }

    /// Whether the table has an entry per segment the graph may have (`2 C >= N`): then a
    /// segment is its own home, never collides, and its entry is read and cleared in place.
    const DIRECT: bool = 2 * C >= N;

    /// Bytes of RAM this scratch occupies.
    pub const BYTES: usize = core::mem::size_of::<Self>();

    /// The most segments one search may reach.
    pub const SLOTS: usize = C;

    /// Segment `s`'s home in the table: a Fibonacci hash mapped onto the `2 C` entries by a
    /// multiply (Lemire's reduction), no division and any `C`.
    ///
    /// With at least as many entries as the graph may have segments (`2 C >= N`) the
    /// segment is its own home: a direct index, never a collision.
    #[inline]
    fn home(s: u16) -> usize {
        if Self::DIRECT {
            return usize::from(s);
        }
        let h = u32::from(s).wrapping_mul(0x9E37_79B1);
        ((u64::from(h) * (2 * C) as u64) >> 32) as usize
    }

    /// Linear probing from segment `s`'s home: the first table position whose entry `stop`
    /// accepts, and that entry (`usize::MAX` and 0 if none does, after every position; a
    /// position past the table reads as empty).
    #[inline]
    fn probe(&self, s: u16, stop: impl Fn(u16) -> bool) -> (usize, u16) {
        let table = self.table.as_flattened();
        let mut i = Self::home(s);
        for _ in 0..table.len() {
            let e = table.get(i).copied().unwrap_or(0);
            if stop(e) {
                return (i, e);
            }
            i += 1;
            if i == table.len() {
                i = 0;
            }
        }
        (usize::MAX, 0)
    }

    /// Segment `s`'s slot if this search reached it (`Ok`), else the empty entry where it
    /// would go (`Err`). The table is at most half full, so a probe ends at an empty entry.
    #[inline]
    fn find(&self, s: u16) -> Result<usize, usize> {
        let slot_of = |e: u16| usize::from(e.wrapping_sub(1));
        if Self::DIRECT {
            // A direct index: segment `s`'s entry is its own or empty, so its probe ends
            // at its home without reading the slot's segment back.
            let i = usize::from(s);
            return match self.table.as_flattened().get(i).copied().unwrap_or(0) {
                0 => Err(i),
                e => Ok(slot_of(e)),
            };
        }
        match self.probe(s, |e| {
            e == 0 || self.node.get(slot_of(e)).map(|x| x.seg) == Some(s)
        }) {
            (i, 0) => Err(i),
            (_, e) => Ok(slot_of(e)),
        }
    }

    /// Empties the table and the slots for a new search: the last search's entries go in
    /// the reverse order they came, each found by the probe that placed it.
    fn begin(&mut self) {
        if Self::DIRECT {
            // A direct index: each entry is at its segment.
            let table = self.table.as_flattened_mut();
            for x in self.node.get(..self.used).unwrap_or(&[]) {
                if let Some(e) = table.get_mut(usize::from(x.seg)) {
                    *e = 0;
                }
            }
            self.used = 0;
            self.open.clear();
            return;
        }
        for n in (0..self.used).rev() {
            let s = self.node.get(n).map_or(0, |x| x.seg);
            let (i, _) = self.probe(s, |e| usize::from(e) == n + 1);
            if let Some(e) = self.table.as_flattened_mut().get_mut(i) {
                *e = 0;
            }
        }
        self.used = 0;
        self.open.clear();
    }

    /// Gives newly reached segment `s` (whose empty table entry is `at`) a slot with cost
    /// `g`, key `k` and parent slot `parent`, and opens it; `false` if every slot is taken.
    #[inline(always)]
    fn push(&mut self, s: u16, at: usize, g: f32, k: u32, parent: u16) -> bool {
        let n = self.used;
        if let (Some(ss), Some(x)) = (
            self.table.as_flattened_mut().get_mut(at),
            self.node.get_mut(n),
        ) {
            // `n < C <= u16::MAX`: slot + 1 fits.
            *ss = n as u16 + 1;
            *x = Node { g, seg: s, parent };
        } else {
            return false;
        }
        self.used += 1;
        self.open.push(n as u16, k);
        true
    }

    /// Lowers open slot `n` to cost `g` and key `k` with a new parent.
    #[inline(always)]
    fn decrease(&mut self, n: usize, g: f32, k: u32, parent: u16) {
        if let Some(x) = self.node.get_mut(n) {
            x.g = g;
            x.parent = parent;
        }
        self.open.decrease(n as u16, k);
    }

    /// Closes and returns the open slot of least key.
    #[inline(always)]
    fn pop(&mut self) -> Option<usize> {
        self.open.pop().map(|(n, _)| usize::from(n))
    }

    /// Finds an optimal path from `start` to `goal` through segments for which `accessible`
    /// is true (the paper's G(W, X)); writes it, start and goal included, into `path`.
    #[inline(never)]
    pub fn search<const P: usize>(
        &mut self,
        g: &GraphView<'_>,
        start: u32,
        goal: u32,
        accessible: impl Fn(Seg) -> bool,
        budget: u32,
        path: &mut Vec<Seg, P>,
    ) -> Result<Found, SearchError> {
        let n = g.segment_count();
        if n as usize > N || n > u32::from(u16::MAX) {
            return Err(SearchError::GraphTooLarge {
                segments: n,
                capacity: N,
            });
        }
        let (Ok(s), Ok(t)) = (u16::try_from(start), u16::try_from(goal)) else {
            let which = if u16::try_from(start).is_err() {
                End::Start
            } else {
                End::Goal
            };
            return Err(SearchError::NotASegment(which));
        };
        if start >= n {
            return Err(SearchError::NotASegment(End::Start));
        }
        if goal >= n {
            return Err(SearchError::NotASegment(End::Goal));
        }
        if !accessible(s) {
            return Err(SearchError::Inaccessible(End::Start));
        }
        if !accessible(t) {
            return Err(SearchError::Inaccessible(End::Goal));
        }
        if g.component(start) != g.component(goal) {
            return Err(SearchError::DifferentComponents);
        }
        path.clear();
        self.begin();
        let goal_c = center(g, t);
        let landmarks = g.landmarks().map(|l| Alt::new(l, goal));
        let h = |n: u16, c: [f32; 3]| estimate(landmarks.as_ref(), goal_c, n, c);
        let full = SearchError::ScratchFull { slots: C };
        let at = self.find(s).err().unwrap_or(usize::MAX);
        if !self.push(s, at, 0.0, key_of(h(s, center(g, s))), NONE) {
            return Err(full);
        }
        let mut expansions = 0u32;
        while let Some(cur) = self.pop() {
            let (cur_seg, g_cur) = self.node.get(cur).map_or((NONE, 0.0), |x| (x.seg, x.g));
            if cur_seg == t {
                return self.finish(cur, expansions, path);
            }
            if expansions >= budget {
                return Err(SearchError::BudgetExhausted { expansions });
            }
            expansions += 1;
            let cc = center(g, cur_seg);
            for nb in g.successors(u32::from(cur_seg)) {
                let Ok(nb) = u16::try_from(nb) else { continue };
                if !accessible(nb) {
                    continue;
                }
                // Reached before: its slot, cost and key, unless closed.
                let seen = match self.find(nb) {
                    Err(at) => Err(at),
                    Ok(i) => {
                        let (Some(g_old), f_old) =
                            (self.node.get(i).map(|x| x.g), self.open.key(i))
                        else {
                            continue;
                        };
                        if f_old == CLOSED {
                            continue;
                        }
                        Ok((i, g_old, f_old))
                    }
                };
                let Some(nc) = g.center(u32::from(nb)) else {
                    continue;
                };
                let g_new = g_cur + metric(cc, nc);
                match seen {
                    Err(at) => {
                        if !self.push(nb, at, g_new, key_of(g_new + h(nb, nc)), cur as u16) {
                            return Err(full);
                        }
                    }
                    Ok((i, g_old, f_old)) if g_new < g_old => {
                        // h is f - g of the stored pair, computed once when the node was
                        // first reached (the landmark bound reads a row of flash).
                        let h_nb = f32::from_bits(f_old) - g_old;
                        self.decrease(i, g_new, key_of(g_new + h_nb), cur as u16);
                    }
                    Ok(_) => {}
                }
            }
        }
        Err(SearchError::NoPath)
    }

    /// Writes the path that ends at slot `goal` into `path`, start first.
    fn finish<const P: usize>(
        &self,
        goal: usize,
        expansions: u32,
        path: &mut Vec<Seg, P>,
    ) -> Result<Found, SearchError> {
        let parent = |x: usize| usize::from(self.node.get(x).map_or(NONE, |n| n.parent));
        let mut len = 1usize;
        let mut x = goal;
        while parent(x) < self.used {
            x = parent(x);
            len += 1;
            if len > self.used {
                break;
            }
        }
        if len > P {
            return Err(SearchError::PathTooLong {
                needed: len,
                capacity: P,
            });
        }
        // Walk back again, filling the path from its end.
        path.clear();
        for _ in 0..len {
            let _ = path.push(0);
        }
        let mut x = goal;
        for i in (0..len).rev() {
            if let Some(p) = path.get_mut(i) {
                *p = self.node.get(x).map_or(0, |n| n.seg);
            }
            x = parent(x);
        }
        Ok(Found {
            cost: self.node.get(goal).map_or(f32::INFINITY, |n| n.g),
            expansions,
        })
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use proptest::prelude::*;
    use skyroad_shared::graph::encode::{encode, GraphData};
    use skyroad_shared::graph::Floor;
    use skyroad_shared::{Direction, Segment};
    extern crate std;
    use std::vec::Vec as StdVec;

    /// A random graph blob: `n` segments at random centres, random directed edges. Every
    /// segment is in component 0 so the component shortcut never hides a search.
    pub fn random_graph(n: usize, edges: &[(u16, u16)], centres: &[[f32; 2]]) -> StdVec<u8> {
        encode(&random_data(n, edges, centres)).unwrap()
    }

    pub fn random_data(n: usize, edges: &[(u16, u16)], centres: &[[f32; 2]]) -> GraphData {
        random_data_on(n, edges, centres, 1)
    }

    /// [`random_data`] on `floors` floors (1 to `n`), 12.5 m apart with alternating
    /// directions, the segments shared out among them in order: edges between segments of
    /// two floors are hops, priced as flown.
    pub fn random_data_on(
        n: usize,
        edges: &[(u16, u16)],
        centres: &[[f32; 2]],
        floors: usize,
    ) -> GraphData {
        let floors = floors.clamp(1, n.max(1));
        let floor_of = |i: usize| i * floors / n.max(1);
        let dir = |f: usize| {
            if f % 2 == 0 {
                Direction::PlusX
            } else {
                Direction::PlusY
            }
        };
        let alt = |f: usize| 10.0 + 12.5 * f as f32;
        let mut adj: StdVec<StdVec<u32>> = std::vec![StdVec::new(); n];
        for &(a, b) in edges {
            let (a, b) = (usize::from(a) % n, usize::from(b) % n);
            if a != b && !adj[a].contains(&(b as u32)) {
                adj[a].push(b as u32);
            }
        }
        let mut offsets = std::vec![0u32];
        let mut targets = StdVec::new();
        for row in &mut adj {
            row.sort_unstable();
            targets.extend_from_slice(row);
            offsets.push(targets.len() as u32);
        }
        GraphData {
            city_hash: [0; 32],
            nx: 1,
            ny: 1,
            cell_m: 1.0,
            floors: (0..floors)
                .map(|f| Floor {
                    altitude_m: alt(f),
                    direction: dir(f),
                })
                .collect(),
            skyroads: n as u32,
            segments: (0..n)
                .map(|i| Segment {
                    floor: floor_of(i) as u16,
                    direction: dir(floor_of(i)),
                    flags: 0,
                    skyroad: i as u32,
                    component: 0,
                    cells: 1,
                    center: [
                        centres[i % centres.len()][0],
                        centres[i % centres.len()][1],
                        alt(floor_of(i)),
                    ],
                })
                .collect(),
            edge_offsets: offsets,
            edge_targets: targets,
            components: 1,
            min_width_m: 1.0,
            cell_map: std::vec![skyroad_shared::graph::NO_SEGMENT; floors],
            landmarks: None,
            georef: None,
        }
    }

    /// A one-way line `0 -> 1 -> ... -> n - 1`, segments 10 m apart.
    pub fn line_graph(n: u16) -> StdVec<u8> {
        let centres: StdVec<[f32; 2]> = (0..n).map(|i| [10.0 * f32::from(i), 0.0]).collect();
        let edges: StdVec<(u16, u16)> = (1..n).map(|i| (i - 1, i)).collect();
        random_graph(usize::from(n), &edges, &centres)
    }

    /// [`random_graph`] with `k` landmarks (the first `k` segments), their distances computed
    /// here from the format's definition, independently of the host's builder: shortest
    /// paths with each edge's cost rounded down to 1/16 m units, O(n^2) Dijkstra.
    pub fn random_graph_with_landmarks(
        n: usize,
        edges: &[(u16, u16)],
        centres: &[[f32; 2]],
        k: usize,
    ) -> StdVec<u8> {
        random_floors_with_landmarks(n, edges, centres, k, 1)
    }

    /// [`random_graph_with_landmarks`] on `floors` floors ([`random_data_on`]).
    pub fn random_floors_with_landmarks(
        n: usize,
        edges: &[(u16, u16)],
        centres: &[[f32; 2]],
        k: usize,
        floors: usize,
    ) -> StdVec<u8> {
        let mut data = random_data_on(n, edges, centres, floors);
        let plain = encode(&data).unwrap();
        let g = GraphView::from_bytes(&plain).unwrap();
        let k = k.min(n);
        if k == 0 {
            return plain;
        }
        let unit = 1.0f64 / 16.0;
        let cost = |a: u32, b: u32| {
            (f64::from(metric(g.center(a).unwrap(), g.center(b).unwrap())) / unit).floor() as u64
        };
        let mut succ = std::vec![StdVec::new(); n];
        let mut pred = std::vec![StdVec::new(); n];
        for a in 0..n as u32 {
            for b in g.successors(a) {
                succ[a as usize].push(b);
                pred[b as usize].push(a);
            }
        }
        let dist = |adj: &StdVec<StdVec<u32>>, src: usize| {
            let mut d = std::vec![u64::MAX; n];
            let mut done = std::vec![false; n];
            d[src] = 0;
            while let Some(u) = (0..n)
                .filter(|&i| !done[i] && d[i] != u64::MAX)
                .min_by_key(|&i| d[i])
            {
                done[u] = true;
                for &v in &adj[u] {
                    d[v as usize] = d[v as usize].min(d[u] + cost(u as u32, v));
                }
            }
            d
        };
        let q = |d: u64| u16::try_from(d).unwrap_or(skyroad_shared::graph::NO_DISTANCE);
        let tables: StdVec<_> = (0..k).map(|l| (dist(&succ, l), dist(&pred, l))).collect();
        let mut distances = StdVec::new();
        for v in 0..n {
            for (from, to) in &tables {
                distances.push((q(from[v]), q(to[v])));
            }
        }
        data.landmarks = Some(skyroad_shared::graph::encode::LandmarkData {
            unit: unit as f32,
            segments: (0..k as u32).collect(),
            distances,
            metric: skyroad_shared::graph::RouteMetric::Flown,
        });
        encode(&data).unwrap()
    }

    /// Textbook Dijkstra over the accessible graph, O(n^2), for reference.
    pub fn dijkstra(g: &GraphView<'_>, s: u32, t: u32, ok: &dyn Fn(u32) -> bool) -> Option<f32> {
        let n = g.segment_count() as usize;
        let mut d = std::vec![f32::INFINITY; n];
        let mut done = std::vec![false; n];
        d[s as usize] = 0.0;
        loop {
            let u = (0..n)
                .filter(|&i| !done[i] && d[i].is_finite())
                .min_by(|&a, &b| d[a].total_cmp(&d[b]))?;
            if u as u32 == t {
                return Some(d[u]);
            }
            done[u] = true;
            for v in g.successors(u as u32) {
                if ok(v) {
                    let w = metric(g.center(u as u32).unwrap(), g.center(v).unwrap());
                    if d[u] + w < d[v as usize] {
                        d[v as usize] = d[u] + w;
                    }
                }
            }
        }
    }

    skyroad_shared::seeded_proptest! {
        #[test]
        fn cost_equals_dijkstra(
            n in 2usize..60,
            edges in proptest::collection::vec((any::<u16>(), any::<u16>()), 0..300),
            centres in proptest::collection::vec((0f32..500.0, 0f32..500.0), 1..60),
            blocked in proptest::collection::vec(any::<bool>(), 60),
            s in any::<u16>(), t in any::<u16>(),
            landmarks in 0usize..5,
            floors in 1usize..4,
        ) {
            let centres: StdVec<[f32; 2]> = centres.iter().map(|&(x, y)| [x, y]).collect();
            let bytes = random_floors_with_landmarks(n, &edges, &centres, landmarks, floors);
            let g = GraphView::from_bytes(&bytes).unwrap();
            let (s, t) = (u32::from(s) % n as u32, u32::from(t) % n as u32);
            let ok = |v: u32| v == s || v == t || !blocked[v as usize];
            let mut scratch = SearchScratch::<64>::new();
            let mut path: Vec<Seg, 64> = Vec::new();
            let ours = scratch.search(&g, s, t, |v| ok(u32::from(v)), 10_000, &mut path);
            match (ours, dijkstra(&g, s, t, &ok)) {
                (Ok(found), Some(best)) => {
                    prop_assert!((found.cost - best).abs() <= 1e-3 * (1.0 + best), "{} vs {}", found.cost, best);
                    // The path follows edges through accessible segments from s to t.
                    prop_assert_eq!(u32::from(path[0]), s);
                    prop_assert_eq!(u32::from(*path.last().unwrap()), t);
                    let mut cost = 0.0;
                    for w in path.windows(2) {
                        prop_assert!(g.successors(u32::from(w[0])).any(|x| x == u32::from(w[1])));
                        prop_assert!(ok(u32::from(w[1])));
                        cost += metric(g.center(u32::from(w[0])).unwrap(), g.center(u32::from(w[1])).unwrap());
                    }
                    prop_assert!((cost - best).abs() <= 1e-3 * (1.0 + best));
                }
                (Err(SearchError::NoPath), None) => {}
                (o, d) => prop_assert!(false, "ours {:?} reference {:?}", o, d),
            }
        }
    }

    skyroad_shared::seeded_proptest! {
        /// With fewer slots than segments a search is exact or refused with `ScratchFull`,
        /// never wrong: a path found is optimal, and "no path" is never claimed for a pair
        /// that has one.
        #[test]
        fn few_slots_are_exact_or_refused(
            n in 2usize..60,
            edges in proptest::collection::vec((any::<u16>(), any::<u16>()), 0..300),
            centres in proptest::collection::vec((0f32..500.0, 0f32..500.0), 1..60),
            pairs in proptest::collection::vec((any::<u16>(), any::<u16>()), 1..12),
            landmarks in 0usize..3,
        ) {
            let centres: StdVec<[f32; 2]> = centres.iter().map(|&(x, y)| [x, y]).collect();
            let bytes = random_graph_with_landmarks(n, &edges, &centres, landmarks);
            let g = GraphView::from_bytes(&bytes).unwrap();
            // One scratch for every search: each starts from what the last one left (its
            // table emptied entry by entry), full or not.
            let mut scratch = SearchScratch::<64, 12>::new();
            let mut path: Vec<Seg, 64> = Vec::new();
            for (s, t) in pairs {
                let (s, t) = (u32::from(s) % n as u32, u32::from(t) % n as u32);
                match (scratch.search(&g, s, t, |_| true, 10_000, &mut path), dijkstra(&g, s, t, &|_| true)) {
                    (Ok(found), Some(best)) => {
                        prop_assert!((found.cost - best).abs() <= 1e-3 * (1.0 + best));
                        prop_assert_eq!(u32::from(path[0]), s);
                        prop_assert_eq!(u32::from(*path.last().unwrap()), t);
                    }
                    (Err(SearchError::ScratchFull { slots: 12 }), _) => {}
                    (Err(SearchError::NoPath), None) => {}
                    (o, d) => prop_assert!(false, "ours {:?} reference {:?}", o, d),
                }
            }
            prop_assert!(scratch.table.as_flattened().iter().filter(|&&e| e != 0).count() <= 12);
        }
    }

    skyroad_shared::seeded_proptest! {
        /// The firmware's two-at-a-time landmark bound is the graph's own, bit for bit, for
        /// every count of landmarks (odd ones included) and every segment, unknown distances
        /// included (a random graph leaves many segments unreachable).
        #[test]
        fn the_paired_bound_is_the_landmarks_bound(
            n in 2usize..40,
            edges in proptest::collection::vec((any::<u16>(), any::<u16>()), 0..200),
            centres in proptest::collection::vec((0f32..500.0, 0f32..500.0), 1..40),
            k in 1usize..=16,
        ) {
            let centres: StdVec<[f32; 2]> = centres.iter().map(|&(x, y)| [x, y]).collect();
            let bytes = random_graph_with_landmarks(n, &edges, &centres, k);
            let g = GraphView::from_bytes(&bytes).unwrap();
            let l = g.landmarks().unwrap();
            prop_assert!(l.pairs());
            // The same distances in formats 3 and 4's layout: read alike, bounded alike.
            let k = l.count();
            let old_bytes = as_format_4(&bytes, n, k);
            let old_g = GraphView::from_bytes(&old_bytes).map_err(|e| TestCaseError::fail(std::format!("{e}")))?;
            let old = old_g.landmarks().unwrap();
            prop_assert!(!old.pairs());
            for v in 0..n as u32 {
                for j in 0..k {
                    prop_assert_eq!(l.distances(j, v), old.distances(j, v), "landmark {} v {}", j, v);
                }
            }
            for t in 0..n as u32 {
                let (ours, theirs) = (Alt::new(l, t), l.goal(t));
                let ours_old = Alt::new(old, t);
                for v in 0..n as u32 {
                    let want = l.bound(v, &theirs).to_bits();
                    prop_assert_eq!(ours.bound(v as u16).to_bits(), want, "t {} v {}", t, v);
                    prop_assert_eq!(ours_old.bound(v as u16).to_bits(), want, "format 4: t {} v {}", t, v);
                }
            }
        }
    }

    /// A format-5 graph of `n` segments and `k` landmarks (no georeference) rewritten as
    /// format 4 would have stored it: each landmark's `D(L, v)` and `D(v, L)` side by side,
    /// byte 67 zero, the CRC resealed. Written from the format's description, not from
    /// the reader, so that the reader of either layout is checked against it.
    fn as_format_4(bytes: &[u8], n: usize, k: usize) -> StdVec<u8> {
        let mut b = bytes.to_vec();
        let rows = b.len() - n * 4 * k;
        for v in 0..n {
            let row = &mut b[rows + 4 * k * v..rows + 4 * k * (v + 1)];
            let mut old = StdVec::new();
            for (p, pair) in row.chunks(8).enumerate() {
                let u = |i: usize| [pair[2 * i], pair[2 * i + 1]];
                if 2 * p + 1 < k {
                    // D(L0, v), D(L1, v), D(v, L0), D(v, L1).
                    old.extend([u(0), u(2), u(1), u(3)].concat());
                } else {
                    old.extend([u(0), u(1)].concat());
                }
            }
            row.copy_from_slice(&old);
        }
        skyroad_shared::graph::encode::as_format(&b, 4)
    }

    skyroad_shared::seeded_proptest! {
        /// The route metric is the straight line along a floor and `|dx| + |dy| + |dz|` for
        /// a hop, never below the straight line (the heuristic stays admissible), symmetric,
        /// and cut by `legs` into parts that add up to it.
        #[test]
        fn the_metric_prices_a_hop_as_flown(
            a in (-500f32..500.0, -500f32..500.0), b in (-500f32..500.0, -500f32..500.0),
            dz in prop_oneof![Just(0f32), Just(12.5f32), Just(-25f32)],
            along_x in any::<bool>(),
        ) {
            let (p, q) = ([a.0, a.1, 10.0], [b.0, b.1, 10.0 + dz]);
            let (dx, dy) = ((a.0 - b.0).abs(), (a.1 - b.1).abs());
            let m = metric(p, q);
            prop_assert!(m >= straight(p, q) * (1.0 - 1e-6));
            // The heuristic lies between the straight line and the move's price.
            prop_assert!(heuristic(p, q) <= m * (1.0 + 1e-6) + 1e-4);
            prop_assert!(heuristic(p, q) >= straight(p, q) * (1.0 - 1e-6));
            prop_assert_eq!(m, metric(q, p));
            if dz == 0.0 {
                prop_assert!((m - dx.hypot(dy)).abs() <= 1e-3);
            } else {
                prop_assert_eq!(m, dx + dy + dz.abs());
            }
            let (before, climb, after) = legs(p, along_x, q);
            prop_assert!((before + climb + after - m).abs() <= 1e-3 * (1.0 + m));
            prop_assert_eq!(climb, dz.abs());
            if dz != 0.0 {
                prop_assert_eq!(before, if along_x { dx } else { dy });
            }
        }
    }

    /// A hop is priced as flown: from 0 to 3, 100 m east and 100 m north on floor 0, along
    /// the floor by 1 costs 200 m; the staircase up to 2 (floor 1, halfway) and down again
    /// costs 2 x (50 + 50 + 12.5) = 225 m as flown, though only 144 m centre to centre. A*
    /// takes the floor.
    #[test]
    fn a_hop_is_priced_as_flown() {
        // Segments 0 to 2 on floor 0, 3 and 4 (unused) on floor 1.
        let centres = [
            [0.0, 0.0],
            [100.0, 0.0],
            [100.0, 100.0],
            [50.0, 50.0],
            [0.0, 0.0],
        ];
        let bytes =
            random_floors_with_landmarks(5, &[(0, 1), (1, 2), (0, 3), (3, 2)], &centres, 0, 2);
        let g = GraphView::from_bytes(&bytes).unwrap();
        assert_eq!(g.segment(3).unwrap().floor, 1);
        assert_eq!(g.segment(2).unwrap().floor, 0);
        let c = |s: u32| g.center(s).unwrap();
        assert_eq!(metric(c(0), c(3)), 112.5);
        assert!((straight(c(0), c(3)) - 71.8).abs() < 0.05);
        let mut scratch = SearchScratch::<8>::new();
        let mut path: Vec<Seg, 8> = Vec::new();
        let f = scratch.search(&g, 0, 2, |_| true, 100, &mut path).unwrap();
        assert_eq!(path.as_slice(), &[0, 1, 2]);
        assert_eq!(f.cost, 200.0);
        // With the floor closed at 1 the staircase is the way, at its flown price.
        let f = scratch
            .search(&g, 0, 2, |s| s != 1, 100, &mut path)
            .unwrap();
        assert_eq!(path.as_slice(), &[0, 3, 2]);
        assert_eq!(f.cost, 225.0);
    }

    #[test]
    fn typed_outcomes() {
        let centres = [[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [30.0, 0.0]];
        let bytes = random_graph(4, &[(0, 1), (1, 2), (2, 3)], &centres);
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut sc = SearchScratch::<8>::new();
        let mut path: Vec<Seg, 8> = Vec::new();
        let all = |_| true;
        assert_eq!(
            sc.search(&g, 9, 1, all, 100, &mut path),
            Err(SearchError::NotASegment(End::Start))
        );
        assert_eq!(
            sc.search(&g, 0, 70_000, all, 100, &mut path),
            Err(SearchError::NotASegment(End::Goal))
        );
        assert_eq!(
            sc.search(&g, 0, 3, |v| v != 0, 100, &mut path),
            Err(SearchError::Inaccessible(End::Start))
        );
        assert_eq!(
            sc.search(&g, 0, 3, |v| v != 3, 100, &mut path),
            Err(SearchError::Inaccessible(End::Goal))
        );
        assert_eq!(
            sc.search(&g, 0, 3, |v| v != 2, 100, &mut path),
            Err(SearchError::NoPath)
        );
        assert_eq!(
            sc.search(&g, 3, 0, all, 100, &mut path),
            Err(SearchError::NoPath)
        );
        assert_eq!(
            sc.search(&g, 0, 3, all, 1, &mut path),
            Err(SearchError::BudgetExhausted { expansions: 1 })
        );
        let mut short: Vec<Seg, 3> = Vec::new();
        assert_eq!(
            sc.search(&g, 0, 3, all, 100, &mut short),
            Err(SearchError::PathTooLong {
                needed: 4,
                capacity: 3
            })
        );
        let f = sc.search(&g, 0, 3, all, 100, &mut path).unwrap();
        assert_eq!(path.as_slice(), &[0, 1, 2, 3]);
        assert!((f.cost - 30.0).abs() < 1e-4);
        let mut tiny = SearchScratch::<2>::new();
        assert_eq!(
            tiny.search(&g, 0, 3, all, 100, &mut path),
            Err(SearchError::GraphTooLarge {
                segments: 4,
                capacity: 2
            })
        );
        // Many searches leave no stale state behind (the sparse set is never cleared).
        for _ in 0..600u32 {
            sc.search(&g, 0, 1, all, 100, &mut path).unwrap();
        }
        assert_eq!(
            sc.search(&g, 0, 3, all, 100, &mut path).unwrap().expansions,
            3
        );
    }

    #[test]
    fn scratch_is_twenty_bytes_a_slot_whatever_the_graph() {
        const { assert!(SearchScratch::<16_384, 2_048>::BYTES <= 20 * 2_048 + 96) };
        const { assert!(SearchScratch::<65_535, 2_304>::BYTES <= 20 * 2_304 + 96) };
    }

    #[test]
    fn a_search_past_its_slots_is_refused_and_the_next_one_is_whole() {
        // A line 0 -> 1 -> ... -> 9: reaching 9 from 0 takes all ten slots.
        let bytes = line_graph(10);
        let g = GraphView::from_bytes(&bytes).unwrap();
        let mut sc = SearchScratch::<10, 6>::new();
        let mut path: Vec<Seg, 16> = Vec::new();
        assert_eq!(
            sc.search(&g, 0, 9, |_| true, 100, &mut path),
            Err(SearchError::ScratchFull { slots: 6 })
        );
        // Within the slots, after the refusal: exact, nothing stale.
        let f = sc.search(&g, 3, 8, |_| true, 100, &mut path).unwrap();
        assert_eq!(path.as_slice(), &[3, 4, 5, 6, 7, 8]);
        assert!((f.cost - 50.0).abs() < 1e-4);
    }

    #[test]
    fn a_new_scratch_is_all_zero_bytes() {
        // A board's supervisor is a static of all zero bytes (in `.bss`, no image in
        // flash): its policy's `NEW` is built from this `new()`, which must stay all zeros.
        let s = SearchScratch::<8, 4>::new();
        assert!(s
            .node
            .iter()
            .all(|n| (n.g.to_bits(), n.seg, n.parent) == (0, 0, 0)));
        assert!(s.table.as_flattened().iter().all(|&v| v == 0));
        assert_eq!((s.used, s.open.len()), (0, 0));
    }
}
