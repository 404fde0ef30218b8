//! A uniform grid of square cells over the arena, rebuilt each step by counting sort.
//!
//! With cells as wide as the largest query radius, every neighbour of a robot lies in its own
//! or one of the 8 surrounding cells. Robots are stored contiguously by cell in index order,
//! so iteration order (and every result built on it) is deterministic. No allocation after
//! construction.

/// Robots bucketed by cell.
#[derive(Clone, Debug)]
pub struct Grid {
    cell: f64,
    nx: usize,
    ny: usize,
    /// `start[c]..start[c + 1]` indexes `items` for cell c.
    start: Vec<u32>,
    items: Vec<u32>,
    /// Each robot's cell as (column, row): the block around it without a division; the
    /// cell's index is `row * nx + column`.
    cell_xy_of_robot: Vec<[u32; 2]>,
    /// Where each robot sits in `items`.
    slot_of_robot: Vec<u32>,
    /// Each robot's position, stored in `items` order: a scan of a row of cells reads it
    /// contiguously instead of gathering from the callers' x and y.
    items_xy: Vec<[f64; 2]>,
    /// The positions of the last rebuild: a rebuild at the same positions (bit for bit) would
    /// give the same buckets, so it is skipped (the step loop rebuilds for the channel after
    /// the moves, then the world at the next step's start, with no move between).
    built_x: Vec<f64>,
    built_y: Vec<f64>,
}

impl Grid {
    /// A grid over `width x height` metres with cells of `cell` metres (at least one cell).
    pub fn new(width: f64, height: f64, cell: f64, robots: usize) -> Grid {
        let nx = ((width / cell).ceil() as usize).max(1);
        let ny = ((height / cell).ceil() as usize).max(1);
        Grid {
            cell,
            nx,
            ny,
            start: vec![0; nx * ny + 1],
            items: vec![0; robots],
            cell_xy_of_robot: vec![[0; 2]; robots],
            slot_of_robot: vec![0; robots],
            items_xy: vec![[0.0; 2]; robots],
            built_x: Vec::with_capacity(robots),
            built_y: Vec::with_capacity(robots),
        }
    }

    /// The cell width, metres: every pair closer than this lies in adjacent cells.
    pub fn cell(&self) -> f64 {
        self.cell
    }

    /// Cell coordinates of a point (clamped into the grid).
    #[inline]
    pub fn cell_of(&self, x: f64, y: f64) -> (usize, usize) {
        let cx = ((x / self.cell) as isize).clamp(0, self.nx as isize - 1) as usize;
        let cy = ((y / self.cell) as isize).clamp(0, self.ny as isize - 1) as usize;
        (cx, cy)
    }

    /// Re-buckets the robots at positions (x, y).
    pub fn rebuild(&mut self, x: &[f64], y: &[f64]) {
        let same = |a: &[f64], b: &[f64]| {
            a.len() == b.len() && a.iter().zip(b).all(|(p, q)| p.to_bits() == q.to_bits())
        };
        if same(x, &self.built_x) && same(y, &self.built_y) {
            return;
        }
        self.built_x.clear();
        self.built_x.extend_from_slice(x);
        self.built_y.clear();
        self.built_y.extend_from_slice(y);
        let n = x.len();
        if self.items.len() != n {
            self.items.resize(n, 0);
            self.cell_xy_of_robot.resize(n, [0; 2]);
            self.slot_of_robot.resize(n, 0);
            self.items_xy.resize(n, [0.0; 2]);
        }
        // Counts per cell, then each cell's end, then robots placed from the back with a
        // falling cursor (so each cell keeps index order and its cursor ends at its start).
        let cells = self.nx * self.ny;
        self.start.iter_mut().for_each(|s| *s = 0);
        for i in 0..n {
            let (cx, cy) = self.cell_of(x[i], y[i]);
            self.cell_xy_of_robot[i] = [cx as u32, cy as u32];
            self.start[cy * self.nx + cx] += 1;
        }
        for c in 1..cells {
            self.start[c] += self.start[c - 1];
        }
        self.start[cells] = n as u32;
        for i in (0..n).rev() {
            let [cx, cy] = self.cell_xy_of_robot[i];
            let c = cy as usize * self.nx + cx as usize;
            self.start[c] -= 1;
            let at = self.start[c] as usize;
            self.items[at] = i as u32;
            self.items_xy[at] = [x[i], y[i]];
            self.slot_of_robot[i] = at as u32;
        }
    }

