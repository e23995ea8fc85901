//! A uniform grid over the drones' horizontal positions, rebuilt every step into buffers
//! allocated once: the spatial index behind every pairwise computation of the env (the K
//! nearest neighbours of the observations, the separation penalty, the drone–drone and
//! drone–obstacle continuous collision checks, the distance metrics).
//!
//! The grid only ever *proposes candidates*: every distance the env uses is computed by the
//! same expression as the all-pairs code ([`PairSearch::AllPairs`], kept as the reference), and
//! every query covers a conservative superset of the points it must see, so results are
//! bit-identical to the reference (tests/spatial.rs). Two facts make that hold in floating
//! point: the cell index `floor((x − x0)/h)` is monotone in x (IEEE subtraction and
//! multiplication by a positive constant are monotone), and every query radius carries a slack
//! of 10⁻⁷ m + 10⁻¹² × |coordinate|, far above the rounding of any distance involved.
//!
//! Cells are squares of side h in the x–y plane (m); z is ignored by the index (a horizontal
//! lower bound is a lower bound of the 3-D distance). h is chosen per build from the bounding
//! box of the indexed points (≈ 2 points per cell, never below the caller's minimum, at most
//! 4N + 16 cells). Measured against a k-d tree crate: not needed — a rebuild is one counting
//! sort (O(N)), and queries touch 9–25 cells (see README "Benchmark").

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// How the env finds pairs of nearby drones.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PairSearch {
    /// Compare every pair (O(N²)): the reference.
    AllPairs,
    /// The uniform grid of this module (O(N) per step for bounded density).
    #[default]
    Grid,
}

/// Conservative slack added to every query radius, m.
#[inline]
pub fn slack(at: f64) -> f64 {
    1e-7 + 1e-12 * at.abs()
}

/// The grid. Indices of points are u32 internally (N ≤ 4096).
#[derive(Clone, Debug, Default)]
pub struct UniformGrid {
    /// Cell side h, m, and its inverse.
    h: f64,
    inv: f64,
    /// Lower-left corner of cell (0, 0), m.
    x0: f64,
    y0: f64,
    nx: usize,
    ny: usize,
    /// start[c]..start[c+1] are the items of cell c = cy·nx + cx.
    start: Vec<u32>,
    /// Indexed points sorted by cell, ascending index within a cell.
    items: Vec<u32>,
    /// Positions in item order (for locality).
    ipos: Vec<Vector3<f64>>,
    /// Cell of each point (u32::MAX when not indexed).
    cell_of: Vec<u32>,
    /// Largest |coordinate| among the indexed points, m (for the slack).
    extent: f64,
}

