//! The outline of a set of grid cells as polygons: outer rings counter-clockwise, holes
//! clockwise (RFC 7946's orientation), each ring simple.
//!
//! The set comes as spans per row (`[a, b)` cells along x in row `iy`). Every cell edge with
//! the set on one side only is a boundary edge, directed so that the set lies on its left;
//! such edges form closed loops. Where two loops touch at a corner (cells meeting only
//! diagonally) a walk takes the leftmost turn, so each loop stays simple and two touching
//! loops share the point without crossing (valid polygons, and polygons of a multipolygon or
//! holes that touch at a point, as OGC simple features allow). A loop of positive area is an
//! outer ring; a negative one a hole, given to the outer ring that contains it.

use std::collections::BTreeMap;

/// A grid vertex `(x, y)`, in cells.
pub type Vertex = (i64, i64);

/// A polygon: its outer ring and holes, each closed (first vertex repeated last).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Polygon {
    /// Counter-clockwise.
    pub outer: Vec<Vertex>,
    /// Clockwise.
    pub holes: Vec<Vec<Vertex>>,
}

/// Twice the signed area of a closed ring (positive counter-clockwise).
fn area2(ring: &[Vertex]) -> i64 {
    ring.windows(2)
        .map(|w| w[0].0 * w[1].1 - w[1].0 * w[0].1)
        .sum()
}

/// Whether `p`'s cell-centre-offset point lies inside the closed ring (even-odd), tested at
/// `p + (0.25, 0.25)` cells so that it never lies on an edge.
fn inside(ring: &[Vertex], p: Vertex) -> bool {
    let (px, py) = (p.0 as f64 + 0.25, p.1 as f64 + 0.25);
    let mut c = false;
    for w in ring.windows(2) {
        let ((x0, y0), (x1, y1)) = (
            (w[0].0 as f64, w[0].1 as f64),
            (w[1].0 as f64, w[1].1 as f64),
        );
        if (y0 > py) != (y1 > py) && px < x0 + (py - y0) / (y1 - y0) * (x1 - x0) {
            c = !c;
        }
    }
    c
}