    /// Robots in the 3 x 3 block of cells around (cx, cy), cell by cell, each in index order.
    #[inline]
    pub fn neighbours(&self, cx: usize, cy: usize) -> impl Iterator<Item = u32> + '_ {
        let x0 = cx.saturating_sub(1);
        let x1 = (cx + 1).min(self.nx - 1);
        let y0 = cy.saturating_sub(1);
        let y1 = (cy + 1).min(self.ny - 1);
        (y0..=y1).flat_map(move |gy| {
            // Cells x0..=x1 of row gy are contiguous in `items`.
            let a = self.start[gy * self.nx + x0] as usize;
            let b = self.start[gy * self.nx + x1 + 1] as usize;
            self.items[a..b].iter().copied()
        })
    }

    /// Where robot `i` sits in the item order [`Grid::row_spans`] indexes.
    #[inline]
    pub fn slot_of(&self, i: usize) -> usize {
        self.slot_of_robot[i] as usize
    }

    /// The robot at position `slot` of the item order.
    #[inline]
    pub fn item(&self, slot: usize) -> u32 {
        self.items[slot]
    }

    /// The 3 x 3 block around (cx, cy) as up to 3 ranges of item positions, one per row of
    /// cells, in [`Grid::neighbours`]' order (an absent row is an empty range).
    #[inline]
    pub fn row_spans(&self, cx: usize, cy: usize) -> [(usize, usize); 3] {
        let x0 = cx.saturating_sub(1);
        let x1 = (cx + 1).min(self.nx - 1);
        let y0 = cy.saturating_sub(1);
        let rows = (cy + 1).min(self.ny - 1) + 1 - y0;
        let mut spans = [(0, 0); 3];
        for (k, span) in spans.iter_mut().enumerate() {
            if k < rows {
                let row = (y0 + k) * self.nx;
                *span = (
                    self.start[row + x0] as usize,
                    self.start[row + x1 + 1] as usize,
                );
            }
        }
        spans
    }

    /// The cells within `r` (below the cell width) of the point (x, y) along each axis, as up
    /// to 3 ranges of item positions, one per row of cells (an absent row is an empty range):
    /// every robot closer than `r` along both axes is in them, as a robot's cell is the same
    /// monotone function of its coordinates. Fewer cells than [`Grid::row_spans`]' 3 x 3
    /// block when `r` is small against the cell.
    #[inline]
    pub fn row_spans_around(&self, x: f64, y: f64, r: f64) -> [(usize, usize); 3] {
        debug_assert!(
            r < self.cell,
            "a reach of {r} m in cells of {} m",
            self.cell
        );
        let (x0, y0) = self.cell_of(x - r, y - r);
        let (x1, y1) = self.cell_of(x + r, y + r);
        let mut spans = [(0, 0); 3];
        for (k, span) in spans.iter_mut().enumerate() {
            let gy = y0 + k;
            if gy <= y1 {
                let row = gy * self.nx;
                *span = (
                    self.start[row + x0] as usize,
                    self.start[row + x1 + 1] as usize,
                );
            }
        }
        spans
    }

    /// The positions of the last rebuild in item order (`items_xy()[slot_of(i)]` is robot
    /// `i`'s, the same bits as the x and y it was built from).
    #[inline]
    pub fn items_xy(&self) -> &[[f64; 2]] {
        &self.items_xy
    }

    /// The robots in item order.
    #[inline]
    pub fn items(&self) -> &[u32] {
        &self.items
    }

    /// Rows of cells (along y).
    #[inline]
    pub fn rows(&self) -> usize {
        self.ny
    }

    /// The end of row `gy` in item order: items `row_end(gy - 1)..row_end(gy)` lie in row gy
    /// (its cells in x order).
    #[inline]
    pub fn row_end(&self, gy: usize) -> usize {
        self.start[((gy + 1) * self.nx).min(self.nx * self.ny)] as usize
    }

    /// [`Grid::row_spans`] of the block around robot `i`'s cell.
    #[inline]
    pub fn row_spans_of(&self, i: usize) -> [(usize, usize); 3] {
        let [cx, cy] = self.cell_xy_of_robot[i];
        self.row_spans(cx as usize, cy as usize)
    }

    /// Robots near robot `i` (candidates within one cell width; the caller checks distance).
    #[inline]
    pub fn near(&self, i: usize) -> impl Iterator<Item = u32> + '_ {
        let [cx, cy] = self.cell_xy_of_robot[i];
        self.neighbours(cx as usize, cy as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform draws in [0, 1) from a 64-bit LCG seeded with `seed`.
    fn uniform(mut s: u64) -> impl FnMut() -> f64 {
        move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// `row_spans_around` holds every robot closer than `r` along both axes, and only robots
    /// of the 3 x 3 block, points inside and outside the grid's edges included.
    #[test]
    fn row_spans_around_hold_every_robot_that_close() {
        let mut r = uniform(7);
        let n = 200;
        let (x, y): (Vec<f64>, Vec<f64>) =
            (0..n).map(|_| (r() * 0.7 - 0.05, r() * 0.7 - 0.05)).unzip();
        let mut g = Grid::new(0.6, 0.6, 0.1, n);
        g.rebuild(&x, &y);
        for _ in 0..2000 {
            let (px, py, reach) = (r() * 0.8 - 0.1, r() * 0.8 - 0.1, r() * 0.0999);
            let inside: Vec<u32> = g
                .row_spans_around(px, py, reach)
                .iter()
                .flat_map(|&(a, b)| (a..b).map(|k| g.item(k)))
                .collect();
            let (cx, cy) = g.cell_of(px, py);
            let block: Vec<u32> = g.neighbours(cx, cy).collect();
            for i in 0..n {
                if (x[i] - px).abs() < reach && (y[i] - py).abs() < reach {
                    assert!(inside.contains(&(i as u32)), "robot {i} near ({px}, {py})");
                }
            }
            assert!(inside.iter().all(|j| block.contains(j)));
        }
    }

    #[test]
    fn row_spans_and_slots_walk_the_neighbours_in_their_order() {
        let mut u = uniform(99);
        let mut r = || u() * 0.55;
        let (x, y): (Vec<f64>, Vec<f64>) = (0..120).map(|_| (r(), r())).unzip();
        let mut g = Grid::new(0.55, 0.55, 0.1, 120);
        g.rebuild(&x, &y);
        for i in 0..120 {
            assert_eq!(g.item(g.slot_of(i)), i as u32);
            let (cx, cy) = g.cell_of(x[i], y[i]);
            let by_spans: Vec<u32> = g
                .row_spans(cx, cy)
                .iter()
                .flat_map(|&(a, b)| (a..b).map(|k| g.item(k)))
                .collect();
            let by_cells: Vec<u32> = g.neighbours(cx, cy).collect();
            assert_eq!(by_spans, by_cells, "robot {i}");
            assert_eq!(g.row_spans_of(i), g.row_spans(cx, cy));
            assert_eq!(g.items_xy()[g.slot_of(i)], [x[i], y[i]]);
        }
    }

    #[test]
    fn finds_every_pair_within_one_cell() {
        let mut r = uniform(12345);
        let (x, y): (Vec<f64>, Vec<f64>) = (0..300).map(|_| (r(), r())).unzip();
        let mut g = Grid::new(1.0, 1.0, 0.1, 300);
        g.rebuild(&x, &y);
        for i in 0..300 {
            let near: Vec<u32> = g.near(i).collect();
            for j in 0..300 {
                let (dx, dy) = (x[i] - x[j], y[i] - y[j]);
                let d = (dx * dx + dy * dy).sqrt();
                if d < 0.1 {
                    assert!(near.contains(&(j as u32)), "{i} {j} at {d}");
                }
            }
        }
    }
}