impl UniformGrid {
    /// A grid for up to `n` points; every later build reuses these allocations.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            start: Vec::with_capacity(Self::max_cells(n) + 1),
            items: Vec::with_capacity(n),
            ipos: Vec::with_capacity(n),
            cell_of: Vec::with_capacity(n),
            ..Default::default()
        }
    }

    fn max_cells(n: usize) -> usize {
        4 * n + 16
    }

    /// Cell side of the last build, m.
    pub fn cell_size(&self) -> f64 {
        self.h
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Indexes the points `pos[i]` with `include[i]`; cells are at least `min_cell` m wide.
    pub fn build(&mut self, pos: &[Vector3<f64>], include: &[bool], min_cell: f64) {
        let n = pos.len();
        self.cell_of.clear();
        self.cell_of.resize(n, u32::MAX);
        self.items.clear();
        self.ipos.clear();
        self.start.clear();
        let (mut lx, mut ly, mut hx, mut hy) = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        let mut m = 0usize;
        let mut extent: f64 = 0.0;
        for (p, _) in pos.iter().zip(include).filter(|(_, &inc)| inc) {
            lx = lx.min(p.x);
            ly = ly.min(p.y);
            hx = hx.max(p.x);
            hy = hy.max(p.y);
            extent = extent.max(p.x.abs()).max(p.y.abs());
            m += 1;
        }
        self.extent = extent;
        if m == 0 {
            self.nx = 0;
            self.ny = 0;
            self.start.push(0);
            return;
        }
        let (wx, wy) = (hx - lx, hy - ly);
        let min_cell = if min_cell.is_finite() && min_cell > 0.0 {
            min_cell
        } else {
            1.0
        };
        self.x0 = lx;
        self.y0 = ly;
        if !(wx <= 1e150 && wy <= 1e150) {
            // Absurd extents (only a restored state can hold them): one cell, i.e. all pairs.
            self.h = f64::INFINITY;
            self.inv = 0.0;
            self.nx = 1;
            self.ny = 1;
        } else {
            // About two points per cell over the bounding box.
            let area = wx.max(min_cell) * wy.max(min_cell);
            let mut h = (2.0 * area / m as f64).sqrt().max(min_cell);
            let cap = Self::max_cells(n);
            let dims = |h: f64| {
                let side = |w: f64| ((w * (1.0 / h)) as usize).saturating_add(1);
                (side(wx), side(wy))
            };
            while {
                let (a, b) = dims(h);
                a.saturating_mul(b) > cap
            } {
                h *= 1.25;
            }
            self.h = h;
            self.inv = 1.0 / h;
            (self.nx, self.ny) = dims(h);
        }
        let nc = self.nx * self.ny;
        self.start.resize(nc + 1, 0);
        for (i, p) in pos.iter().enumerate() {
            if include[i] {
                let c = self.cell_index(*p);
                self.cell_of[i] = c as u32;
                self.start[c + 1] += 1;
            }
        }
        for c in 0..nc {
            self.start[c + 1] += self.start[c];
        }
        // Stable fill: `items` takes the final layout; a running cursor per cell lives in
        // `start[c]` (shifted back afterwards).
        self.items.resize(m, 0);
        self.ipos.resize(m, Vector3::zeros());
        for (i, (&c, p)) in self.cell_of.iter().zip(pos).enumerate() {
            if c != u32::MAX {
                let at = self.start[c as usize] as usize;
                self.items[at] = i as u32;
                self.ipos[at] = *p;
                self.start[c as usize] += 1;
            }
        }
        for c in (1..=nc).rev() {
            self.start[c] = self.start[c - 1];
        }
        self.start[0] = 0;
    }

    #[inline]
    fn coord(&self, v: f64, v0: f64, n: usize) -> isize {
        // Truncation is the floor for t ≥ 0; NaN never reaches here (finite positions).
        let t = (v - v0) * self.inv;
        if t < 0.0 {
            -1
        } else if t >= n as f64 {
            n as isize
        } else {
            t as isize
        }
    }

    #[inline]
    fn cell_index(&self, p: Vector3<f64>) -> usize {
        let cx = self
            .coord(p.x, self.x0, self.nx)
            .clamp(0, self.nx as isize - 1) as usize;
        let cy = self
            .coord(p.y, self.y0, self.ny)
            .clamp(0, self.ny as isize - 1) as usize;
        cy * self.nx + cx
    }

    /// Calls `f(j, pos_j)` for every indexed point whose horizontal offset from `p` is at
    /// most `r` in both x and y (and possibly for a few more), cell by cell.
    #[inline]
    pub fn for_each_near(&self, p: Vector3<f64>, r: f64, mut f: impl FnMut(usize, &Vector3<f64>)) {
        if self.nx == 0 {
            return;
        }
        let r = r + slack(self.extent.max(p.x.abs()).max(p.y.abs()));
        let last_x = self.nx as isize - 1;
        let last_y = self.ny as isize - 1;
        let cx0 = self.coord(p.x - r, self.x0, self.nx).max(0);
        let cx1 = self.coord(p.x + r, self.x0, self.nx).min(last_x);
        let cy0 = self.coord(p.y - r, self.y0, self.ny).max(0);
        let cy1 = self.coord(p.y + r, self.y0, self.ny).min(last_y);
        if cx0 > cx1 || cy0 > cy1 {
            return;
        }
        for cy in cy0 as usize..=cy1 as usize {
            let row = cy * self.nx;
            let a = self.start[row + cx0 as usize] as usize;
            let b = self.start[row + cx1 as usize + 1] as usize;
            for t in a..b {
                f(self.items[t] as usize, &self.ipos[t]);
            }
        }
    }

    /// The `k` nearest indexed points j ≠ `exclude` with `keep(j)`, by squared distance
    /// `(pos_j − p).norm_squared()` with ties broken by the smaller index — exactly the order
    /// of the all-pairs selection — written ascending into `out[..count]`; returns count.
    pub fn knn(
        &self,
        p: Vector3<f64>,
        exclude: usize,
        k: usize,
        keep: impl Fn(usize) -> bool,
        out: &mut [(f64, usize)],
    ) -> usize {
        if k == 0 || self.nx == 0 {
            return 0;
        }
        let s = slack(self.extent.max(p.x.abs()).max(p.y.abs()));
        let (nx, ny) = (self.nx as isize, self.ny as isize);
        let cx = self.coord(p.x, self.x0, self.nx).clamp(0, nx - 1);
        let cy = self.coord(p.y, self.y0, self.ny).clamp(0, ny - 1);
        let mut count = 0usize;
        // The 3 × 3 block first (rows of cells are contiguous in `items`), then rings of
        // growing Chebyshev radius r, clipped to the grid.
        let mut r: isize = 1;
        for yy in (cy - 1).max(0)..=(cy + 1).min(ny - 1) {
            let row = yy * nx;
            let (a, b) = ((cx - 1).max(0), (cx + 1).min(nx - 1));
            self.visit(row + a, row + b + 1, p, exclude, k, &keep, out, &mut count);
        }
        loop {
            let (x0, x1, y0, y1) = (cx - r, cx + r, cy - r, cy + r);
            if x0 <= 0 && y0 <= 0 && x1 >= nx - 1 && y1 >= ny - 1 {
                return count;
            }
            if count == k {
                // Every unexplored point lies outside the block of cells [x0, x1] × [y0, y1]:
                // its horizontal distance to p is at least `bound`.
                let mut bound = f64::INFINITY;
                if x0 > 0 {
                    bound = bound.min(p.x - (self.x0 + x0 as f64 * self.h));
                }
                if x1 < nx - 1 {
                    bound = bound.min(self.x0 + (x1 + 1) as f64 * self.h - p.x);
                }
                if y0 > 0 {
                    bound = bound.min(p.y - (self.y0 + y0 as f64 * self.h));
                }
                if y1 < ny - 1 {
                    bound = bound.min(self.y0 + (y1 + 1) as f64 * self.h - p.y);
                }
                let bound = bound - s;
                if bound > 0.0 && out[k - 1].0 < bound * bound {
                    return count;
                }
            }
            r += 1;
            let (x0, x1, y0, y1) = (cx - r, cx + r, cy - r, cy + r);
            let (a, b) = (x0.max(0), x1.min(nx - 1));
            for yy in y0.max(0)..=y1.min(ny - 1) {
                let row = yy * nx;
                if yy == y0 || yy == y1 {
                    self.visit(row + a, row + b + 1, p, exclude, k, &keep, out, &mut count);
                } else {
                    if x0 >= 0 {
                        self.visit(
                            row + x0,
                            row + x0 + 1,
                            p,
                            exclude,
                            k,
                            &keep,
                            out,
                            &mut count,
                        );
                    }
                    if x1 < nx {
                        self.visit(
                            row + x1,
                            row + x1 + 1,
                            p,
                            exclude,
                            k,
                            &keep,
                            out,
                            &mut count,
                        );
                    }
                }
            }
        }
    }

    /// Offers the points of cells `c0..c1` to the sorted top-k list `out[..count]`.
    #[allow(
        clippy::too_many_arguments,
        reason = "the ring search's state, passed explicitly to keep the borrow of `out` local"
    )]
    #[inline]
    fn visit(
        &self,
        c0: isize,
        c1: isize,
        p: Vector3<f64>,
        exclude: usize,
        k: usize,
        keep: &impl Fn(usize) -> bool,
        out: &mut [(f64, usize)],
        count: &mut usize,
    ) {
        for t in self.start[c0 as usize] as usize..self.start[c1 as usize] as usize {
            let j = self.items[t] as usize;
            if j == exclude || !keep(j) {
                continue;
            }
            insert_top_k(out, count, k, ((self.ipos[t] - p).norm_squared(), j));
        }
    }
}

