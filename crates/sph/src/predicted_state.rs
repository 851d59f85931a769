//! The predicted state the rates are evaluated at (velocity, density and
//! P / rho^2 of every particle), stored in f32 to halve its memory: 20
//! bytes per fluid particle instead of 40, and 8 per wall instead of 16.
//!
//! The arithmetic stays f64: a value is rounded to f32 once, where the
//! prediction writes it, and read back as f64. What that costs was measured
//! before it was built (README, Performance: "f32 storage, emulated"):
//!
//! - A density is stored as its deviation from the reference density rho0
//!   ([`PredictedDensity`]). Near 1000 kg/m^3 an f32 density resolves only
//!   6e-5 kg/m^3, and the small increments of slow water round away: the
//!   tank at rest then gains 3e-6 of m g H in energy, three times the
//!   budget's line. The deviation, at most a few per cent of rho0, keeps
//!   about 60 times more.
//! - Velocities keep 7 significant digits: relative to the flow, far below
//!   the scheme's own error (the quick validation's errors move by at most
//!   a few per cent of themselves).
//!
//! Positions stay f64: a 5 m particle 15 km from the origin must still
//! resolve its drift. The masses are the fluid's and the walls' own (f32
//! too: [`crate::particles`]).

use crate::particles::Vec3;
use crate::simd::{F64x4, LANES, Real};
use nalgebra::Vector3;

/// A velocity stored in f32.
pub type Vec3f = Vector3<f32>;

/// One particle's predicted density, stored as its deviation from rho0,
/// and its P / rho^2, side by side: the pair loops read both of a
/// neighbour with one load, and an array of them (8 bytes, 8-aligned)
/// doubles as a u64 / f64 scratch for the re-sort.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(8))]
pub struct PredictedDensity {
    /// rho - rho0 [kg/m^3].
    pub deviation: f32,
    /// P / rho^2 [m^5 / (kg s^2)].
    pub p_over_rho2: f32,
}

// SAFETY: two f32 in a `repr(C)` struct of 8 bytes, aligned to 8: no
// padding, and every bit pattern (all zeros included) is a valid value.
unsafe impl bytemuck::Zeroable for PredictedDensity {}
unsafe impl bytemuck::Pod for PredictedDensity {}
const _: () = assert!(std::mem::size_of::<PredictedDensity>() == 8);

impl PredictedDensity {
    /// The stored form of density `rho` with P / rho^2 `p_over_rho2`.
    #[inline(always)]
    pub fn new(rho: f64, rho0: f64, p_over_rho2: f64) -> Self {
        Self {
            deviation: (rho - rho0) as f32,
            p_over_rho2: p_over_rho2 as f32,
        }
    }

    /// The density, given rho0.
    #[inline(always)]
    pub fn rho(self, rho0: f64) -> f64 {
        rho0 + self.deviation as f64
    }
}

/// The stored form of velocity `v`.
#[inline(always)]
pub fn store_velocity(v: &Vec3) -> Vec3f {
    v.map(|x| x as f32)
}

/// The velocity that `v` stores.
#[inline(always)]
pub fn load_velocity(v: &Vec3f) -> Vec3 {
    v.map(|x| x as f64)
}

/// The predicted densities of one set as the pair loops read them: the
/// stored deviations and P / rho^2, and rho0.
#[derive(Clone, Copy, Debug)]
pub struct Densities<'a> {
    pub stored: &'a [PredictedDensity],
    pub rho0: f64,
}

impl<'a> Densities<'a> {
    pub fn len(&self) -> usize {
        self.stored.len()
    }
    pub fn is_empty(&self) -> bool {
        self.stored.is_empty()
    }

    /// The first `n` (all of them when `n` is the length).
    #[inline(always)]
    pub fn cut(self, n: usize) -> Self {
        Self {
            stored: &self.stored[..n],
            rho0: self.rho0,
        }
    }

    /// Density of particle `j`.
    #[inline(always)]
    pub fn rho(&self, j: usize) -> f64 {
        self.stored[j].rho(self.rho0)
    }

    /// P / rho^2 of particle `j`.
    #[inline(always)]
    pub fn p_over_rho2(&self, j: usize) -> f64 {
        self.stored[j].p_over_rho2 as f64
    }

