//! The graph's edges (paper, "Structuring the Transportation Network"): along skyroads (each
//! floor's segment edges, rules 1 to 3) and the passing zones between overlapping segments
//! of adjacent floors (rule 4), under the passing-zone rule; then reachability, computed
//! (strongly connected components), never assumed.
use petgraph::graph::DiGraph;
use skyroad_shared::graph::NO_SEGMENT;

use super::floor::FloorResult;
use super::grid::Geometry;
use super::skyroads::NONE;
use super::BuildError;

/// Strongly connected components of the graph on `0..n` with these edges: per node its
/// component, numbered by decreasing size (ties: by smallest member), and the component
/// sizes. Kosaraju's algorithm, whose searches keep their own stacks: petgraph's `tarjan_scc`
/// recurses once per node of a path, and a city of a few hundred thousand segments overflowed
/// the main thread's 8 MiB stack with it.
pub fn strong_components(n: usize, edges: &[(u32, u32)]) -> (Vec<u32>, Vec<usize>) {
    let mut g = DiGraph::<(), ()>::with_capacity(n, edges.len());
    for _ in 0..n {
        g.add_node(());
    }
    g.extend_with_edges(edges.iter().copied());
    let mut sccs = petgraph::algo::kosaraju_scc(&g);
    for c in &mut sccs {
        c.sort_unstable();
    }
    sccs.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    let mut component = vec![0u32; n];
    for (k, c) in sccs.iter().enumerate() {
        for v in c {
            component[v.index()] = k as u32;
        }
    }
    (component, sccs.iter().map(Vec::len).collect())
}

/// The graph's edges and what reachability found.
pub struct Connected {
    /// Directed edges, global ids, sorted and unique.
    pub edges: Vec<(u32, u32)>,
    /// Of which between floors.
    pub vertical_edges: usize,
    /// Per segment, its strongly connected component (by decreasing size).
    pub component: Vec<u32>,
    /// Component sizes, largest first.
    pub sccs: Vec<usize>,
    /// Per segment, whether it has a successor on its floor.
    pub has_floor_successor: Vec<bool>,
    /// Segments merged into a neighbour before this graph so that it is strongly connected
    /// ([`merge_stranded`]; set by the pipeline).
    pub merged_stranded: usize,
}

/// The edges of the numbered floors ([`number`]) and their components.
pub fn connect(
    floors: &[FloorResult],
    n_seg: usize,
    grid: Geometry,
    segment_length_m: f64,
) -> Connected {
    let net = Network::new(floors, n_seg, grid, segment_length_m);
    // Reachability is verified, and the passing-zone rule must not cost it: where leaving
    // out the hops that would carry a UAS backwards strands a segment (a cul-de-sac whose
    // only ways out are backwards), that segment keeps its hops; they are counted in the
    // route figures (`backward_hops`). A few rounds, each freeing what the last stranded.
    let mut exempt = vec![false; n_seg];
    let (mut edges, mut vertical_edges) = net.edges(&exempt);
    let (mut component, mut sccs) = strong_components(n_seg, &edges);
    for _ in 0..MAX_EXEMPT_ROUNDS {
        let mut freed = false;
        for (e, &c) in exempt.iter_mut().zip(&component) {
            freed |= c != 0 && !*e;
            *e |= c != 0;
        }
        if !freed {
            break;
        }
        (edges, vertical_edges) = net.edges(&exempt);
        (component, sccs) = strong_components(n_seg, &edges);
    }
    let has_floor_successor = net.has_floor_successor;
    Connected {
        edges,
        vertical_edges,
        component,
        sccs,
        has_floor_successor,
        merged_stranded: 0,
    }
}