/// Inserts `cand` into `top[..*count]`, kept sorted ascending by (key, index) and at most `k`
/// long (`top` holds at least `k` entries): the result does not depend on the order in which
/// candidates arrive.
#[inline]
pub fn insert_top_k(top: &mut [(f64, usize)], count: &mut usize, k: usize, cand: (f64, usize)) {
    let mut at = if *count < k {
        *count += 1;
        *count - 1
    } else if cand < top[k - 1] {
        k - 1
    } else {
        return;
    };
    while at > 0 && cand < top[at - 1] {
        top[at] = top[at - 1];
        at -= 1;
    }
    top[at] = cand;
}

/// The reference: the k nearest points j ≠ `exclude` with `keep(j)` by a partial selection
/// sort of (squared distance, index) over all points — the all-pairs code of the observation.
pub fn knn_all_pairs(
    pos: &[Vector3<f64>],
    p: Vector3<f64>,
    exclude: usize,
    k: usize,
    keep: impl Fn(usize) -> bool,
    scratch: &mut [(f64, usize)],
) -> usize {
    let mut m = 0;
    for (j, q) in pos.iter().enumerate() {
        if j != exclude && keep(j) {
            scratch[m] = ((q - p).norm_squared(), j);
            m += 1;
        }
    }
    let k = k.min(m);
    for a in 0..k {
        let mut best = a;
        for b in (a + 1)..m {
            if scratch[b] < scratch[best] {
                best = b;
            }
        }
        scratch.swap(a, best);
    }
    k
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream_rng, uniform, Stream};

    fn swarm(n: usize, seed: u64, lattice: bool) -> Vec<Vector3<f64>> {
        let mut r = stream_rng(seed, Stream::Scenario);
        (0..n)
            .map(|_| {
                if lattice {
                    // Integer lattice: many exact ties in distance.
                    Vector3::new(
                        uniform(&mut r, [0.0, 20.0]).floor(),
                        uniform(&mut r, [0.0, 20.0]).floor(),
                        uniform(&mut r, [0.0, 2.0]).floor(),
                    )
                } else {
                    Vector3::new(
                        uniform(&mut r, [-150.0, 150.0]),
                        uniform(&mut r, [-80.0, 80.0]),
                        uniform(&mut r, [5.0, 15.0]),
                    )
                }
            })
            .collect()
    }

    #[test]
    fn knn_matches_the_selection_sort_with_ties() {
        for (n, lattice, k) in [
            (1, false, 4),
            (2, true, 4),
            (13, true, 12),
            (300, true, 4),
            (300, false, 9),
            (2000, false, 4),
            (2000, true, 6),
        ] {
            let pos = swarm(n, n as u64, lattice);
            let include: Vec<bool> = (0..n).map(|i| i % 7 != 3).collect();
            let keep = |j: usize| j % 5 != 1;
            let mut g = UniformGrid::with_capacity(n);
            g.build(&pos, &include, 1.5);
            let mut a = vec![(0.0, 0); n];
            let mut b = vec![(0.0, 0); n];
            for i in 0..n {
                let ka = g.knn(pos[i], i, k, |j| include[j] && keep(j), &mut a);
                let kb = knn_all_pairs(&pos, pos[i], i, k, |j| include[j] && keep(j), &mut b);
                assert_eq!(&a[..ka], &b[..kb], "n = {n}, drone {i}");
            }
        }
    }

    #[test]
    fn absurd_extents_fall_back_to_one_cell() {
        let mut pos = swarm(50, 3, false);
        pos[7].x = 1.5e308;
        pos[9].y = -1.7e308;
        let mut wide = pos.clone();
        wide[7].x = 1e140;
        wide[9].y = -1e140;
        let include = vec![true; pos.len()];
        let mut g = UniformGrid::with_capacity(pos.len());
        g.build(&pos, &include, 1.0);
        assert_eq!((g.nx, g.ny), (1, 1));
        let mut g2 = UniformGrid::with_capacity(wide.len());
        g2.build(&wide, &include, 1.0);
        assert!(g2.nx >= 1 && g2.ny >= 1 && g2.nx * g2.ny <= UniformGrid::max_cells(50));
        let (mut a2, mut b2) = (vec![(0.0, 0); 50], vec![(0.0, 0); 50]);
        for i in 0..wide.len() {
            let ka = g2.knn(wide[i], i, 5, |_| true, &mut a2);
            let kb = knn_all_pairs(&wide, wide[i], i, 5, |_| true, &mut b2);
            assert_eq!(&a2[..ka], &b2[..kb]);
        }
        let (mut a, mut b) = (vec![(0.0, 0); 50], vec![(0.0, 0); 50]);
        for i in 0..pos.len() {
            let ka = g.knn(pos[i], i, 5, |_| true, &mut a);
            let kb = knn_all_pairs(&pos, pos[i], i, 5, |_| true, &mut b);
            assert_eq!(&a[..ka], &b[..kb]);
            let mut seen = 0;
            g.for_each_near(pos[i], 1.0, |_, _| seen += 1);
            assert_eq!(seen, pos.len());
        }
    }

    #[test]
    fn near_queries_cover_the_square() {
        let pos = swarm(2000, 5, false);
        let include = vec![true; pos.len()];
        let mut g = UniformGrid::with_capacity(pos.len());
        g.build(&pos, &include, 2.0);
        for (i, p) in pos.iter().enumerate().step_by(17) {
            for r in [0.0, 1.0, 7.5, 40.0] {
                let mut got = vec![];
                g.for_each_near(*p, r, |j, q| {
                    assert_eq!(*q, pos[j]);
                    got.push(j)
                });
                let mut seen = vec![false; pos.len()];
                for &j in &got {
                    assert!(!seen[j], "duplicate {j}");
                    seen[j] = true;
                }
                for (j, q) in pos.iter().enumerate() {
                    if (q.x - p.x).abs() <= r && (q.y - p.y).abs() <= r {
                        assert!(seen[j], "drone {i}, r {r}: missed {j}");
                    }
                }
            }
        }
    }

    #[test]
    fn rebuilds_do_not_allocate_and_empty_grids_answer_nothing() {
        let pos = swarm(500, 1, false);
        let mut g = UniformGrid::with_capacity(pos.len());
        let caps = |g: &UniformGrid| {
            (
                g.start.capacity(),
                g.items.capacity(),
                g.ipos.capacity(),
                g.cell_of.capacity(),
            )
        };
        let before = caps(&g);
        for s in 0..20 {
            let p = swarm(500, s, s % 2 == 0);
            let inc: Vec<bool> = (0..500)
                .map(|i| !(i + s as usize).is_multiple_of(3))
                .collect();
            g.build(&p, &inc, 0.5 + s as f64);
        }
        assert_eq!(caps(&g), before);
        g.build(&pos, &[false; 500], 1.0);
        let mut out = [(0.0, 0); 4];
        assert_eq!(g.knn(pos[0], 0, 4, |_| true, &mut out), 0);
        g.for_each_near(pos[0], 100.0, |_, _| panic!("empty"));
    }
}
