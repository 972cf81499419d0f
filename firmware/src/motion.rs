//! Time in seconds and distance in metres: where along its path a flight is expected, and
//! which of its segments it has completed, from the path's geometry alone (the segment centres
//! in `graph.bin`; no cell map at run time).
//!
//! A path is flown from centre to centre, each move as [`crate::astar::metric`] prices it:
//! along a floor the straight line, and a hop between floors along the floor left's axis to
//! the climb point, the climb, then along the next floor's axis ([`crate::astar::legs`]). A
//! move along a floor leaves its segment halfway between the two centres; a hop leaves it
//! halfway up the climb (the two floors' layers meet there). The start segment is entered at
//! its centre (distance 0) and the goal is reached at its centre (the path's length). A
//! flight has completed segment `i` once it is past the point where it leaves it.
//!
//! The paper's model, one segment a step, is [`Motion::Paper`]; [`Motion::Physical`] flies at
//! a speed in steps of `dt` seconds: Rule 1 becomes `T_max = ceil(alpha * (length / speed) /
//! dt)`.

use skyroad_shared::GraphView;

use crate::astar::{legs, metric, Seg};

/// Whether segment `s` runs along x (its direction is +-x); a segment that is not one is
/// taken as along x, which only moves where a hop out of it is cut.
pub fn along_x(g: &GraphView<'_>, s: Seg) -> bool {
    g.segment(u32::from(s))
        .is_none_or(|seg| seg.direction.is_parallel(skyroad_shared::Direction::PlusX))
}

/// How flights move.
///
/// `repr(u32)`, `Paper` = 0, so [`crate::Config::UNSET`] stays all zero bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u32)]
pub enum Motion {
    /// The paper's: a UAS crosses one segment per step, whatever its length; progress is
    /// reported in segments.
    #[default]
    Paper,
    /// At a speed (m/s) in steps of `dt` seconds; progress is reported in metres along the
    /// path, and flights are watched for conformance.
    Physical,
}

/// Per segment of `path`, where the flight enters and leaves it, metres from the start as
/// flown: the start is entered at 0, each segment left (and the next entered) halfway between
/// the two centres along a floor and halfway up a climb, the goal left at its centre.
fn spans<'p>(g: &'p GraphView<'_>, path: &'p [Seg]) -> impl Iterator<Item = (f32, f32)> + 'p {
    let centre = move |s: Seg| g.center(u32::from(s)).unwrap_or([0.0; 3]);
    // The distance to the current segment's centre, and where it was entered.
    let (mut along, mut enter) = (0.0f32, 0.0f32);
    path.iter().enumerate().map(move |(i, &s)| {
        let exit = match path.get(i + 1) {
            Some(&next) => {
                let (a, b) = (centre(s), centre(next));
                let hop = metric(a, b);
                // Only a hop needs the segment's axis (a record read on every move of every
                // flight's path, each progress report, otherwise).
                let left = if a[2] == b[2] {
                    0.5 * hop
                } else {
                    let (before, climb, _) = legs(a, along_x(g, s), b);
                    before + 0.5 * climb
                };
                let exit = along + left;
                along += hop;
                exit
            }
            None => along,
        };
        let span = (enter, exit);
        enter = exit;
        span
    })
}

/// The path's length, metres, as flown ([`crate::astar::metric`]) from the start's centre to
/// the goal's.
pub fn length_m(g: &GraphView<'_>, path: &[Seg]) -> f32 {
    spans(g, path).last().map_or(0.0, |(_, exit)| exit)
}

/// Segments of `path` completed by a flight `metres` along it: those it has left. Reaching
/// the goal's centre completes the whole path.
pub fn completed_at(g: &GraphView<'_>, path: &[Seg], metres: f32) -> u16 {
    spans(g, path)
        .position(|(_, exit)| metres < exit)
        .unwrap_or(path.len()) as u16
}