/// The cell set's polygons. `rows` maps a row `iy` to its spans `[a, b)`, sorted and
/// disjoint (touching spans are joined first).
pub fn outline(rows: &BTreeMap<i64, Vec<(i64, i64)>>) -> Vec<Polygon> {
    let joined: BTreeMap<i64, Vec<(i64, i64)>> = rows
        .iter()
        .map(|(&y, spans)| {
            let mut v: Vec<(i64, i64)> = spans.iter().copied().filter(|s| s.0 < s.1).collect();
            v.sort_unstable();
            let mut out: Vec<(i64, i64)> = Vec::new();
            for s in v {
                match out.last_mut() {
                    Some(l) if s.0 <= l.1 => l.1 = l.1.max(s.1),
                    _ => out.push(s),
                }
            }
            (y, out)
        })
        .filter(|(_, v)| !v.is_empty())
        .collect();
    let empty = Vec::new();
    let row = |y: i64| joined.get(&y).unwrap_or(&empty);
    // The parts of `spans` not covered by `other`.
    let minus = |spans: &[(i64, i64)], other: &[(i64, i64)]| {
        let mut out = Vec::new();
        for &(a, b) in spans {
            let mut at = a;
            for &(c, d) in other.iter().filter(|&&(c, d)| d > a && c < b) {
                if c > at {
                    out.push((at, c.min(b)));
                }
                at = at.max(d);
            }
            if at < b {
                out.push((at, b));
            }
        }
        out
    };
    // Directed boundary edges, set on the left: start -> end.
    let mut edges: BTreeMap<Vertex, Vec<Vertex>> = BTreeMap::new();
    let mut add = |a: Vertex, b: Vertex| edges.entry(a).or_default().push(b);
    for (&y, spans) in &joined {
        for &(a, b) in spans {
            // Left side goes down, right side up.
            add((a, y + 1), (a, y));
            add((b, y), (b, y + 1));
        }
        // Bottom: not covered by the row below; left to right.
        for (a, b) in minus(spans, row(y - 1)) {
            add((a, y), (b, y));
        }
        // Top: not covered by the row above; right to left.
        for (a, b) in minus(spans, row(y + 1)) {
            add((b, y + 1), (a, y + 1));
        }
    }
    // Horizontal edges may end inside another's span at a vertex where a vertical edge
    // starts: split every horizontal edge at the vertices on it that start or end an edge.
    let verts: std::collections::BTreeSet<Vertex> = edges
        .iter()
        .flat_map(|(&a, ends)| std::iter::once(a).chain(ends.iter().copied()))
        .collect();
    let mut split: BTreeMap<Vertex, Vec<Vertex>> = BTreeMap::new();
    for (&a, ends) in &edges {
        for &b in ends {
            if a.1 == b.1 && (b.0 - a.0).abs() > 1 {
                let (lo, hi) = (a.0.min(b.0), a.0.max(b.0));
                let mut cuts: Vec<i64> = verts
                    .range((lo + 1, i64::MIN)..(hi, i64::MIN))
                    .filter(|v| v.1 == a.1)
                    .map(|v| v.0)
                    .collect();
                if b.0 < a.0 {
                    cuts.reverse();
                }
                let mut at = a;
                for x in cuts {
                    split.entry(at).or_default().push((x, a.1));
                    at = (x, a.1);
                }
                split.entry(at).or_default().push(b);
            } else {
                split.entry(a).or_default().push(b);
            }
        }
    }
    // Where two cells meet only at a corner, the walk turns so that the rings stay simple:
    // cells of two 4-connected parts of the set are kept apart (leftmost turn: two rings
    // touching at the point), cells of one part are joined (rightmost turn: the pocket
    // they enclose is a hole touching the ring at the point). Joining both would make a
    // figure eight, keeping one part's cells apart a ring that touches itself; OGC
    // allows neither.
    let part = parts(&joined);
    let joins = |v: Vertex| match (part(v.0, v.1), part(v.0 - 1, v.1 - 1)) {
        (Some(a), Some(b)) if a == b => true,
        _ => matches!((part(v.0 - 1, v.1), part(v.0, v.1 - 1)), (Some(a), Some(b)) if a == b),
    };
    // Rank of the step `at -> to` after arriving in direction `(dx, dy)`: the preferred
    // turn first, straight on next.
    let rank = |at: Vertex, (dx, dy): Vertex, to: Vertex| {
        let (ex, ey) = ((to.0 - at.0).signum(), (to.1 - at.1).signum());
        let cross = dx * ey - dy * ex;
        let dot = dx * ex + dy * ey;
        let left = if joins(at) { 2 } else { 0 };
        match (cross, dot) {
            (c, _) if c > 0 => left,
            (0, d) if d > 0 => 1,
            _ => 2 - left,
        }
    };
    let step = |a: Vertex, b: Vertex| ((b.0 - a.0).signum(), (b.1 - a.1).signum());
    let mut rings = Vec::new();
    while let Some((&start, _)) = split.iter().find(|(_, v)| !v.is_empty()) {
        let first = split.get_mut(&start).map_or(start, |o| o.swap_remove(0));
        let mut ring = vec![start, first];
        let mut at = first;
        let mut dir = step(start, first);
        while let Some(outs) = split.get_mut(&at).filter(|o| !o.is_empty()) {
            let pick = (0..outs.len())
                .min_by_key(|&i| rank(at, dir, outs[i]))
                .unwrap_or(0);
            // Back at the start, the loop closes unless the rule picks another way on
            // than the first step: where two loops touch at the start vertex, the first
            // step may have been the other loop's.
            if at == start && rank(at, dir, first) <= rank(at, dir, outs[pick]) {
                break;
            }
            let next = outs.swap_remove(pick);
            dir = step(at, next);
            ring.push(next);
            at = next;
        }
        rings.push(simplify(&ring));
    }
    let (mut outers, holes): (Vec<Vec<Vertex>>, Vec<Vec<Vertex>>) =
        rings.into_iter().partition(|r| area2(r) > 0);
    outers.sort_by_key(|r| area2(r));
    let mut polys: Vec<Polygon> = outers
        .into_iter()
        .map(|outer| Polygon {
            outer,
            holes: Vec::new(),
        })
        .collect();
    for h in holes {
        // The smallest outer ring around a cell of the hole (outers sorted by area).
        let probe = hole_probe(&h);
        if let Some(p) = polys.iter_mut().find(|p| inside(&p.outer, probe)) {
            p.holes.push(h);
        }
    }
    polys
}

