//! Local repulsion terms of the expert (SPEC §4.1), added to the MPC input before saturation.
//! Positions in m, accelerations in m/s², world frame; distances are 3-D.

use nalgebra::Vector3;

/// k·(d₀ − d)·unit(p − q) for d < d₀, else 0 (a linear spring pushing p away from q).
/// Coincident points push along +y (any fixed direction; keeps the term finite).
#[inline]
pub fn push(p: Vector3<f64>, q: Vector3<f64>, d0: f64, k: f64) -> Vector3<f64> {
    let r = p - q;
    let d = r.norm();
    if d >= d0 {
        return Vector3::zeros();
    }
    let dir = if d > 1e-9 { r / d } else { Vector3::y() };
    dir * (k * (d0 - d))
}

/// Drone–drone repulsion on drone `i` from every other live drone within `d0`, gain `k`
/// (SPEC §4.1: 8 and 1.5 m).
pub fn from_drones(
    i: usize,
    pos: &[Vector3<f64>],
    alive: &[bool],
    d0: f64,
    k: f64,
) -> Vector3<f64> {
    let mut u = Vector3::zeros();
    for j in 0..pos.len() {
        if j != i && alive[j] {
            u += push(pos[i], pos[j], d0, k);
        }
    }
    u
}

/// Drone–drone repulsion for a whole swarm in O(N): a spatial hash of cubic cells of edge
/// d₀, rebuilt per step into preallocated buffers; each drone sums the pushes of the drones
/// in its 27 neighbouring cells **in increasing index order**, the order of [`from_drones`],
/// so the result is bit-identical to it (drones farther than d₀ push exactly 0 there, and
/// adding +0 changes no sum).
#[derive(Clone, Debug, Default)]
pub struct NeighbourGrid {
    /// Table size − 1 (a power of two ≥ 2N).
    mask: usize,
    /// Bucket of each live drone.
    bucket_of: Vec<usize>,
    /// Counting-sort layout: drones of bucket b are `entries[start[b]..start[b + 1]]`.
    start: Vec<usize>,
    entries: Vec<usize>,
    /// Scratch: candidate neighbours of one drone.
    cand: Vec<usize>,
    cell: f64,
}

#[inline]
fn bucket(c: [i64; 3], mask: usize) -> usize {
    let h = (c[0].wrapping_mul(0x9E37_79B9_7F4A_7C15_u64 as i64))
        ^ (c[1].wrapping_mul(0xC2B2_AE3D_27D4_EB4F_u64 as i64))
        ^ (c[2].wrapping_mul(0x1656_67B1_9E37_79F9_u64 as i64));
    (h as u64 >> 20) as usize & mask
}

impl NeighbourGrid {
    /// Buffers for up to `n` drones.
    pub fn with_capacity(n: usize) -> Self {
        let size = (2 * n.max(1)).next_power_of_two();
        Self {
            mask: size - 1,
            bucket_of: vec![0; n],
            start: vec![0; size + 1],
            entries: vec![0; n],
            cand: Vec::with_capacity(n),
            cell: 1.0,
        }
    }

    #[inline]
    fn cell_of(&self, p: Vector3<f64>) -> [i64; 3] {
        // Saturating float→int casts: far-away or non-finite positions land in edge cells,
        // which only costs candidates, never misses one (the distance test decides).
        [
            (p.x / self.cell).floor() as i64,
            (p.y / self.cell).floor() as i64,
            (p.z / self.cell).floor() as i64,
        ]
    }

    /// Rebuilds the grid for the live drones, cells of edge `d0` (m, > 0).
    pub fn rebuild(&mut self, pos: &[Vector3<f64>], alive: &[bool], d0: f64) {
        let n = pos.len();
        if self.bucket_of.len() < n {
            *self = Self::with_capacity(n);
        }
        self.cell = d0;
        self.start.fill(0);
        for i in 0..n {
            if alive[i] {
                let b = bucket(self.cell_of(pos[i]), self.mask);
                self.bucket_of[i] = b;
                self.start[b + 1] += 1;
            }
        }
        for b in 0..=self.mask {
            self.start[b + 1] += self.start[b];
        }
        // Fill in increasing index order (a cursor per bucket: start[b] moved forward, then
        // restored by shifting back one bucket).
        for (i, &live) in alive.iter().enumerate().take(n) {
            if live {
                let b = self.bucket_of[i];
                self.entries[self.start[b]] = i;
                self.start[b] += 1;
            }
        }
        for b in (1..=self.mask + 1).rev() {
            self.start[b] = self.start[b - 1];
        }
        self.start[0] = 0;
    }