/// Per segment of `path`, the step (after allocation) a flight at `speed_m_s` in steps of
/// `dt_s` is expected to enter it, rounded down (`as` saturates).
pub fn entry_steps<'p>(
    g: &'p GraphView<'_>,
    path: &'p [Seg],
    speed_m_s: f32,
    dt_s: f32,
) -> impl Iterator<Item = u32> + 'p {
    let per_m = if speed_m_s > 0.0 && dt_s > 0.0 {
        1.0 / (speed_m_s * dt_s)
    } else {
        0.0
    };
    spans(g, path).map(move |(enter, _)| (enter * per_m) as u32)
}

/// Rule 1 in physical time: `ceil(alpha * (length / speed) / dt)` steps, at least 1.
pub fn t_max_steps(length_m: f32, speed_m_s: f32, dt_s: f32, alpha: f32) -> u32 {
    if !(speed_m_s > 0.0 && dt_s > 0.0) {
        return 1;
    }
    let steps = libm::ceilf(alpha * (length_m / speed_m_s) / dt_s);
    // `as` saturates: a path too long to count in steps gets the largest T_max.
    (steps as u32).max(1)
}

/// How far behind its plan a flight is, seconds: the plan had it `reported_m` along its path
/// `reported_m / speed` seconds after allocation, and `elapsed_s` have passed. It keeps
/// growing past the planned arrival (a flight short of its goal gets later and later); a
/// flight ahead of its plan is 0 late.
pub fn late_s(elapsed_s: f32, reported_m: f32, speed_m_s: f32) -> f32 {
    if speed_m_s > 0.0 {
        (elapsed_s - reported_m / speed_m_s).max(0.0)
    } else {
        0.0
    }
}

/// A flight's standing against its plan (the ASTM F3548-21 anchors).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Conformance {
    /// Within the tolerance of where it should be.
    #[default]
    Conforming,
    /// Later than its plan by more than the tolerance: it keeps its reservations, and may
    /// recover.
    Nonconforming,
    /// Later than the second limit (F3548's maximum recoverable time): reported for the
    /// operator to act; it does not recover by itself.
    Contingent,
}

