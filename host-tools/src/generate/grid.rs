//! Grid helpers shared by the keep-out and skyroad passes.

/// The cell grid of a floor: `nx` x `ny` square cells of `cell_m` metres, cell `(ix, iy)` at
/// index `iy * nx + ix`, x east (or along the city frame's x when it is turned).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geometry {
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// Cell side, metres.
    pub cell_m: f64,
}

impl Geometry {
    /// The grid of `city`.
    pub fn of(city: &crate::city::City) -> Self {
        Self {
            nx: city.grid.nx as usize,
            ny: city.grid.ny as usize,
            cell_m: city.grid.cell_m,
        }
    }

    /// Cells on one floor.
    pub fn cells(&self) -> usize {
        self.nx * self.ny
    }
}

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
