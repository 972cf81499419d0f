//! Grid helpers shared by the keep-out and skyroad passes.

/// Cell label for "none" (no zone, no band, no segment).
pub const NONE: u32 = u32::MAX;

/// 4-connected components of equal labels (ignoring [`NONE`]); returns per-cell component
/// and each component's label.
pub fn components(cls: &[u32], nx: usize, ny: usize) -> (Vec<u32>, Vec<u32>) {
    let mut comp = vec![NONE; nx * ny];
    let mut labels = Vec::new();
    let mut stack = Vec::new();
    for start in 0..nx * ny {
        if cls[start] == NONE || comp[start] != NONE {
            continue;
        }
        let id = labels.len() as u32;
        labels.push(cls[start]);
        comp[start] = id;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let (ix, iy) = (i % nx, i / nx);
            let mut visit = |j: usize| {
                if cls[j] == cls[i] && comp[j] == NONE {
                    comp[j] = id;
                    stack.push(j);
                }
            };
            if ix > 0 {
                visit(i - 1);
            }
            if ix + 1 < nx {
                visit(i + 1);
            }
            if iy > 0 {
                visit(i - nx);
            }
            if iy + 1 < ny {
                visit(i + nx);
            }
        }
    }
    (comp, labels)
}