/// Merges the segments that reachability left out of the largest component into the one
/// segment of their skyroad they touch: a dead end (no way on along the floor, no passing
/// zone out) into its predecessor, a dead start (no way in) into its successor. These are the
/// short ends of skyroads that run into a building, or start at one, where the floors above
/// and below leave the cells uncovered; merging keeps them covered and the graph strongly
/// connected. A merge that would make a segment larger than the floor's largest is not made
/// (what one UAS reserves stays bounded). Returns the segments merged (0 when none can be).
/// The floors need renumbering ([`number`]) after.
pub fn merge_stranded(floors: &mut [FloorResult], connected: &Connected, grid: Geometry) -> usize {
    let (mut succs, mut preds) = (
        vec![Vec::new(); connected.component.len()],
        vec![Vec::new(); connected.component.len()],
    );
    for &(a, b) in &connected.edges {
        succs[a as usize].push(b);
        preds[b as usize].push(a);
    }
    let Geometry { nx, ny, .. } = grid;
    let mut merged = 0;
    for f in floors.iter_mut() {
        let first = f.first_segment as usize;
        let n = f.segments.segments.len();
        let stranded = |s: u32| connected.component[first + s as usize] != 0;
        if !(0..n as u32).any(stranded) {
            continue;
        }
        // The segments of its own skyroad each stranded one touches (cell faces).
        let mut touching = vec![Vec::new(); n];
        let (seg, info) = (&f.segments.seg, &f.segments.segments);
        for i in 0..nx * ny {
            let a = seg[i];
            if a == NONE {
                continue;
            }
            for j in [
                (i % nx + 1 < nx).then(|| i + 1),
                (i + nx < nx * ny).then(|| i + nx),
            ]
            .into_iter()
            .flatten()
            {
                let b = seg[j];
                if b == NONE || b == a || info[a as usize].piece != info[b as usize].piece {
                    continue;
                }
                for (x, y) in [(a, b), (b, a)] {
                    if stranded(x) && !touching[x as usize].contains(&y) {
                        touching[x as usize].push(y);
                    }
                }
            }
        }
        // A merge never makes a segment larger than the largest the cut made on this floor:
        // what one UAS reserves stays bounded (lanes bound it on wide skyroads).
        let largest = info.iter().map(|i| i.cells).max().unwrap_or(0);
        let mut into: Vec<u32> = (0..n as u32).collect();
        let mut target = vec![false; n];
        for s in 0..n {
            let g = first + s;
            if !stranded(s as u32) || target[s] {
                continue;
            }
            // Only an end that touches one segment of its skyroad, joined to it by an edge,
            // and has no other way out (or in): merged into that one, it adds no edge and
            // changes no boundary between segments of the skyroad, so the flow's verdict on
            // every edge along it stands. A segment with ways both out and in is stranded by
            // its neighbours, which this pass merges first.
            let [t] = touching[s][..] else {
                continue;
            };
            let joined = if succs[g].is_empty() {
                f.segments.edges.binary_search(&(t, s as u32)).is_ok()
            } else if preds[g].is_empty() {
                f.segments.edges.binary_search(&(s as u32, t)).is_ok()
            } else {
                false
            };
            let fits = info[s].cells + info[t as usize].cells <= largest;
            if joined && fits && into[t as usize] == t {
                into[s] = t;
                target[t as usize] = true;
                merged += 1;
            }
        }
        if into.iter().enumerate().any(|(s, &t)| s as u32 != t) {
            f.segments.merge(&into);
        }
    }
    merged
}

/// Gives each floor the global ids of its first segment and skyroad; the totals.
pub fn number(floors: &mut [FloorResult]) -> Result<(usize, usize), BuildError> {
    let (mut next_seg, mut next_road) = (0usize, 0usize);
    for f in floors.iter_mut() {
        f.first_segment = u32::try_from(next_seg).map_err(|_| BuildError::TooLarge(next_seg))?;
        f.first_skyroad = u32::try_from(next_road).map_err(|_| BuildError::TooLarge(next_road))?;
        next_seg += f.segments.segments.len();
        next_road += f.skyroads.pieces.len();
    }
    if next_seg >= NO_SEGMENT as usize {
        return Err(BuildError::TooLarge(next_seg));
    }
    Ok((next_seg, next_road))
}

/// The candidate edges of the graph, global ids: along skyroads, and the passing zones between
/// overlapping segments of adjacent floors, split by the passing-zone rule.
struct Network {
    /// Along skyroads.
    along: Vec<(u32, u32)>,
    /// Per segment, whether it has a successor on its floor.
    has_floor_successor: Vec<bool>,
    /// Hops that are climbs or descents: they carry a UAS at most half a segment against the
    /// direction of the segment it leaves (centre to centre, as the A* costs it).
    hops: Vec<(u32, u32)>,
    /// The other hops: in the graph only where one end is exempt.
    backward: Vec<(u32, u32)>,
}

