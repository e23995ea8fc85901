//! Arithmetic over one drone (`f64`) or a lane of [`LANES`] drones (`Lanes`), so that one
//! generic implementation of the quadrotor step serves both: the lane type applies each
//! operation to every lane in turn, in the same order, so a drone's result does not depend on
//! which lane or batch it is computed in (bit for bit), while the independent lanes give the
//! CPU independent dependency chains to overlap. `Avx2Lanes` is the same lane as one AVX
//! register, for CPUs that have AVX2: the compiler vectorises `Lanes`' per-lane loops only in
//! part (1.6× more instructions in the quadrotor step, callgrind). `Avx512Lanes` is a lane of
//! eight drones in one AVX-512 register, for CPUs that have AVX-512F.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// Drones per lane of [`Lanes`] and `Avx2Lanes`.
pub const LANES: usize = 4;
/// The most drones per lane of any lane type (`Avx512Lanes`).
pub const MAX_LANES: usize = 8;

/// The operations the quadrotor step needs, elementwise.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    fn splat(x: f64) -> Self;
    fn sqrt(self) -> Self;
    fn max(self, o: Self) -> Self;
    fn min(self, o: Self) -> Self;
}

impl Real for f64 {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        f64::max(self, o)
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        f64::min(self, o)
    }
}

/// `[f(0), f(1), f(2), f(3)]`, inlined: `<[T; N]>::map` goes through `try_map`, which the
/// compiler may leave out of line — out of the AVX2 function the quadrotor step runs in, at
/// the baseline instruction set and a call per array.
#[inline(always)]
pub fn arr4<B>(f: impl Fn(usize) -> B) -> [B; 4] {
    [f(0), f(1), f(2), f(3)]
}

/// `[f(0), …, f(7)]`, inlined (see [`arr4`]).
#[inline(always)]
pub fn arr8<B>(f: impl Fn(usize) -> B) -> [B; MAX_LANES] {
    [f(0), f(1), f(2), f(3), f(4), f(5), f(6), f(7)]
}

/// `a.map(f)` for a 4-array, inlined (see [`arr4`]).
#[inline(always)]
pub fn map4<A: Copy, B>(a: [A; 4], f: impl Fn(A) -> B) -> [B; 4] {
    [f(a[0]), f(a[1]), f(a[2]), f(a[3])]
}

/// [`LANES`] drones' values of one quantity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lanes(pub [f64; LANES]);

macro_rules! lane_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl $tr for Lanes {
            type Output = Lanes;
            #[inline(always)]
            fn $f(self, o: Lanes) -> Lanes {
                let mut r = [0.0; LANES];
                for ((r, a), b) in r.iter_mut().zip(self.0).zip(o.0) {
                    *r = a $op b;
                }
                Lanes(r)
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);
lane_op!(Div, div, /);

impl Neg for Lanes {
    type Output = Lanes;
    #[inline(always)]
    fn neg(self) -> Lanes {
        Lanes(map4(self.0, |x| -x))
    }
}

impl Real for Lanes {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Lanes([x; LANES])
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Lanes(map4(self.0, f64::sqrt))
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        let mut r = [0.0; LANES];
        for ((r, a), b) in r.iter_mut().zip(self.0).zip(o.0) {
            *r = a.max(b);
        }
        Lanes(r)
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        let mut r = [0.0; LANES];
        for ((r, a), b) in r.iter_mut().zip(self.0).zip(o.0) {
            *r = a.min(b);
        }
        Lanes(r)
    }
}

/// A lane type's width and its conversion from and to the lanes' values: the first
/// [`LaneArray::WIDTH`] entries of a [`MAX_LANES`]-array (the others are ignored, and 0 out).
pub trait LaneArray: Real {
    const WIDTH: usize;
    fn from_array(a: [f64; MAX_LANES]) -> Self;
    fn to_array(self) -> [f64; MAX_LANES];
}

impl LaneArray for Lanes {
    const WIDTH: usize = LANES;
    #[inline(always)]
    fn from_array(a: [f64; MAX_LANES]) -> Self {
        Lanes(arr4(|l| a[l]))
    }
    #[inline(always)]
    fn to_array(self) -> [f64; MAX_LANES] {
        arr8(|l| if l < LANES { self.0[l] } else { 0.0 })
    }
}

