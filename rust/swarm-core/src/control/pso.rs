//! Global-best particle swarm optimiser (SPEC §4.1) used by the hybrid PSO-MPC expert to choose
//! the subgroup shifts Δc (paper eq. 7).
//!
//! # Algorithm
//! Standard synchronous global-best PSO over a box `[lower, upper] ⊂ R^D`:
//!
//! ```text
//! v_i ← w·v_i + c1·r1 ⊙ (pbest_i − x_i) + c2·r2 ⊙ (gbest − x_i)     r1, r2 ~ U[0,1)^D
//! v_i ← clamp(v_i, −v_clamp, +v_clamp)                              (per coordinate)
//! x_i ← clip(x_i + v_i, lower, upper)                               (per coordinate)
//! ```
//!
//! with defaults 30 particles, 40 iterations, `w = 0.7`, `c1 = c2 = 1.5`, `v_clamp = 2` (units of
//! the decision variable per iteration, i.e. metres for Δc). All particles move with the global
//! best of the previous iteration; personal bests are updated after each particle's move, and
//! the global best after the whole swarm has moved (in particle order).
//!
//! # Seeding and exactness
//! * The caller can give initial positions for particles `0..seeds.len()` (the expert puts the
//!   held plan in particle 0 and Δc = 0 in particle 1). Seeds outside the box are clipped into it.
//!   Remaining particles start uniformly in the box.
//! * Every particle's initial position is evaluated before any particle moves.
//! * A personal or global best is only replaced on **strict** improvement, ties keep the
//!   earlier one (lower particle index, earlier iteration). So if a seed is a minimiser, it is
//!   returned bit-exactly (in a conflict-free situation the zero shift comes back as exactly 0,
//!   not PSO noise).
//! * Initial velocities are uniform in `[−v_clamp, v_clamp)` per coordinate, for seeded particles
//!   too (a seeded particle still explores; its start is remembered as its personal best).
//!
//! # Robustness
//! A fitness value that is NaN is treated as `+∞`: it can never become a personal or global
//! best. If no finite value is ever seen, the result is particle 0's start with value `+∞`.
//! [`Pso::minimize`] validates its inputs and returns errors instead of panicking.
//!
//! # Determinism
//! Given the same `ChaCha8Rng` state, inputs and (deterministic) fitness, the result and the
//! sequence of evaluated points are bit-identical. Random numbers are drawn in a fixed order:
//! initial positions of unseeded particles (particle-major), initial velocities (particle-major),
//! then per iteration, per particle, per coordinate `r1` then `r2`.
//!
//! # Allocation
//! All buffers are allocated in [`Pso::new`]; [`Pso::minimize`] allocates nothing.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Largest accepted `particles × dim` (buffer size guard, ≈ 4 × 8 bytes each).
pub const MAX_PARTICLES_TIMES_DIM: usize = 50_000_000;

/// Errors of the PSO module.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PsoError {
    /// A [`PsoParams`] field (or the dimension) is out of range; `field` names it.
    #[error("invalid PSO parameter `{field}`: {reason}")]
    InvalidParam {
        /// Name of the offending field (`"particles"`, `"inertia"`, …, or `"dim"`).
        field: &'static str,
        /// Explanation including the rejected value.
        reason: String,
    },
    /// A slice passed to [`Pso::minimize`] has the wrong length.
    #[error("`{what}` has length {got}, expected {expected}")]
    DimensionMismatch {
        /// Which argument (`"lower"`, `"upper"`, `"seed"`).
        what: &'static str,
        /// Expected length (the optimiser's dimension).
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// Bound `index` is not finite or `lower > upper`.
    #[error("invalid bounds at coordinate {index}: lower = {lower}, upper = {upper}")]
    InvalidBounds {
        /// Coordinate index.
        index: usize,
        /// Lower bound given.
        lower: f64,
        /// Upper bound given.
        upper: f64,
    },
    /// More seeds than particles.
    #[error("{seeds} seed positions given but the swarm has only {particles} particles")]
    TooManySeeds {
        /// Number of seeds given.
        seeds: usize,
        /// Number of particles.
        particles: usize,
    },
    /// A seed contains NaN (infinite values are clipped to the bounds).
    #[error("seed {seed} contains NaN at coordinate {index}")]
    InvalidSeed {
        /// Seed (= particle) index.
        seed: usize,
        /// Coordinate index.
        index: usize,
    },
}

/// PSO settings (SPEC §4.1).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PsoParams {
    /// Swarm size (≥ 1). Default 30.
    pub particles: usize,
    /// Number of move-and-evaluate iterations after the initial evaluation (0 allowed: only the
    /// initial positions are evaluated). Default 40.
    pub iterations: usize,
    /// Inertia weight `w`, in `[0, 1]`. Default 0.7.
    pub inertia: f64,
    /// Cognitive coefficient `c1` (pull towards the personal best), finite, ≥ 0. Default 1.5.
    pub c1: f64,
    /// Social coefficient `c2` (pull towards the global best), finite, ≥ 0. Default 1.5.
    pub c2: f64,
    /// Per-coordinate velocity limit (decision-variable units per iteration, metres for Δc),
    /// finite, > 0. Default 2.0.
    pub v_clamp: f64,
}

impl Default for PsoParams {
    fn default() -> Self {
        Self {
            particles: 30,
            iterations: 40,
            inertia: 0.7,
            c1: 1.5,
            c2: 1.5,
            v_clamp: 2.0,
        }
    }
}

/// Upper bound of [`PsoParams::particles`].
pub const MAX_PARTICLES: usize = 4096;
/// Upper bound of [`PsoParams::iterations`].
pub const MAX_ITERATIONS: usize = 10_000;