impl Network {
    fn new(floors: &[FloorResult], n_seg: usize, grid: Geometry, segment_length_m: f64) -> Self {
        let Geometry { nx, ny, .. } = grid;
        let mut along = Vec::new();
        let mut has_floor_successor = vec![false; n_seg];
        for f in floors {
            for &(a, b) in &f.segments.edges {
                let a = f.first_segment + a;
                along.push((a, f.first_segment + b));
                has_floor_successor[a as usize] = true;
            }
        }
        let global = |f: &FloorResult, i: usize| match f.segments.seg[i] {
            NO_SEGMENT => NO_SEGMENT,
            s => f.first_segment + s,
        };
        let mut vertical = Vec::new();
        for pair in floors.windows(2) {
            let (lo, hi) = (&pair[0], &pair[1]);
            let pair = |i: usize| (global(lo, i), global(hi, i));
            for i in 0..nx * ny {
                let (a, b) = pair(i);
                // Segments are connected sets of cells, so most pairs repeat the pair of the
                // cell to the west or to the south: those are skipped here, the rest
                // deduplicated below.
                let seen =
                    (i % nx > 0 && pair(i - 1) == (a, b)) || (i >= nx && pair(i - nx) == (a, b));
                if a != NO_SEGMENT && b != NO_SEGMENT && !seen {
                    vertical.push((a, b));
                    vertical.push((b, a));
                }
            }
        }
        vertical.sort_unstable();
        vertical.dedup();
        let mut center = Vec::with_capacity(n_seg);
        let mut direction = Vec::with_capacity(n_seg);
        for f in floors {
            for s in &f.segments.segments {
                center.push(s.center);
                direction.push(f.skyroads.pieces[s.piece as usize].direction);
            }
        }
        let half = 0.5 * segment_length_m + 1e-6;
        let (hops, backward) = vertical.into_iter().partition(|&(a, b)| {
            let (p, q) = (center[a as usize], center[b as usize]);
            let v = direction[a as usize].vector();
            (q[0] - p[0]) * f64::from(v[0]) + (q[1] - p[1]) * f64::from(v[1]) >= -half
        });
        Self {
            along,
            has_floor_successor,
            hops,
            backward,
        }
    }

    /// The graph's edges, sorted and unique, with the hops that carry a UAS backwards only
    /// where one end is `exempt`; and how many of them are vertical.
    fn edges(&self, exempt: &[bool]) -> (Vec<(u32, u32)>, usize) {
        let free = |&&(a, b): &&(u32, u32)| exempt[a as usize] || exempt[b as usize];
        let mut edges = self.along.clone();
        edges.extend(&self.hops);
        edges.extend(self.backward.iter().filter(free));
        let vertical = edges.len() - self.along.len();
        edges.sort_unstable();
        edges.dedup();
        (edges, vertical)
    }
}

/// Rounds of [`connect`]'s exemption of stranded segments from the passing-zone rule.
pub const MAX_EXEMPT_ROUNDS: usize = 4;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn components_of_a_million_node_cycle_on_a_small_stack() {
        // A recursive search would need a frame per node; run it on a 256 KiB stack.
        let n = 1_000_000u32;
        let handle = std::thread::Builder::new()
            .stack_size(256 * 1024)
            .spawn(move || {
                // One big cycle 0 -> 1 -> ... -> n-3 -> 0, and a 2-cycle of the last two.
                let mut edges: Vec<(u32, u32)> = (0..n - 3).map(|i| (i, i + 1)).collect();
                edges.push((n - 3, 0));
                edges.push((n - 2, n - 1));
                edges.push((n - 1, n - 2));
                edges.push((n - 1, 5)); // into the big cycle, not back
                strong_components(n as usize, &edges)
            })
            .unwrap();
        let (component, sizes) = handle.join().unwrap();
        assert_eq!(sizes, vec![n as usize - 2, 2]);
        assert!(component[..n as usize - 2].iter().all(|&c| c == 0));
        assert_eq!(&component[n as usize - 2..], &[1, 1]);
    }

    #[test]
    fn components_are_numbered_by_size_then_smallest_member() {
        // {0}, {1, 2}, {3}, {4, 5, 6}: edges 1<->2, 4->5->6->4, 0->1, 2->3.
        let edges = [(0, 1), (1, 2), (2, 1), (2, 3), (4, 5), (5, 6), (6, 4)];
        let (component, sizes) = strong_components(7, &edges);
        assert_eq!(sizes, vec![3, 2, 1, 1]);
        assert_eq!(component, vec![2, 1, 1, 3, 0, 0, 0]);
    }
}