/// The 4-connected parts of a set of joined spans: for a cell `(x, y)`, the part it is in
/// (`None` outside the set). Spans of adjacent rows that overlap are one part.
fn parts(rows: &BTreeMap<i64, Vec<(i64, i64)>>) -> impl Fn(i64, i64) -> Option<usize> + '_ {
    // Spans numbered in row order; `first[y]` is row y's first.
    let mut first: BTreeMap<i64, usize> = BTreeMap::new();
    let mut n = 0;
    for (&y, spans) in rows {
        first.insert(y, n);
        n += spans.len();
    }
    let mut up: Vec<usize> = (0..n).collect();
    fn root(up: &mut [usize], mut i: usize) -> usize {
        while up[i] != i {
            up[i] = up[up[i]];
            i = up[i];
        }
        i
    }
    for (&y, spans) in rows {
        let (Some(below), Some(&b0)) = (rows.get(&(y - 1)), first.get(&(y - 1))) else {
            continue;
        };
        let a0 = first[&y];
        for (i, &(a, b)) in spans.iter().enumerate() {
            for (j, _) in below
                .iter()
                .enumerate()
                .filter(|&(_, &(c, d))| c < b && a < d)
            {
                let (r, t) = (root(&mut up, a0 + i), root(&mut up, b0 + j));
                up[r] = t;
            }
        }
    }
    let label: Vec<usize> = (0..n).map(|i| root(&mut up, i)).collect();
    move |x, y| {
        let spans = rows.get(&y)?;
        let k = spans.partition_point(|&(_, b)| b <= x);
        let &(a, _) = spans.get(k)?;
        (a <= x).then(|| label[first[&y] + k])
    }
}

/// A cell inside the hole ring `h` (clockwise: the hole is on its right).
fn hole_probe(h: &[Vertex]) -> Vertex {
    let (a, b) = (h[0], h[1]);
    let (dx, dy) = ((b.0 - a.0).signum(), (b.1 - a.1).signum());
    // The cell to the right of the first edge's first unit step.
    match (dx, dy) {
        (1, 0) => (a.0, a.1 - 1),
        (-1, 0) => (a.0 - 1, a.1),
        (0, 1) => (a.0, a.1),
        _ => (a.0 - 1, a.1 - 1),
    }
}

/// Drops the vertices where a ring goes straight on (keeps it closed).
fn simplify(ring: &[Vertex]) -> Vec<Vertex> {
    let n = ring.len().saturating_sub(1);
    if n < 3 {
        return ring.to_vec();
    }
    let pts = &ring[..n];
    let turn = |i: usize| {
        let (p, q, r) = (pts[(i + n - 1) % n], pts[i], pts[(i + 1) % n]);
        (q.0 - p.0) * (r.1 - q.1) - (q.1 - p.1) * (r.0 - q.0) != 0
    };
    let mut out: Vec<Vertex> = (0..n).filter(|&i| turn(i)).map(|i| pts[i]).collect();
    if let Some(&f) = out.first() {
        out.push(f);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cells(c: &[(i64, i64)]) -> BTreeMap<i64, Vec<(i64, i64)>> {
        let mut m: BTreeMap<i64, Vec<(i64, i64)>> = BTreeMap::new();
        for &(x, y) in c {
            m.entry(y).or_default().push((x, x + 1));
        }
        m
    }

    #[test]
    fn a_square_a_ring_with_a_hole_and_two_cells_touching_at_a_corner() {
        let sq = outline(&cells(&[(0, 0), (1, 0), (0, 1), (1, 1)]));
        assert_eq!(
            sq,
            vec![Polygon {
                outer: vec![(0, 0), (2, 0), (2, 2), (0, 2), (0, 0)]
                    .into_iter()
                    .collect(),
                holes: vec![]
            }]
        );
        let ring: Vec<(i64, i64)> = (0..3)
            .flat_map(|x| (0..3).map(move |y| (x, y)))
            .filter(|&c| c != (1, 1))
            .collect();
        let p = outline(&cells(&ring));
        assert_eq!(p.len(), 1);
        assert_eq!(area2(&p[0].outer), 18);
        assert_eq!(p[0].holes.len(), 1);
        assert_eq!(area2(&p[0].holes[0]), -2);
        // A U whose tips meet at a corner: one part, so the pocket is a hole touching the
        // outer ring there, not a ring that touches itself.
        let u = [(0, 0), (1, 0), (2, 0), (0, 1), (2, 1), (0, 2), (1, 2)];
        let p = outline(&cells(&u));
        assert_eq!(p.len(), 1, "{p:?}");
        assert_eq!(p[0].holes.len(), 1, "{p:?}");
        assert_eq!(
            area2(&p[0].outer) + area2(&p[0].holes[0]),
            2 * u.len() as i64
        );
        for r in std::iter::once(&p[0].outer).chain(&p[0].holes) {
            let n = r.len() - 1;
            let distinct: std::collections::BTreeSet<_> = r[..n].iter().collect();
            assert_eq!(distinct.len(), n, "a ring visits a vertex twice: {r:?}");
        }
        let diag = outline(&cells(&[(0, 0), (1, 1)]));
        assert_eq!(diag.len(), 2, "{diag:?}");
        assert!(diag
            .iter()
            .all(|p| area2(&p.outer) == 2 && p.outer.len() == 5));
    }
}