impl PsoParams {
    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<(), PsoError> {
        let bad =
            |field: &'static str, reason: String| Err(PsoError::InvalidParam { field, reason });
        // Upper bounds keep a typo from allocating without limit (an abort) or running a
        // control step for minutes: 4,096 particles × 10,000 iterations is far beyond use.
        if self.particles == 0 || self.particles > MAX_PARTICLES {
            return bad(
                "particles",
                format!("must be in 1..={MAX_PARTICLES}, got {}", self.particles),
            );
        }
        if self.iterations > MAX_ITERATIONS {
            return bad(
                "iterations",
                format!("must be ≤ {MAX_ITERATIONS}, got {}", self.iterations),
            );
        }
        if !(self.inertia.is_finite() && (0.0..=1.0).contains(&self.inertia)) {
            return bad(
                "inertia",
                format!("must be in [0, 1], got {}", self.inertia),
            );
        }
        if !(self.c1.is_finite() && self.c1 >= 0.0) {
            return bad("c1", format!("must be finite and ≥ 0, got {}", self.c1));
        }
        if !(self.c2.is_finite() && self.c2 >= 0.0) {
            return bad("c2", format!("must be finite and ≥ 0, got {}", self.c2));
        }
        if !(self.v_clamp.is_finite() && self.v_clamp > 0.0) {
            return bad(
                "v_clamp",
                format!("must be finite and > 0, got {}", self.v_clamp),
            );
        }
        Ok(())
    }
}

/// Result of [`Pso::minimize`]; the position borrows the optimiser's buffer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PsoResult<'a> {
    /// Best position found (length `dim`), inside the bounds.
    pub best_position: &'a [f64],
    /// Fitness at `best_position` (`+∞` if every evaluation was NaN or `+∞`).
    pub best_value: f64,
    /// Number of fitness evaluations: `particles × (iterations + 1)`.
    pub evaluations: usize,
}

/// Global-best PSO with preallocated buffers for a fixed dimension and swarm size.
#[derive(Clone, Debug)]
pub struct Pso {
    params: PsoParams,
    dim: usize,
    /// Positions, particle-major (`particles × dim`).
    pos: Vec<f64>,
    /// Velocities, particle-major.
    vel: Vec<f64>,
    /// Personal best positions, particle-major.
    pbest_pos: Vec<f64>,
    /// Personal best values.
    pbest_val: Vec<f64>,
    /// Global best position.
    gbest_pos: Vec<f64>,
    /// One iteration's random words, `particles × dim × 2` (r1, r2 per coordinate, in draw
    /// order), drawn with one `fill` instead of one call per number.
    rand_words: Vec<u64>,
    /// The bounds and the global best repeated per particle (particle-major), so that the
    /// move is one element-wise loop over `particles × dim`.
    lower_tiled: Vec<f64>,
    upper_tiled: Vec<f64>,
    gbest_tiled: Vec<f64>,
}

/// `rand`'s `StandardUniform` f64 from one 64-bit word: the top 53 bits × 2⁻⁵³, in [0, 1)
/// (the definition [`unit_f64_bits`] is tested against).
#[cfg(test)]
fn unit_f64(w: u64) -> f64 {
    const SCALE: f64 = 1.0 / (1u64 << 53) as f64;
    SCALE * (w >> 11) as f64
}

/// [`unit_f64`] without an integer-to-float conversion instruction (SSE2 has no packed one for
/// 64-bit integers), so that the move loop vectorises; the same value bit for bit. With
/// m = w >> 11 < 2⁵³: its low 52 bits become a double exactly as the mantissa of 2⁵² + low
/// (minus 2⁵²), its bit 52 contributes 0 or 2⁵²; the sum is m exactly (an integer < 2⁵³),
/// and the scaling by 2⁻⁵³ is exact.
#[inline(always)]
fn unit_f64_bits(w: u64) -> f64 {
    const SCALE: f64 = 1.0 / (1u64 << 53) as f64;
    const TWO52_BITS: u64 = 0x4330_0000_0000_0000;
    const TWO52: f64 = (1u64 << 52) as f64;
    let m = w >> 11;
    let low = f64::from_bits(TWO52_BITS | (m & ((1u64 << 52) - 1))) - TWO52;
    let high = f64::from_bits(0u64.wrapping_sub(m >> 52) & TWO52_BITS);
    SCALE * (low + high)
}

/// One PSO move of every particle (see the module docs for the update), element-wise over the
/// particle-major arrays: `words` holds r1, r2 per coordinate in draw order; `gbest`,
/// `lower`, `upper` are repeated per particle. Same operations in the same order per
/// coordinate as the per-particle loop, so bit-identical.
#[allow(clippy::too_many_arguments, reason = "the SoA arrays of one loop")]
#[inline(never)]
fn move_all(
    pos: &mut [f64],
    vel: &mut [f64],
    pbest: &[f64],
    gbest: &[f64],
    lower: &[f64],
    upper: &[f64],
    words: &[u64],
    [w, c1, c2, vmax]: [f64; 4],
) {
    let n = pos.len();
    let (vel, pbest, gbest) = (&mut vel[..n], &pbest[..n], &gbest[..n]);
    let (lower, upper, words) = (&lower[..n], &upper[..n], &words[..2 * n]);
    for e in 0..n {
        let r1 = unit_f64_bits(words[2 * e]);
        let r2 = unit_f64_bits(words[2 * e + 1]);
        let x = pos[e];
        let vk = w * vel[e] + c1 * r1 * (pbest[e] - x) + c2 * r2 * (gbest[e] - x);
        // f64::clamp's comparisons, without its bounds assertion (which blocks vectorising).
        let mut vk = if vk < -vmax { -vmax } else { vk };
        vk = if vk > vmax { vmax } else { vk };
        vel[e] = vk;
        let mut y = x + vk;
        y = if y < lower[e] { lower[e] } else { y };
        y = if y > upper[e] { upper[e] } else { y };
        pos[e] = y;
    }
}

