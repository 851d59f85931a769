//! Four f64 side by side ([`F64x4`]), and the [`Real`] trait that lets the
//! pair terms (kernel gradient, continuity, density diffusion, momentum) be
//! written once and evaluated either for one pair (`f64`) or for four pairs
//! at a time (`F64x4`, one AVX2 register: the compiler turns each lane-wise
//! operation into one vector instruction).
//!
//! Every operation is the f64 one in each lane, with no fused multiply-add,
//! so a lane computes bit for bit what the scalar code computes for its pair.

use nalgebra::Vector3;
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

/// What the pair terms need of a number: arithmetic, a square root, a
/// maximum and a branch-free choice.
pub trait Real:
    nalgebra::Scalar
    + Copy
    + num_traits::Zero
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
{
    /// The value `x` (in every lane).
    fn splat(x: f64) -> Self;
    fn sqrt(self) -> Self;
    /// The larger of the two (lane by lane); `other` where `self` is NaN.
    fn max(self, other: Self) -> Self;
    /// `then` where `self < bound`, else `otherwise` (lane by lane).
    fn select_lt(self, bound: Self, then: Self, otherwise: Self) -> Self;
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
    fn max(self, other: Self) -> Self {
        f64::max(self, other)
    }
    #[inline(always)]
    fn select_lt(self, bound: Self, then: Self, otherwise: Self) -> Self {
        if self < bound { then } else { otherwise }
    }
}

/// Number of lanes of [`F64x4`].
pub const LANES: usize = 4;

/// Four f64, one per lane.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(32))]
pub struct F64x4(pub [f64; LANES]);

impl F64x4 {
    /// The lanes of a slice of exactly four.
    #[inline(always)]
    pub fn from_slice(lanes: &[f64]) -> Self {
        Self(lanes.try_into().expect("four lanes"))
    }

    /// Bit l set where lane l is below `bound`.
    #[inline(always)]
    pub fn lt_mask(self, bound: f64) -> usize {
        (0..LANES).fold(0, |mask, l| mask | usize::from(self.0[l] < bound) << l)
    }

    /// The sum of the lanes, always in the same order (lane 0 first).
    #[inline(always)]
    pub fn sum(self) -> f64 {
        self.0.iter().fold(0.0, |s, &x| s + x)
    }

    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        Self(self.0.map(f))
    }

    #[inline(always)]
    fn zip(self, other: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let (a, b) = (self.0, other.0);
        Self(std::array::from_fn(|l| f(a[l], b[l])))
    }
}

macro_rules! lane_wise {
    ($op:ident, $method:ident, $assign:ident, $assign_method:ident, $symbol:tt) => {
        impl $op for F64x4 {
            type Output = Self;
            #[inline(always)]
            fn $method(self, other: Self) -> Self {
                self.zip(other, |a, b| a $symbol b)
            }
        }
        impl $assign for F64x4 {
            #[inline(always)]
            fn $assign_method(&mut self, other: Self) {
                *self = self.$method(other);
            }
        }
    };
}

lane_wise!(Add, add, AddAssign, add_assign, +);
lane_wise!(Sub, sub, SubAssign, sub_assign, -);
lane_wise!(Mul, mul, MulAssign, mul_assign, *);
lane_wise!(Div, div, DivAssign, div_assign, /);

impl Neg for F64x4 {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|a| -a)
    }
}

impl num_traits::Zero for F64x4 {
    #[inline(always)]
    fn zero() -> Self {
        Self([0.0; LANES])
    }
    fn is_zero(&self) -> bool {
        self.0.iter().all(|&x| x == 0.0)
    }
}

impl Real for F64x4 {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Self([x; LANES])
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        // Written as a comparison (not `f64::max`) so that it is one vector
        // instruction; the same result for every non-NaN input.
        self.zip(other, |a, b| if a > b { a } else { b })
    }
    #[inline(always)]
    fn select_lt(self, bound: Self, then: Self, otherwise: Self) -> Self {
        let (x, b, t, o) = (self.0, bound.0, then.0, otherwise.0);
        Self(std::array::from_fn(
            |l| if x[l] < b[l] { t[l] } else { o[l] },
        ))
    }
}

/// A vector of f64 in every lane.
#[inline(always)]
pub fn splat3<R: Real>(v: &Vector3<f64>) -> Vector3<R> {
    Vector3::new(R::splat(v.x), R::splat(v.y), R::splat(v.z))
}

/// x^n by the same square-and-multiply sequence as `f64::powi` (the
/// compiler's `__powidf2`: the result is bit for bit the same), but inlined:
/// with the exponent a run-time value, `powi` is a function call in the
/// innermost pair loop (and in the equation of state, per particle). The
/// exponent is the same for every lane, so the loop's branches are too.
#[inline(always)]
pub fn powi_inline<R: Real>(mut x: R, n: i32) -> R {
    let mut bits = n.unsigned_abs();
    let mut product = R::splat(1.0);
    loop {
        if bits & 1 != 0 {
            product *= x;
        }
        bits >>= 1;
        if bits == 0 {
            break;
        }
        x *= x;
    }
    if n < 0 {
        R::splat(1.0) / product
    } else {
        product
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn powi_inline_is_powi_bit_for_bit() {
        let mut x = 0.9f64;
        for _ in 0..2000 {
            // 0.9 .. 1.1, where the densities live, and beyond.
            x = 0.5 + (x * 7919.0).fract() * 1.5;
            for n in -9..=9 {
                let n = std::hint::black_box(n);
                assert_eq!(powi_inline(x, n).to_bits(), x.powi(n).to_bits(), "{x}^{n}");
            }
        }
    }

    #[test]
    fn every_lane_is_the_scalar_operation_bit_for_bit() {
        let a = F64x4([1.5, -2.25, 1e-300, 7.0]);
        let b = F64x4([3.0, 0.1, -4.0, 7.0]);
        let lanes = |x: F64x4, f: &dyn Fn(f64, f64) -> f64| {
            (0..LANES).all(|l| f(a.0[l], b.0[l]).to_bits() == x.0[l].to_bits())
        };
        assert!(lanes(a + b, &|x, y| x + y));
        assert!(lanes(a - b, &|x, y| x - y));
        assert!(lanes(a * b, &|x, y| x * y));
        assert!(lanes(a / b, &|x, y| x / y));
        assert!(lanes(-a, &|x, _| -x));
        assert!(lanes(a.max(b), &|x, y| x.max(y)));
        let c = F64x4(b.0.map(f64::abs));
        assert!((0..LANES).all(|l| c.sqrt().0[l].to_bits() == c.0[l].sqrt().to_bits()));
        assert!(lanes(a.select_lt(b, a, b), &|x, y| if x < y {
            x
        } else {
            y
        }));
        assert_eq!(F64x4([1.0, 2.0, 3.0, 4.0]).sum(), 10.0);
        assert_eq!(
            F64x4::from_slice(&[9.0, 1.0, 2.0, 3.0, 4.0][1..]),
            F64x4([1.0, 2.0, 3.0, 4.0])
        );
        let v: Vector3<F64x4> = Vector3::new(a, b, a);
        let scalar = Vector3::new(a.0[1], b.0[1], a.0[1]);
        assert_eq!(v.dot(&v).0[1].to_bits(), scalar.dot(&scalar).to_bits());
    }
}
