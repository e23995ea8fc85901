//! Arithmetic over one drone (`f64`) or a lane of [`LANES`] drones (`Lanes`), so that one
//! generic implementation of the quadrotor step serves both: the lane type applies each
//! operation to every lane in turn, in the same order, so a drone's result does not depend on
//! which lane or batch it is computed in (bit for bit), while the independent lanes give the
//! CPU independent dependency chains to overlap (and the compiler SIMD to use).

use std::ops::{Add, Div, Mul, Neg, Sub};

/// Drones per lane.
pub const LANES: usize = 4;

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