/// NaN never compares as an improvement: map it to +∞.
#[inline]
fn sanitize(v: f64) -> f64 {
    if v.is_nan() {
        f64::INFINITY
    } else {
        v
    }
}

impl Pso {
    /// Allocates an optimiser for `dim`-dimensional problems (`dim ≥ 1`) with `params`.
    pub fn new(dim: usize, params: &PsoParams) -> Result<Self, PsoError> {
        params.validate()?;
        if dim == 0 {
            return Err(PsoError::InvalidParam {
                field: "dim",
                reason: "must be ≥ 1, got 0".into(),
            });
        }
        let n = params
            .particles
            .checked_mul(dim)
            .filter(|&n| n <= MAX_PARTICLES_TIMES_DIM)
            .ok_or_else(|| PsoError::InvalidParam {
                field: "particles",
                reason: format!(
                    "particles × dim = {} × {dim} exceeds {MAX_PARTICLES_TIMES_DIM}",
                    params.particles
                ),
            })?;
        Ok(Self {
            params: params.clone(),
            dim,
            pos: vec![0.0; n],
            vel: vec![0.0; n],
            pbest_pos: vec![0.0; n],
            pbest_val: vec![f64::INFINITY; params.particles],
            gbest_pos: vec![0.0; dim],
            rand_words: vec![0; 2 * n],
            lower_tiled: vec![0.0; n],
            upper_tiled: vec![0.0; n],
            gbest_tiled: vec![0.0; n],
        })
    }

    /// Copies the global best into every particle's row of `gbest_tiled`.
    fn gbest_tiled_refresh(&mut self, np: usize, d: usize) {
        for i in 0..np {
            self.gbest_tiled[i * d..(i + 1) * d].copy_from_slice(&self.gbest_pos);
        }
    }

    /// Problem dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Settings in use.
    pub fn params(&self) -> &PsoParams {
        &self.params
    }