/// The standing of a flight `late_s` seconds behind its plan, coming from `now`.
pub fn judge(now: Conformance, late_s: f32, tolerance_s: f32, contingent_s: f32) -> Conformance {
    match now {
        Conformance::Contingent => Conformance::Contingent,
        _ if late_s > contingent_s => Conformance::Contingent,
        _ if late_s > tolerance_s => Conformance::Nonconforming,
        _ => Conformance::Conforming,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::astar::tests::random_graph;

    /// Five segments in a row along x, centres 10 m apart except the last (30 m on).
    fn line() -> std::vec::Vec<u8> {
        let centres = [
            [0.0, 0.0],
            [10.0, 0.0],
            [20.0, 0.0],
            [30.0, 0.0],
            [60.0, 0.0],
        ];
        random_graph(5, &[(0, 1), (1, 2), (2, 3), (3, 4)], &centres)
    }

    #[test]
    fn segments_are_left_halfway_to_the_next_centre() {
        let bytes = line();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let path: [Seg; 5] = [0, 1, 2, 3, 4];
        assert_eq!(length_m(&g, &path), 60.0);
        // Left at 5, 15, 25 and 45 m; the goal reached at 60 m.
        for (m, done) in [
            (0.0, 0),
            (4.9, 0),
            (5.0, 1),
            (24.9, 2),
            (25.0, 3),
            (44.0, 3),
            (45.0, 4),
            (59.9, 4),
            (60.0, 5),
            (1e6, 5),
        ] {
            assert_eq!(completed_at(&g, &path, m), done, "{m} m");
        }
        // A one-segment path is complete once at its centre.
        assert_eq!(length_m(&g, &path[2..3]), 0.0);
        assert_eq!(completed_at(&g, &path[2..3], 0.0), 1);
    }

    /// A hop is flown along the floor left's axis to the climb point, up, then along the
    /// next floor's axis: it is left halfway up the climb, and the path is as long as flown.
    #[test]
    fn a_hop_is_left_halfway_up_the_climb() {
        // Floor 0 (along x): 0 at (0, 0), 1 at (40, 0); floor 1 (along y, 12.5 m up): 2 at
        // (70, 40), 3 at (70, 100).
        let centres = [[0.0, 0.0], [40.0, 0.0], [70.0, 40.0], [70.0, 100.0]];
        let bytes = crate::astar::tests::random_floors_with_landmarks(
            4,
            &[(0, 1), (1, 2), (2, 3)],
            &centres,
            0,
            2,
        );
        let g = GraphView::from_bytes(&bytes).unwrap();
        let path: [Seg; 4] = [0, 1, 2, 3];
        // 40 along floor 0; the hop 30 east, 12.5 up, 40 north; 60 along floor 1.
        assert_eq!(length_m(&g, &path), 40.0 + 82.5 + 60.0);
        let spans: std::vec::Vec<(f32, f32)> = spans(&g, &path).collect();
        assert_eq!(spans[0], (0.0, 20.0));
        // Segment 1 is left 30 m east of its centre and halfway up: 40 + 30 + 6.25.
        assert_eq!(spans[1], (20.0, 76.25));
        assert_eq!(spans[2], (76.25, 122.5 + 30.0));
        assert_eq!(completed_at(&g, &path, 76.0), 1);
        assert_eq!(completed_at(&g, &path, 76.25), 2);
    }

    #[test]
    fn entries_are_halfway_between_centres() {
        let bytes = line();
        let g = GraphView::from_bytes(&bytes).unwrap();
        let path: [Seg; 5] = [0, 1, 2, 3, 4];
        // Entered at 0, 5, 15, 25 and 45 m; at 2 m/s in 1 s steps: steps 0, 2, 7, 12, 22.
        let e: std::vec::Vec<u32> = entry_steps(&g, &path, 2.0, 1.0).collect();
        assert_eq!(e, [0, 2, 7, 12, 22]);
        // Half-second steps double them.
        let e: std::vec::Vec<u32> = entry_steps(&g, &path, 2.0, 0.5).collect();
        assert_eq!(e, [0, 5, 15, 25, 45]);
    }

    #[test]
    fn rule_1_in_seconds_and_the_plan() {
        // 60 m at 10 m/s in 1 s steps: 6 steps; alpha 1.5: 9; in 0.5 s steps: 12.
        assert_eq!(t_max_steps(60.0, 10.0, 1.0, 1.0), 6);
        assert_eq!(t_max_steps(60.0, 10.0, 1.0, 1.5), 9);
        assert_eq!(t_max_steps(60.0, 10.0, 0.5, 1.0), 12);
        assert_eq!(t_max_steps(61.0, 10.0, 1.0, 1.0), 7);
        assert_eq!(t_max_steps(0.0, 10.0, 1.0, 1.0), 1);
        assert_eq!(t_max_steps(60.0, 0.0, 1.0, 1.0), 1);
        // 20 m reported after 5 s at 2 m/s: planned for 10 s, so 0 late; after 15 s, 5 late.
        assert_eq!(late_s(5.0, 20.0, 2.0), 0.0);
        assert_eq!(late_s(15.0, 20.0, 2.0), 5.0);
        // Past the planned arrival it keeps growing.
        assert_eq!(late_s(1000.0, 20.0, 2.0), 990.0);
        assert_eq!(late_s(10.0, 0.0, 0.0), 0.0);
    }

    #[test]
    fn conformance_follows_the_f3548_anchors() {
        use Conformance::*;
        let j = |now, late| judge(now, late, 10.0, 60.0);
        assert_eq!(j(Conforming, 10.0), Conforming);
        assert_eq!(j(Conforming, 10.5), Nonconforming);
        assert_eq!(
            j(Nonconforming, 3.0),
            Conforming,
            "a late flight may recover"
        );
        assert_eq!(j(Nonconforming, 61.0), Contingent);
        assert_eq!(j(Conforming, 61.0), Contingent);
        assert_eq!(
            j(Contingent, 0.0),
            Contingent,
            "contingent stays for the operator"
        );
    }
}