    /// Density and P / rho^2 of four particles, a lane each.
    #[inline(always)]
    pub fn lanes(&self, j: [usize; LANES]) -> (F64x4, F64x4) {
        let s = j.map(|j| self.stored[j]);
        let rho0 = F64x4::splat(self.rho0);
        (
            rho0 + F64x4(s.map(|s| s.deviation as f64)),
            F64x4(s.map(|s| s.p_over_rho2 as f64)),
        )
    }
}

/// The stored predicted state of the fluid and of the walls.
#[derive(Clone, Debug, Default)]
pub struct Predicted {
    /// Fluid velocities.
    pub vel: Vec<Vec3f>,
    /// Fluid densities and P / rho^2.
    pub fluid: Vec<PredictedDensity>,
    /// Every wall particle's density and P / rho^2 (only the active
    /// boundary's are read by the pair loops).
    pub boundary: Vec<PredictedDensity>,
}

impl Predicted {
    /// The fluid's arrays as scratch for the re-sort (between the re-sort
    /// and the prediction nothing reads them): the densities and P / rho^2
    /// as `n` u64 (the sort's keys, then the gathers' buffer), and the
    /// velocities as u32, the first `n` for the permutation and the rest
    /// (`2 n`) for marks ([`crate::particles::FluidParticles::permute`]).
    pub fn scratch(&mut self, n: usize) -> (&mut [u64], &mut [u32], &mut [u32]) {
        if self.fluid.len() < n {
            self.fluid.resize(n, PredictedDensity::default());
        }
        if self.vel.len() < n {
            self.vel.resize(n, Vec3f::zeros());
        }
        let words: &mut [u32] = bytemuck::cast_slice_mut(&mut self.vel[..n]);
        let (order, marks) = words.split_at_mut(n);
        (bytemuck::cast_slice_mut(&mut self.fluid[..n]), order, marks)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deviation keeps densities near rho0 to about 1e-6 kg/m^3, 60 times
    /// finer than an f32 density would; P / rho^2 and velocities keep f32's
    /// 6e-8 relative.
    #[test]
    fn stored_values_come_back_to_f32_rounding_of_what_matters() {
        let rho0 = 1000.0;
        for rho in [990.123456789, 1000.0, 1000.0000123, 1012.5, 1049.9] {
            let p = 0.1234567 * (rho - rho0);
            let s = PredictedDensity::new(rho, rho0, p);
            let error = (s.rho(rho0) - rho).abs();
            assert!(error <= 6e-8 * (rho - rho0).abs() + 1e-12, "{rho}: {error}");
            assert!((s.p_over_rho2 as f64 - p).abs() <= 6e-8 * p.abs());
        }
        // An f32 density of 1000.0000123 is 1000 exactly; the deviation keeps it.
        assert_eq!((1000.0000123f64 as f32) as f64, 1000.0);
        let s = PredictedDensity::new(1000.0000123, rho0, 0.0);
        assert!((s.rho(rho0) - 1000.0000123).abs() < 1e-9);
        let v = Vec3::new(3.25, -1e-3, 12.345678);
        let back = load_velocity(&store_velocity(&v));
        assert!((back - v).norm() <= 6e-8 * v.norm());
        // The lanes are the scalars.
        let stored: Vec<_> = (0..6)
            .map(|k| PredictedDensity::new(1000.0 + k as f64, rho0, k as f64))
            .collect();
        let d = Densities {
            stored: &stored,
            rho0,
        };
        let (rho, p) = d.lanes([5, 0, 3, 3]);
        for (l, j) in [5, 0, 3, 3].into_iter().enumerate() {
            assert_eq!(rho.0[l], d.rho(j));
            assert_eq!(p.0[l], d.p_over_rho2(j));
        }
    }

    /// The scratch covers the fluid, whatever the array held before: a
    /// buffer and a permutation as long as it, and marks for a bit each.
    #[test]
    fn the_scratch_is_as_long_as_asked() {
        let mut p = Predicted::default();
        let lengths = |(a, b, c): (&mut [u64], &mut [u32], &mut [u32])| (a.len(), b.len(), c.len());
        // The velocities hold three u32 each: one for the permutation.
        assert_eq!(lengths(p.scratch(7)), (7, 7, 14));
        assert_eq!(lengths(p.scratch(3)), (3, 3, 6));
        assert_eq!(lengths(p.scratch(0)), (0, 0, 0));
    }
}