    /// Minimises `f` over the box `[lower, upper]` (inclusive, per coordinate, finite,
    /// `lower ≤ upper`).
    ///
    /// `seeds` are initial positions for particles `0..seeds.len()` (each of length `dim`, no
    /// NaN; clipped into the box). `f` is called exactly `particles × (iterations + 1)` times,
    /// always with a point inside the box. Allocates nothing.
    pub fn minimize<F: FnMut(&[f64]) -> f64>(
        &mut self,
        mut f: F,
        lower: &[f64],
        upper: &[f64],
        seeds: &[&[f64]],
        rng: &mut ChaCha8Rng,
    ) -> Result<PsoResult<'_>, PsoError> {
        self.minimize_bounded(|x, _| f(x), lower, upper, seeds, rng)
    }

    /// [`Pso::minimize`] with a fitness that may stop early: `f(x, bound)` receives the
    /// particle's personal best value (`+∞` for the initial evaluations) and must return the
    /// exact value when it is `< bound`, and may return any value `≥ bound` otherwise (e.g. a
    /// partial sum of non-negative terms that already reached it). The personal best is only
    /// replaced on `value < bound`, so the run — positions, random draws, result — is
    /// bit-identical to [`Pso::minimize`] with the exact fitness.
    pub fn minimize_bounded<F: FnMut(&[f64], f64) -> f64>(
        &mut self,
        f: F,
        lower: &[f64],
        upper: &[f64],
        seeds: &[&[f64]],
        rng: &mut ChaCha8Rng,
    ) -> Result<PsoResult<'_>, PsoError> {
        self.run::<false, F>(f, lower, upper, seeds, rng)
    }

    /// [`Pso::minimize_bounded`] drawing every random number with its own `rng.random()` call
    /// (the code before the batched draws, kept to test against: same stream, same run).
    #[doc(hidden)]
    pub fn minimize_bounded_reference<F: FnMut(&[f64], f64) -> f64>(
        &mut self,
        f: F,
        lower: &[f64],
        upper: &[f64],
        seeds: &[&[f64]],
        rng: &mut ChaCha8Rng,
    ) -> Result<PsoResult<'_>, PsoError> {
        self.run::<true, F>(f, lower, upper, seeds, rng)
    }

    /// The run; `PER_CALL_DRAWS` selects the reference's one `rng.random()` per number.
    fn run<const PER_CALL_DRAWS: bool, F: FnMut(&[f64], f64) -> f64>(
        &mut self,
        mut f: F,
        lower: &[f64],
        upper: &[f64],
        seeds: &[&[f64]],
        rng: &mut ChaCha8Rng,
    ) -> Result<PsoResult<'_>, PsoError> {
        let d = self.dim;
        let np = self.params.particles;
        self.check_inputs(lower, upper, seeds)?;
        let (w, c1, c2, vmax) = (
            self.params.inertia,
            self.params.c1,
            self.params.c2,
            self.params.v_clamp,
        );

        // Initial positions: seeds (clipped), then uniform in the box.
        for (i, seed) in seeds.iter().enumerate() {
            for k in 0..d {
                self.pos[i * d + k] = seed[k].clamp(lower[k], upper[k]);
            }
        }
        for i in seeds.len()..np {
            for k in 0..d {
                let u: f64 = rng.random();
                let x = lower[k] + (upper[k] - lower[k]) * u;
                self.pos[i * d + k] = x.clamp(lower[k], upper[k]);
            }
        }
        for v in self.vel.iter_mut() {
            let u: f64 = rng.random();
            *v = vmax * (2.0 * u - 1.0);
        }

        // Evaluate every initial position before anything moves.
        let mut gbest_val = f64::INFINITY;
        let mut gbest_idx = 0usize;
        for i in 0..np {
            let x = &self.pos[i * d..(i + 1) * d];
            let val = sanitize(f(x, f64::INFINITY));
            self.pbest_val[i] = val;
            self.pbest_pos[i * d..(i + 1) * d].copy_from_slice(x);
            if val < gbest_val {
                gbest_val = val;
                gbest_idx = i;
            }
        }
        self.gbest_pos
            .copy_from_slice(&self.pbest_pos[gbest_idx * d..(gbest_idx + 1) * d]);

        if !PER_CALL_DRAWS {
            // The bounds repeated per particle, for the flat move loop below.
            for i in 0..np {
                self.lower_tiled[i * d..(i + 1) * d].copy_from_slice(lower);
                self.upper_tiled[i * d..(i + 1) * d].copy_from_slice(upper);
            }
        }
        for _ in 0..self.params.iterations {
            if PER_CALL_DRAWS {
                // The reference: move and evaluate one particle at a time, one `rng.random()`
                // per number.
                for i in 0..np {
                    let row = i * d..(i + 1) * d;
                    let x = &mut self.pos[row.clone()];
                    let v = &mut self.vel[row.clone()];
                    let pb = &self.pbest_pos[row.clone()];
                    for k in 0..d {
                        let (r1, r2): (f64, f64) = (rng.random(), rng.random());
                        let vk = w * v[k]
                            + c1 * r1 * (pb[k] - x[k])
                            + c2 * r2 * (self.gbest_pos[k] - x[k]);
                        v[k] = vk.clamp(-vmax, vmax);
                        x[k] = (x[k] + v[k]).clamp(lower[k], upper[k]);
                    }
                    let val = sanitize(f(x, self.pbest_val[i]));
                    if val < self.pbest_val[i] {
                        self.pbest_val[i] = val;
                        self.pbest_pos[row].copy_from_slice(x);
                    }
                }
            } else {
                // The words `rng.random::<f64>()` would consume, in the same order: a block
                // RNG's `fill` yields exactly the stream of successive `next_u64` calls.
                rng.fill(&mut self.rand_words[..]);
                // Move every particle first, then evaluate them in order: a particle's move
                // reads only its own state, its personal best and the global best, which no
                // evaluation of this iteration changes, so positions, values and the order
                // of the fitness calls are those of moving and evaluating one at a time. The
                // move is one flat element-wise loop the compiler vectorises.
                self.gbest_tiled_refresh(np, d);
                move_all(
                    &mut self.pos,
                    &mut self.vel,
                    &self.pbest_pos,
                    &self.gbest_tiled,
                    &self.lower_tiled,
                    &self.upper_tiled,
                    &self.rand_words,
                    [w, c1, c2, vmax],
                );
                for i in 0..np {
                    let row = i * d..(i + 1) * d;
                    let x = &self.pos[row.clone()];
                    let val = sanitize(f(x, self.pbest_val[i]));
                    if val < self.pbest_val[i] {
                        self.pbest_val[i] = val;
                        self.pbest_pos[row].copy_from_slice(x);
                    }
                }
            }
            // Synchronous global-best update: strict improvement, lowest index wins ties.
            let mut improved = None;
            for i in 0..np {
                if self.pbest_val[i] < gbest_val {
                    gbest_val = self.pbest_val[i];
                    improved = Some(i);
                }
            }
            if let Some(i) = improved {
                self.gbest_pos
                    .copy_from_slice(&self.pbest_pos[i * d..(i + 1) * d]);
            }
        }

        Ok(PsoResult {
            best_position: &self.gbest_pos,
            best_value: gbest_val,
            evaluations: np * (self.params.iterations + 1),
        })
    }

    fn check_inputs(&self, lower: &[f64], upper: &[f64], seeds: &[&[f64]]) -> Result<(), PsoError> {
        let d = self.dim;
        if lower.len() != d {
            return Err(PsoError::DimensionMismatch {
                what: "lower",
                expected: d,
                got: lower.len(),
            });
        }
        if upper.len() != d {
            return Err(PsoError::DimensionMismatch {
                what: "upper",
                expected: d,
                got: upper.len(),
            });
        }
        for (index, (&lo, &hi)) in lower.iter().zip(upper).enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(PsoError::InvalidBounds {
                    index,
                    lower: lo,
                    upper: hi,
                });
            }
        }
        if seeds.len() > self.params.particles {
            return Err(PsoError::TooManySeeds {
                seeds: seeds.len(),
                particles: self.params.particles,
            });
        }
        for (seed, s) in seeds.iter().enumerate() {
            if s.len() != d {
                return Err(PsoError::DimensionMismatch {
                    what: "seed",
                    expected: d,
                    got: s.len(),
                });
            }
            if let Some(index) = s.iter().position(|v| v.is_nan()) {
                return Err(PsoError::InvalidSeed { seed, index });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn rng(seed: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(seed)
    }

    fn dist(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    fn sphere(c: &[f64]) -> impl Fn(&[f64]) -> f64 + '_ {
        move |x: &[f64]| x.iter().zip(c).map(|(a, b)| (a - b).powi(2)).sum()
    }

    fn rastrigin(x: &[f64]) -> f64 {
        10.0 * x.len() as f64
            + x.iter()
                .map(|v| v * v - 10.0 * (2.0 * std::f64::consts::PI * v).cos())
                .sum::<f64>()
    }

    #[test]
    fn sphere_dim6() {
        let c = [0.0; 6];
        let (lo, hi) = ([-8.0; 6], [8.0; 6]);
        // The expert's budget (30 × 40) gets within a few cm in 6-D ...
        let mut pso = Pso::new(6, &PsoParams::default()).unwrap();
        let r = pso
            .minimize(sphere(&c), &lo, &hi, &[], &mut rng(1))
            .unwrap();
        assert!(dist(r.best_position, &c) < 0.1, "{:?}", r.best_position);
        assert_eq!(r.evaluations, 30 * 41);
        // ... and converges to < 1e-3 with a longer run.
        let params = PsoParams {
            iterations: 120,
            ..PsoParams::default()
        };
        let mut pso = Pso::new(6, &params).unwrap();
        let r = pso
            .minimize(sphere(&c), &lo, &hi, &[], &mut rng(1))
            .unwrap();
        assert!(dist(r.best_position, &c) < 1e-3, "{:?}", r.best_position);
    }

    #[test]
    fn shifted_sphere() {
        let params = PsoParams {
            iterations: 100,
            ..PsoParams::default()
        };
        let mut pso = Pso::new(4, &params).unwrap();
        let c = [3.3, -2.1, 0.7, -7.5];
        let (lo, hi) = ([-8.0; 4], [8.0; 4]);
        let r = pso
            .minimize(sphere(&c), &lo, &hi, &[], &mut rng(2))
            .unwrap();
        assert!(dist(r.best_position, &c) < 1e-3, "{:?}", r.best_position);
        assert!(r.best_value < 1e-6);
    }

    #[test]
    fn rosenbrock_2d() {
        let params = PsoParams {
            particles: 40,
            iterations: 400,
            ..PsoParams::default()
        };
        let mut pso = Pso::new(2, &params).unwrap();
        let rosen = |x: &[f64]| (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2);
        let r = pso
            .minimize(rosen, &[-5.0, -5.0], &[5.0, 5.0], &[], &mut rng(3))
            .unwrap();
        assert!(
            dist(r.best_position, &[1.0, 1.0]) < 1e-2,
            "{:?}",
            r.best_position
        );
    }

    #[test]
    fn rastrigin_2d_global_minimum() {
        let params = PsoParams {
            particles: 60,
            iterations: 200,
            ..PsoParams::default()
        };
        let mut pso = Pso::new(2, &params).unwrap();
        for seed in 0..5 {
            let r = pso
                .minimize(
                    rastrigin,
                    &[-5.12, -5.12],
                    &[5.12, 5.12],
                    &[],
                    &mut rng(100 + seed),
                )
                .unwrap();
            assert!(
                dist(r.best_position, &[0.0, 0.0]) < 1e-3,
                "seed {seed}: {:?}",
                r.best_position
            );
            assert!(r.best_value < 1e-4, "seed {seed}: {}", r.best_value);
        }
    }

    #[test]
    fn seeded_minimum_returned_bit_exactly() {
        let mut pso = Pso::new(3, &PsoParams::default()).unwrap();
        let c = [0.123_456_789_1, -1.987_654_321, 2.0 / 3.0];
        let held = [1.0, 1.0, 1.0];
        let r = pso
            .minimize(sphere(&c), &[-8.0; 3], &[8.0; 3], &[&held, &c], &mut rng(4))
            .unwrap();
        assert_eq!(r.best_position, &c);
        assert_eq!(r.best_value, 0.0);
    }

    #[test]
    fn conflict_free_returns_exact_zero_shift() {
        // Fitness of eq. 7 without any penalty: Σ‖Δc‖² (+ a zero penalty). Held plan ≠ 0.
        let mut pso = Pso::new(6, &PsoParams::default()).unwrap();
        let held = [1.5, -0.5, 0.0, 0.0, 2.0, 0.25];
        let zero = [0.0; 6];
        let f = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>() + 0.0;
        let r = pso
            .minimize(f, &[-8.0; 6], &[8.0; 6], &[&held, &zero], &mut rng(5))
            .unwrap();
        assert!(r
            .best_position
            .iter()
            .all(|&v| v == 0.0 && v.is_sign_positive()));
        assert_eq!(r.best_value, 0.0);
        // On a plateau of equal minima (many particles reach exactly 0 during the run), the
        // earliest best (the held plan, particle 0) keeps winning the tie.
        let plateau = |x: &[f64]| (x.iter().fold(0.0_f64, |m, v| m.max(v.abs())) - 2.5).max(0.0);
        let r = pso
            .minimize(plateau, &[-8.0; 6], &[8.0; 6], &[&held, &zero], &mut rng(5))
            .unwrap();
        assert_eq!(r.best_value, 0.0);
        assert_eq!(r.best_position, &held);
    }

    #[test]
    fn seeds_are_improved_upon_when_not_optimal() {
        let mut pso = Pso::new(2, &PsoParams::default()).unwrap();
        let c = [2.0, -3.0];
        let seed = [0.0, 0.0];
        let f0 = sphere(&c)(&seed);
        let r = pso
            .minimize(sphere(&c), &[-8.0; 2], &[8.0; 2], &[&seed], &mut rng(6))
            .unwrap();
        assert!(r.best_value < f0 * 1e-4);
    }

    #[test]
    fn unit_f64_is_rands_standard_uniform() {
        let (mut a, mut b) = (rng(77), rng(77));
        for _ in 0..10_000 {
            let x: f64 = a.random();
            let w: u64 = b.random();
            assert_eq!(x.to_bits(), unit_f64(w).to_bits());
            assert_eq!(x.to_bits(), unit_f64_bits(w).to_bits());
        }
        // The edges of the bit trick: bit 52 of w >> 11 set or not, all low bits set or not.
        for w in [
            0,
            1 << 11,
            u64::MAX,
            1 << 63,
            (1 << 63) - 1,
            (1 << 63) | (1 << 11),
            ((1u64 << 52) - 1) << 11,
            0x5555_5555_5555_5555,
            0xAAAA_AAAA_AAAA_AAAA,
        ] {
            assert_eq!(unit_f64_bits(w).to_bits(), unit_f64(w).to_bits(), "{w:#x}");
        }
        assert!(unit_f64_bits(u64::MAX) < 1.0);
    }

    #[test]
    fn batched_draws_give_the_per_call_run_bit_for_bit() {
        // Every evaluated point, the final state and the RNG position afterwards, for several
        // dimensions (odd ones put r1/r2 pairs across ChaCha block boundaries) and seeds.
        for (dim, particles) in [(1, 1), (3, 7), (6, 30), (9, 30), (13, 5)] {
            let p = PsoParams {
                particles,
                iterations: 25,
                ..PsoParams::default()
            };
            let (lo, hi) = (vec![-5.0; dim], vec![5.0; dim]);
            let seed0 = vec![1.0; dim];
            for seed in 0..6 {
                let mut seen = [Vec::new(), Vec::new()];
                let mut rngs = [rng(seed), rng(seed)];
                let mut psos = [Pso::new(dim, &p).unwrap(), Pso::new(dim, &p).unwrap()];
                for (m, (pso, r)) in psos.iter_mut().zip(rngs.iter_mut()).enumerate() {
                    let s = &mut seen[m];
                    let f = |x: &[f64], _: f64| {
                        s.extend(x.iter().map(|v| v.to_bits()));
                        rastrigin(x)
                    };
                    let seeds: [&[f64]; 1] = [&seed0];
                    if m == 0 {
                        pso.minimize_bounded(f, &lo, &hi, &seeds, r).unwrap();
                    } else {
                        pso.minimize_bounded_reference(f, &lo, &hi, &seeds, r)
                            .unwrap();
                    }
                }
                assert_eq!(seen[0], seen[1], "dim {dim} seed {seed}");
                assert_eq!(psos[0].gbest_pos, psos[1].gbest_pos);
                assert_eq!(psos[0].vel, psos[1].vel);
                let (a, b): (u64, u64) = (rngs[0].random(), rngs[1].random());
                assert_eq!(a, b, "RNG streams diverged afterwards");
            }
        }
    }

    fn trajectory(seed: u64) -> (Vec<f64>, Vec<f64>, f64) {
        let mut pso = Pso::new(3, &PsoParams::default()).unwrap();
        let mut seen = Vec::new();
        let f = |x: &[f64]| {
            seen.extend_from_slice(x);
            rastrigin(x)
        };
        let r = pso
            .minimize(
                f,
                &[-5.0; 3],
                &[5.0; 3],
                &[&[1.0, 2.0, 3.0]],
                &mut rng(seed),
            )
            .unwrap();
        let (best, val) = (r.best_position.to_vec(), r.best_value);
        (seen, best, val)
    }

    #[test]
    fn same_seed_is_bit_identical_different_seed_differs() {
        let (a_seen, a_best, a_val) = trajectory(42);
        let (b_seen, b_best, b_val) = trajectory(42);
        assert_eq!(a_seen.len(), 3 * 30 * 41);
        assert!(a_seen
            .iter()
            .zip(&b_seen)
            .all(|(x, y)| x.to_bits() == y.to_bits()));
        assert_eq!(a_best, b_best);
        assert_eq!(a_val.to_bits(), b_val.to_bits());
        let (c_seen, _, _) = trajectory(43);
        // The seeded particle's first point is shared; everything random must differ.
        assert_eq!(&a_seen[..3], &c_seen[..3]);
        let differing = a_seen.iter().zip(&c_seen).filter(|(x, y)| x != y).count();
        assert!(
            differing > a_seen.len() * 9 / 10,
            "only {differing} coordinates differ"
        );
    }

    #[test]
    fn reuse_does_not_leak_state() {
        let mut pso = Pso::new(2, &PsoParams::default()).unwrap();
        let c = [1.0, 1.0];
        let first = pso
            .minimize(sphere(&c), &[-2.0; 2], &[2.0; 2], &[], &mut rng(8))
            .unwrap();
        let (p1, v1) = (first.best_position.to_vec(), first.best_value);
        let _ = pso
            .minimize(
                rastrigin,
                &[-5.0; 2],
                &[5.0; 2],
                &[&[0.5, 0.5]],
                &mut rng(9),
            )
            .unwrap();
        let again = pso
            .minimize(sphere(&c), &[-2.0; 2], &[2.0; 2], &[], &mut rng(8))
            .unwrap();
        assert_eq!(again.best_position, &p1[..]);
        assert_eq!(again.best_value, v1);
    }

    #[test]
    fn minimum_outside_box_lands_on_boundary() {
        let mut pso = Pso::new(3, &PsoParams::default()).unwrap();
        let lo = [-5.0, -1.0, 0.0];
        let hi = [5.0, 1.0, 6.0];
        let mut inside = true;
        let f = |x: &[f64]| {
            inside &= x
                .iter()
                .zip(&lo)
                .zip(&hi)
                .all(|((v, l), h)| l <= v && v <= h);
            (x[0] - 20.0).powi(2) + (x[1] + 7.0).powi(2) + (x[2] - 3.0).powi(2)
        };
        // A seed far outside the box is clipped into it as well.
        let r = pso
            .minimize(
                f,
                &lo,
                &hi,
                &[&[100.0, -100.0, f64::INFINITY]],
                &mut rng(10),
            )
            .unwrap();
        let b = r.best_position.to_vec();
        assert!(inside, "f was called outside the bounds");
        assert_eq!(b[0], 5.0);
        assert_eq!(b[1], -1.0);
        assert!((b[2] - 3.0).abs() < 1e-3, "{b:?}");
    }

    #[test]
    fn velocity_clamp_limits_each_move() {
        let params = PsoParams::default();
        let (np, d) = (params.particles, 3);
        let mut pso = Pso::new(d, &params).unwrap();
        let mut seen: Vec<f64> = Vec::new();
        let f = |x: &[f64]| {
            seen.extend_from_slice(x);
            rastrigin(x) + (x[0] - 90.0).powi(2)
        };
        pso.minimize(f, &[-100.0; 3], &[100.0; 3], &[], &mut rng(16))
            .unwrap();
        // Evaluation order: the initial swarm, then particle 0..np per iteration.
        let mut max_step: f64 = 0.0;
        for t in 0..params.iterations {
            for i in 0..np {
                for k in 0..d {
                    let before = seen[(t * np + i) * d + k];
                    let after = seen[((t + 1) * np + i) * d + k];
                    max_step = max_step.max((after - before).abs());
                }
            }
        }
        assert!(
            max_step <= params.v_clamp * (1.0 + 1e-12),
            "step {max_step}"
        );
        assert!(
            max_step > 0.99 * params.v_clamp,
            "the clamp was never active: {max_step}"
        );
    }

    #[test]
    fn clipped_seed_is_first_evaluation() {
        let mut pso = Pso::new(
            2,
            &PsoParams {
                particles: 2,
                iterations: 0,
                ..PsoParams::default()
            },
        )
        .unwrap();
        let mut first = None;
        let f = |x: &[f64]| {
            first.get_or_insert([x[0], x[1]]);
            0.0
        };
        let r = pso
            .minimize(f, &[-1.0; 2], &[1.0; 2], &[&[100.0, -0.25]], &mut rng(0))
            .unwrap();
        assert_eq!(r.evaluations, 2);
        assert_eq!(first, Some([1.0, -0.25]));
    }

    #[test]
    fn nan_regions_never_become_best() {
        let mut pso = Pso::new(
            2,
            &PsoParams {
                iterations: 80,
                ..PsoParams::default()
            },
        )
        .unwrap();
        // NaN on the half plane x0 > −0.5, right next to the minimum at (−1, 2).
        let c = [-1.0, 2.0];
        let f = |x: &[f64]| if x[0] > -0.5 { f64::NAN } else { sphere(&c)(x) };
        let r = pso
            .minimize(f, &[-4.0; 2], &[4.0; 2], &[&[3.0, 3.0]], &mut rng(11))
            .unwrap();
        assert!(r.best_value.is_finite());
        assert!(r.best_position[0] <= -0.5);
        assert!(dist(r.best_position, &c) < 1e-3, "{:?}", r.best_position);
        // Particle 0 started in the NaN region; no personal best may be NaN (a NaN best would
        // never be improved upon again, since every comparison with NaN is false).
        assert!(pso.pbest_val.iter().all(|v| !v.is_nan()));
        assert!(
            pso.pbest_val[0].is_finite(),
            "particle 0 never left the NaN region?"
        );

        // Everything NaN: no panic, +∞, a position inside the bounds (particle 0's start).
        let r = pso
            .minimize(
                |_| f64::NAN,
                &[-4.0; 2],
                &[4.0; 2],
                &[&[1.0, -1.0]],
                &mut rng(12),
            )
            .unwrap();
        assert_eq!(r.best_value, f64::INFINITY);
        assert_eq!(r.best_position, &[1.0, -1.0]);
    }

    #[test]
    fn degenerate_box_is_fine() {
        let mut pso = Pso::new(2, &PsoParams::default()).unwrap();
        let r = pso
            .minimize(rastrigin, &[0.5, -1.0], &[0.5, 1.0], &[], &mut rng(13))
            .unwrap();
        assert_eq!(r.best_position[0], 0.5);
        assert!(r.best_position[1].abs() < 1e-3);
    }

    #[test]
    fn invalid_params_name_the_field() {
        let d = PsoParams::default();
        let cases = [
            (
                "particles",
                PsoParams {
                    particles: 0,
                    ..d.clone()
                },
            ),
            (
                "particles",
                PsoParams {
                    particles: MAX_PARTICLES + 1,
                    ..d.clone()
                },
            ),
            (
                "iterations",
                PsoParams {
                    iterations: MAX_ITERATIONS + 1,
                    ..d.clone()
                },
            ),
            (
                "inertia",
                PsoParams {
                    inertia: -0.1,
                    ..d.clone()
                },
            ),
            (
                "inertia",
                PsoParams {
                    inertia: f64::NAN,
                    ..d.clone()
                },
            ),
            (
                "inertia",
                PsoParams {
                    inertia: 1.5,
                    ..d.clone()
                },
            ),
            (
                "c1",
                PsoParams {
                    c1: -1.0,
                    ..d.clone()
                },
            ),
            (
                "c2",
                PsoParams {
                    c2: f64::INFINITY,
                    ..d.clone()
                },
            ),
            (
                "v_clamp",
                PsoParams {
                    v_clamp: 0.0,
                    ..d.clone()
                },
            ),
            (
                "v_clamp",
                PsoParams {
                    v_clamp: f64::NAN,
                    ..d.clone()
                },
            ),
        ];
        for (field, p) in cases {
            match Pso::new(2, &p) {
                Err(PsoError::InvalidParam { field: f, reason }) => {
                    assert_eq!(f, field, "{reason}");
                }
                other => panic!("{field}: expected InvalidParam, got {other:?}"),
            }
        }
        assert!(matches!(
            Pso::new(0, &d),
            Err(PsoError::InvalidParam { field: "dim", .. })
        ));
        assert!(matches!(
            Pso::new(usize::MAX, &d),
            Err(PsoError::InvalidParam {
                field: "particles",
                ..
            })
        ));
        assert!(d.validate().is_ok());
        let e = PsoError::InvalidParam {
            field: "c1",
            reason: "x".into(),
        };
        assert!(e.to_string().contains("c1"));
    }

    #[test]
    fn invalid_inputs_are_errors_not_panics() {
        let mut pso = Pso::new(
            2,
            &PsoParams {
                particles: 3,
                ..PsoParams::default()
            },
        )
        .unwrap();
        let f = |x: &[f64]| x[0] + x[1];
        let r = &mut rng(14);
        let ok = [0.0, 0.0];
        let lo = [-1.0, -1.0];
        let hi = [1.0, 1.0];
        assert!(matches!(
            pso.minimize(f, &[-1.0], &hi, &[], r),
            Err(PsoError::DimensionMismatch {
                what: "lower",
                expected: 2,
                got: 1
            })
        ));
        assert!(matches!(
            pso.minimize(f, &lo, &[1.0, 1.0, 1.0], &[], r),
            Err(PsoError::DimensionMismatch { what: "upper", .. })
        ));
        assert!(matches!(
            pso.minimize(f, &[-1.0, 2.0], &hi, &[], r),
            Err(PsoError::InvalidBounds { index: 1, .. })
        ));
        assert!(matches!(
            pso.minimize(f, &[f64::NAN, -1.0], &hi, &[], r),
            Err(PsoError::InvalidBounds { index: 0, .. })
        ));
        assert!(matches!(
            pso.minimize(f, &[f64::NEG_INFINITY, -1.0], &hi, &[], r),
            Err(PsoError::InvalidBounds { index: 0, .. })
        ));
        assert!(matches!(
            pso.minimize(f, &lo, &hi, &[&ok, &ok, &ok, &ok], r),
            Err(PsoError::TooManySeeds {
                seeds: 4,
                particles: 3
            })
        ));
        assert!(matches!(
            pso.minimize(f, &lo, &hi, &[&ok, &[0.0]], r),
            Err(PsoError::DimensionMismatch { what: "seed", .. })
        ));
        assert!(matches!(
            pso.minimize(f, &lo, &hi, &[&[0.0, f64::NAN]], r),
            Err(PsoError::InvalidSeed { seed: 0, index: 1 })
        ));
        // still usable afterwards; exactly as many seeds as particles is fine
        let r2 = pso
            .minimize(f, &lo, &hi, &[&ok, &ok, &[-1.0, -1.0]], r)
            .unwrap();
        assert_eq!(r2.best_position, &[-1.0, -1.0]);
        assert_eq!(r2.best_value, -2.0);
    }

    #[test]
    fn iterations_zero_evaluates_only_initial_swarm() {
        let p = PsoParams {
            iterations: 0,
            ..PsoParams::default()
        };
        let mut pso = Pso::new(2, &p).unwrap();
        let mut calls = 0;
        let r = pso
            .minimize(
                |x: &[f64]| {
                    calls += 1;
                    x[0] * x[0] + x[1] * x[1]
                },
                &[-1.0; 2],
                &[1.0; 2],
                &[],
                &mut rng(15),
            )
            .unwrap();
        assert_eq!(r.evaluations, 30);
        assert_eq!(calls, 30);
    }

    #[test]
    fn bounded_early_exit_is_bit_identical_to_the_exact_fitness() {
        // A sum of many non-negative terms; the bounded version stops as soon as the partial
        // sum reaches the bound, and must give the same run bit for bit.
        let centres: Vec<[f64; 3]> = (0..200)
            .map(|i| {
                let t = i as f64 * 0.37;
                [3.0 * t.sin(), 2.0 * t.cos(), (0.5 * t).sin()]
            })
            .collect();
        let exact = |x: &[f64]| -> f64 {
            centres
                .iter()
                .map(|c| {
                    let d2: f64 = (0..3).map(|k| (x[k] - c[k]).powi(2)).sum();
                    (1.5 - d2.sqrt()).max(0.0).powi(2) + 1e-3 * d2
                })
                .sum()
        };
        let mut exits = 0usize;
        let mut bounded = |x: &[f64], bound: f64| -> f64 {
            let mut s = 0.0;
            for c in &centres {
                let d2: f64 = (0..3).map(|k| (x[k] - c[k]).powi(2)).sum();
                s += (1.5 - d2.sqrt()).max(0.0).powi(2) + 1e-3 * d2;
                if s >= bound {
                    exits += 1;
                    return s;
                }
            }
            s
        };
        let p = PsoParams::default();
        let (lo, hi) = ([-4.0; 3], [4.0; 3]);
        let mut a = Pso::new(3, &p).unwrap();
        let mut b = Pso::new(3, &p).unwrap();
        let ra = a.minimize(exact, &lo, &hi, &[], &mut rng(9)).unwrap();
        let (pa, va) = (ra.best_position.to_vec(), ra.best_value);
        let rb = b
            .minimize_bounded(&mut bounded, &lo, &hi, &[], &mut rng(9))
            .unwrap();
        assert_eq!(pa, rb.best_position);
        assert_eq!(va.to_bits(), rb.best_value.to_bits());
        assert_eq!(a.pbest_val, b.pbest_val);
        assert_eq!(a.pos, b.pos);
        assert!(exits > 100, "the early exit must actually happen ({exits})");
    }
}