/// [`Lanes`] as one AVX register: each operation one 4-wide instruction (the compiler
/// vectorises [`Lanes`]' loops only in part). The same IEEE operations as [`Lanes`], so the
/// same results bit for bit (`max`/`min` differ only for NaN operands). Only code running
/// where AVX2 was detected may make one: crate-private, so that safe code outside cannot
/// run its instructions on a CPU without them.
#[cfg(target_arch = "x86_64")]
pub(crate) use avx2::Avx2Lanes;

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{LaneArray, Real, LANES, MAX_LANES};
    use std::arch::x86_64::{
        __m256d, _mm256_add_pd, _mm256_div_pd, _mm256_loadu_pd, _mm256_max_pd, _mm256_min_pd,
        _mm256_mul_pd, _mm256_set1_pd, _mm256_sqrt_pd, _mm256_storeu_pd, _mm256_sub_pd,
        _mm256_xor_pd,
    };
    use std::ops::{Add, Div, Mul, Neg, Sub};

    #[derive(Clone, Copy, Debug)]
    pub(crate) struct Avx2Lanes(__m256d);

    // SAFETY (every `unsafe` below): an `Avx2Lanes` exists only where AVX2 was detected
    // (`QuadModel::step_all` checks before it makes the first one), so the AVX
    // instructions are supported.
    macro_rules! avx_op {
        ($tr:ident, $f:ident, $intr:ident) => {
            impl $tr for Avx2Lanes {
                type Output = Avx2Lanes;
                #[inline(always)]
                fn $f(self, o: Avx2Lanes) -> Avx2Lanes {
                    Avx2Lanes(unsafe { $intr(self.0, o.0) })
                }
            }
        };
    }
    avx_op!(Add, add, _mm256_add_pd);
    avx_op!(Sub, sub, _mm256_sub_pd);
    avx_op!(Mul, mul, _mm256_mul_pd);
    avx_op!(Div, div, _mm256_div_pd);

    impl Neg for Avx2Lanes {
        type Output = Avx2Lanes;
        #[inline(always)]
        fn neg(self) -> Avx2Lanes {
            // Flips the sign bit, as `-x` does.
            Avx2Lanes(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
        }
    }

    impl Real for Avx2Lanes {
        #[inline(always)]
        fn splat(x: f64) -> Self {
            Avx2Lanes(unsafe { _mm256_set1_pd(x) })
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            Avx2Lanes(unsafe { _mm256_sqrt_pd(self.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            // maxpd returns its second operand when either is NaN: `self`, as f64::max
            // returns the non-NaN one when `o` is NaN.
            Avx2Lanes(unsafe { _mm256_max_pd(o.0, self.0) })
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            Avx2Lanes(unsafe { _mm256_min_pd(o.0, self.0) })
        }
    }

    impl LaneArray for Avx2Lanes {
        const WIDTH: usize = LANES;
        #[inline(always)]
        fn from_array(a: [f64; MAX_LANES]) -> Self {
            // The first LANES of the array's MAX_LANES ≥ LANES values.
            Avx2Lanes(unsafe { _mm256_loadu_pd(a.as_ptr()) })
        }
        #[inline(always)]
        fn to_array(self) -> [f64; MAX_LANES] {
            let mut a = [0.0; MAX_LANES];
            unsafe { _mm256_storeu_pd(a.as_mut_ptr(), self.0) };
            a
        }
    }
}

/// Eight drones' values of one quantity in one AVX-512 register: each operation one 8-wide
/// instruction, the same IEEE operations as [`Lanes`] (no FMA), so the same results bit for
/// bit. Only code running where AVX-512F was detected may make one (crate-private, as
/// `Avx2Lanes`).
#[cfg(target_arch = "x86_64")]
pub(crate) use avx512::Avx512Lanes;

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use super::{LaneArray, Real, MAX_LANES};
    use std::arch::x86_64::{
        __m512d, _mm512_add_pd, _mm512_castpd_si512, _mm512_castsi512_pd, _mm512_div_pd,
        _mm512_loadu_pd, _mm512_max_pd, _mm512_min_pd, _mm512_mul_pd, _mm512_set1_epi64,
        _mm512_set1_pd, _mm512_sqrt_pd, _mm512_storeu_pd, _mm512_sub_pd, _mm512_xor_si512,
    };
    use std::ops::{Add, Div, Mul, Neg, Sub};

    #[derive(Clone, Copy, Debug)]
    pub(crate) struct Avx512Lanes(__m512d);

    // SAFETY (every `unsafe` below): an `Avx512Lanes` exists only where AVX-512F was
    // detected (`QuadModel::step_all` checks before it makes the first one).
    macro_rules! avx512_op {
        ($tr:ident, $f:ident, $intr:ident) => {
            impl $tr for Avx512Lanes {
                type Output = Avx512Lanes;
                #[inline(always)]
                fn $f(self, o: Avx512Lanes) -> Avx512Lanes {
                    Avx512Lanes(unsafe { $intr(self.0, o.0) })
                }
            }
        };
    }
    avx512_op!(Add, add, _mm512_add_pd);
    avx512_op!(Sub, sub, _mm512_sub_pd);
    avx512_op!(Mul, mul, _mm512_mul_pd);
    avx512_op!(Div, div, _mm512_div_pd);

    impl Neg for Avx512Lanes {
        type Output = Avx512Lanes;
        #[inline(always)]
        fn neg(self) -> Avx512Lanes {
            // Flips the sign bit, as `-x` does (an integer xor: `_mm512_xor_pd` needs AVX-512DQ).
            Avx512Lanes(unsafe {
                _mm512_castsi512_pd(_mm512_xor_si512(
                    _mm512_castpd_si512(self.0),
                    _mm512_set1_epi64(i64::MIN),
                ))
            })
        }
    }

    impl Real for Avx512Lanes {
        #[inline(always)]
        fn splat(x: f64) -> Self {
            Avx512Lanes(unsafe { _mm512_set1_pd(x) })
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            Avx512Lanes(unsafe { _mm512_sqrt_pd(self.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            // As `Avx2Lanes::max`: the second operand is returned when either is NaN.
            Avx512Lanes(unsafe { _mm512_max_pd(o.0, self.0) })
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            Avx512Lanes(unsafe { _mm512_min_pd(o.0, self.0) })
        }
    }

    impl LaneArray for Avx512Lanes {
        const WIDTH: usize = MAX_LANES;
        #[inline(always)]
        fn from_array(a: [f64; MAX_LANES]) -> Self {
            Avx512Lanes(unsafe { _mm512_loadu_pd(a.as_ptr()) })
        }
        #[inline(always)]
        fn to_array(self) -> [f64; MAX_LANES] {
            let mut a = [0.0; MAX_LANES];
            unsafe { _mm512_storeu_pd(a.as_mut_ptr(), self.0) };
            a
        }
    }
}

/// A 3-vector of [`Real`]s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct V3<T>(pub T, pub T, pub T);

impl<T: Real> V3<T> {
    #[inline(always)]
    pub fn dot(self, o: Self) -> T {
        self.0 * o.0 + self.1 * o.1 + self.2 * o.2
    }
    #[inline(always)]
    pub fn cross(self, o: Self) -> Self {
        V3(
            self.1 * o.2 - self.2 * o.1,
            self.2 * o.0 - self.0 * o.2,
            self.0 * o.1 - self.1 * o.0,
        )
    }
    #[inline(always)]
    pub fn scale(self, s: T) -> Self {
        V3(self.0 * s, self.1 * s, self.2 * s)
    }
    #[inline(always)]
    /// self + o.
    pub fn plus(self, o: Self) -> Self {
        V3(self.0 + o.0, self.1 + o.1, self.2 + o.2)
    }
    #[inline(always)]
    /// self − o.
    pub fn minus(self, o: Self) -> Self {
        V3(self.0 - o.0, self.1 - o.1, self.2 - o.2)
    }
    #[inline(always)]
    /// The elementwise product.
    pub fn hadamard(self, o: Self) -> Self {
        V3(self.0 * o.0, self.1 * o.1, self.2 * o.2)
    }
    #[inline(always)]
    pub fn norm(self) -> T {
        self.dot(self).sqrt()
    }
}

/// A row-major 3×3 matrix of [`Real`]s (`m[r][c]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct M3<T>(pub [[T; 3]; 3]);

impl<T: Real> M3<T> {
    #[inline(always)]
    pub fn col(&self, c: usize) -> V3<T> {
        V3(self.0[0][c], self.0[1][c], self.0[2][c])
    }
    /// M·v.
    #[inline(always)]
    pub fn mul_v(&self, v: V3<T>) -> V3<T> {
        let m = &self.0;
        V3(
            m[0][0] * v.0 + m[0][1] * v.1 + m[0][2] * v.2,
            m[1][0] * v.0 + m[1][1] * v.1 + m[1][2] * v.2,
            m[2][0] * v.0 + m[2][1] * v.1 + m[2][2] * v.2,
        )
    }
    /// Mᵀ·v.
    #[inline(always)]
    pub fn tr_mul_v(&self, v: V3<T>) -> V3<T> {
        V3(self.col(0).dot(v), self.col(1).dot(v), self.col(2).dot(v))
    }
    /// Aᵀ·B.
    #[inline(always)]
    pub fn tr_mul(&self, b: &Self) -> Self {
        let mut r = [[T::splat(0.0); 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = self.col(i).dot(b.col(j));
            }
        }
        M3(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each operation of a lane type gives, in every lane, the bits of the same `f64`
    /// operation (as [`Lanes`] does by construction), on ordinary, signed-zero, tiny, huge
    /// and infinite values (NaN-free, as the quadrotor's states are).
    fn lanes_match_f64_bit_for_bit<L: LaneArray>() {
        let vals = [
            0.0,
            -0.0,
            1.0,
            -2.5,
            1e-310,
            -3e300,
            f64::INFINITY,
            0.1,
            7.0 / 3.0,
            -1e-5,
            f64::MAX,
            2.0,
        ];
        let n = vals.len();
        let w = L::WIDTH;
        for i in 0..n {
            for j in 0..n {
                let x = arr8(|l| vals[(i + l) % n]);
                let y = arr8(|l| vals[(j + 3 * l) % n]);
                let (a, b) = (L::from_array(x), L::from_array(y));
                let same = |got: L, want: &dyn Fn(f64, f64) -> f64, what: &str| {
                    let g = got.to_array();
                    for l in 0..w {
                        assert_eq!(
                            g[l].to_bits(),
                            want(x[l], y[l]).to_bits(),
                            "{what} lane {l}"
                        );
                    }
                };
                same(a + b, &|p, q| p + q, "+");
                same(a - b, &|p, q| p - q, "-");
                same(a * b, &|p, q| p * q, "*");
                same(a / b, &|p, q| p / q, "/");
                same(-a, &|p, _| -p, "neg");
                same(a.sqrt(), &|p, _| p.sqrt(), "sqrt");
                same(L::splat(vals[i]), &|_, _| vals[i], "splat");
                // max/min of +0 and −0 may return either zero; the values are equal.
                let (mx, mn) = (a.max(b).to_array(), a.min(b).to_array());
                for l in 0..w {
                    assert_eq!(mx[l], x[l].max(y[l]));
                    assert_eq!(mn[l], x[l].min(y[l]));
                }
                // The round trip keeps the lanes.
                let r = a.to_array();
                assert!((0..w).all(|l| r[l].to_bits() == x[l].to_bits()));
            }
        }
    }

    #[test]
    fn portable_lanes_match_f64_bit_for_bit() {
        lanes_match_f64_bit_for_bit::<Lanes>();
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_lanes_match_f64_bit_for_bit() {
        if std::is_x86_feature_detected!("avx2") {
            lanes_match_f64_bit_for_bit::<Avx2Lanes>();
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx512_lanes_match_f64_bit_for_bit() {
        if std::is_x86_feature_detected!("avx512f") {
            lanes_match_f64_bit_for_bit::<Avx512Lanes>();
        }
    }
}
