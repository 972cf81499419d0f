//! The route metric: what a move between two segment centres costs as it is flown, the
//! search's lower bounds on it, and how a hop is flown (its legs and climb point). The A*,
//! the time-window search, the motion model, the landmarks and every host peer price moves
//! with these functions, which [`crate::astar`] re-exports.

/// The cost of the move from segment centre `a` to segment centre `b`, as it is flown: along
/// a floor, the straight line between the two centres (the paper's Eq. 6); between floors (a
/// hop: the centres' altitudes differ), along the floor left's axis to where the two segments
/// overlap, the climb or descent, then along the next floor's axis to its centre, which on a
/// grid's axis-aligned floors is `|dx| + |dy| + |dz|` ([`legs`] splits it). The one place the
/// route metric is written: the A*, the time-window search, the motion model, the landmarks
/// and every host peer price moves with it.
///
/// Never below [`straight`], so the straight line to the goal stays an admissible and
/// consistent heuristic (the triangle inequality holds for it edge by edge).
#[inline(always)]
pub fn metric(a: [f32; 3], b: [f32; 3]) -> f32 {
    let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    if dz == 0.0 {
        sqrt(dx * dx + dy * dy)
    } else {
        dx.abs() + dy.abs() + dz.abs()
    }
}

/// The straight line between two centres (the paper's heuristic H, Eq. 4, and the measure
/// route figures are given against).
#[inline]
pub fn straight(a: [f32; 3], b: [f32; 3]) -> f32 {
    let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    sqrt(dx * dx + dy * dy + dz * dz)
}

/// The search's heuristic: the horizontal distance between the two centres plus the climb,
/// a lower bound on [`metric`] summed along any path between them (every move's horizontal
/// part is at least its horizontal chord, its vertical part is its climb, and chords and
/// climbs add up by the triangle inequality), and consistent for the same reason, edge by
/// edge. Never below [`straight`]: across floors it is the tighter bound (by up to 30% for a
/// trip as long as it climbs), which is where the metric prices what the straight line hides.
#[inline(always)]
pub fn heuristic(a: [f32; 3], b: [f32; 3]) -> f32 {
    let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    sqrt(dx * dx + dy * dy) + dz.abs()
}

/// How the move from centre `a` to centre `b` is flown, metres: `(on a's floor, climb, on
/// b's floor)`, adding up to [`metric`]. Along a floor the move is cut halfway (each segment
/// holds half of it, the motion model's rule); a hop flies along `a`'s axis (`a_along_x`: its
/// direction is +-x) to the climb point, then climbs, then flies along the other axis to
/// `b`'s centre.
pub fn legs(a: [f32; 3], a_along_x: bool, b: [f32; 3]) -> (f32, f32, f32) {
    let (dx, dy, dz) = (
        (a[0] - b[0]).abs(),
        (a[1] - b[1]).abs(),
        (a[2] - b[2]).abs(),
    );
    if dz == 0.0 {
        let half = 0.5 * sqrt(dx * dx + dy * dy);
        (half, 0.0, half)
    } else if a_along_x {
        (dx, dz, dy)
    } else {
        (dy, dz, dx)
    }
}

/// Where a hop from centre `a` to centre `b` climbs, `[x, y]`: along `a`'s axis
/// (`a_along_x`: its direction is +-x) to the line of `b`'s centre ([`legs`]' first part).
pub fn climb_point(a: [f32; 3], a_along_x: bool, b: [f32; 3]) -> [f32; 2] {
    if a_along_x {
        [b[0], a[1]]
    } else {
        [a[0], b[1]]
    }
}

/// The FPU's square root: libm's portable one costs a few hundred instructions on a
/// Cortex-M4, which made it most of an A* search (measured with `bench firmware`). Both are
/// correctly rounded IEEE square roots, so the results are bit-identical on every target.
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
use fpu::sqrt;

/// VSQRT.F32. `asm!` cannot name FPU registers on a single-precision FPU (its `sreg` class
/// wants the double-precision `vfp2` feature), so the instruction lives in a two-line
/// function with the hard-float calling convention.
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
mod fpu {
    #![allow(unsafe_code)]

    core::arch::global_asm!(
        ".section .text.skyroad_vsqrt,\"ax\",%progbits",
        ".global skyroad_vsqrt",
        ".type skyroad_vsqrt,%function",
        ".thumb_func",
        ".fpu fpv4-sp-d16",
        "skyroad_vsqrt:",
        "vsqrt.f32 s0, s0",
        "bx lr",
        ".size skyroad_vsqrt, . - skyroad_vsqrt",
    );

    extern "C" {
        fn skyroad_vsqrt(x: f32) -> f32;
    }

    pub(super) fn sqrt(x: f32) -> f32 {
        // SAFETY: `skyroad_vsqrt` is VSQRT.F32 on s0 and a return: it reads its argument,
        // touches no memory and no other register, and follows the hard-float AAPCS
        // (argument and result in s0) that `extern "C"` means on eabihf targets, all of which
        // have the FPU it needs.
        unsafe { skyroad_vsqrt(x) }
    }
}

#[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
fn sqrt(x: f32) -> f32 {
    libm::sqrtf(x)
}