    /// [`from_drones`] for drone `i` using the grid built by [`NeighbourGrid::rebuild`] with
    /// the same `pos`, `alive` and `d0`.
    pub fn from_drones(&mut self, i: usize, pos: &[Vector3<f64>], d0: f64, k: f64) -> Vector3<f64> {
        let c = self.cell_of(pos[i]);
        // The 27 neighbouring cells' buckets, each once (cells can share a bucket), so every
        // drone is a candidate at most once and `cand` never outgrows its N slots.
        let mut buckets = [0usize; 27];
        let mut nb = 0;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let cc = [
                        c[0].saturating_add(dx),
                        c[1].saturating_add(dy),
                        c[2].saturating_add(dz),
                    ];
                    buckets[nb] = bucket(cc, self.mask);
                    nb += 1;
                }
            }
        }
        buckets.sort_unstable();
        self.cand.clear();
        for (t, &b) in buckets.iter().enumerate() {
            if t > 0 && buckets[t - 1] == b {
                continue;
            }
            for &j in &self.entries[self.start[b]..self.start[b + 1]] {
                if j != i {
                    self.cand.push(j);
                }
            }
        }
        // Increasing index order, the order of the all-pairs sum.
        self.cand.sort_unstable();
        let mut u = Vector3::zeros();
        for &j in &self.cand {
            u += push(pos[i], pos[j], d0, k);
        }
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn grid_is_bit_identical_to_all_pairs() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut grid = NeighbourGrid::with_capacity(4);
        let mut interacting = 0;
        for (n, extent) in [(1, 1.0), (12, 3.0), (200, 8.0), (1200, 30.0), (2000, 12.0)] {
            let pos: Vec<Vector3<f64>> = (0..n)
                .map(|_| {
                    let mut p = Vector3::new(
                        rng.random_range(-extent..extent),
                        rng.random_range(-extent..extent),
                        rng.random_range(0.0..extent / 4.0),
                    );
                    // Some exactly on cell boundaries and some coincident.
                    if rng.random_bool(0.05) {
                        p = p.map(|v: f64| (v / 1.5).round() * 1.5);
                    }
                    p
                })
                .collect();
            let alive: Vec<bool> = (0..n).map(|_| rng.random_bool(0.9)).collect();
            grid.rebuild(&pos, &alive, 1.5);
            for i in 0..n {
                if !alive[i] {
                    continue;
                }
                let a = from_drones(i, &pos, &alive, 1.5, 8.0);
                let b = grid.from_drones(i, &pos, 1.5, 8.0);
                assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "n {n} drone {i}");
                interacting += (a != Vector3::zeros()) as usize;
            }
        }
        assert!(
            interacting > 500,
            "too few interacting drones: {interacting}"
        );
    }

    #[test]
    fn linear_inside_zero_outside() {
        let p = Vector3::new(1.0, 0.0, 0.0);
        let q = Vector3::zeros();
        assert_eq!(push(p, q, 3.0, 15.0), Vector3::new(30.0, 0.0, 0.0));
        assert_eq!(push(p, q, 1.0, 15.0), Vector3::zeros());
        assert!(push(q, q, 1.0, 2.0).iter().all(|x| x.is_finite()));
        let pos = [
            Vector3::zeros(),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(-1.0, 0.0, 0.0),
        ];
        // Symmetric neighbours cancel; a dead one does not push.
        assert_eq!(
            from_drones(0, &pos, &[true, true, true], 1.5, 8.0),
            Vector3::zeros()
        );
        assert_eq!(
            from_drones(0, &pos, &[true, true, false], 1.5, 8.0),
            Vector3::new(-4.0, 0.0, 0.0)
        );
    }
}
