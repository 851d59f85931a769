//! Density diffusion ("delta-SPH"), the Fourtakas et al. (2019) form of the
//! Molteni & Colagrossi (2009) term, added to the continuity equation (3):
//!
//!   D_a = -2 delta h c_s sum_b [(rho_b - rho_a) - (rho_b^H - rho_a^H)]
//!         (r_ab . grad_a W_ab) / (r_ab^2 + eta^2) m_b / rho_b
//!
//! It damps the high-frequency pressure noise of weakly-compressible SPH.
//! Subtracting the hydrostatic density difference rho^H (Fourtakas et al.
//! 2019, Comput. Fluids 190:346) stops the term from smoothing away the
//! hydrostatic stratification near walls and free surfaces. Only fluid-fluid
//! pairs take part, as in that paper.
//!
//! The hydrostatic difference must be the equation of state's own, at the
//! pair's depth: with Tait, d rho^H / dz = rho g / c^2(rho) and
//! c^2(rho) = c_s^2 (rho/rho0)^(gamma-1), so across one support (|z_ab| <= 2h,
//! midpoint rule, error ~ (g 2h / c_s^2)^3)
//!
//!   rho_b^H - rho_a^H = -rho0 (g . r_ab) / c_s^2 * (rho_ab / rho0)^(2 - gamma),
//!   rho_ab = (rho_a + rho_b) / 2.
//!
//! The factor (rho_ab/rho0)^(2-gamma) is 0.975 at the bottom of any column with
//! the automatic c_s (there rho/rho0 - 1 = g H / c_s^2 = 1/200). Leaving it out
//! (rho_b^H - rho_a^H = -rho0 g . r_ab / c_s^2 everywhere) leaves a
//! non-hydrostatic residual of up to 2.5 % of the stratification for the term
//! to diffuse. (Measured: that residual is not what keeps the hydrostatic
//! tank's start lattice moving; the term itself is, see the stability report.)

use crate::equation_of_state::Tait;
use crate::particles::Vec3;
use crate::simd::{Real, powi_inline, splat3};
use nalgebra::Vector3;

/// Constants of the diffusion term for one run.
#[derive(Clone, Copy, Debug)]
pub struct DensityDiffusion {
    /// 2 delta h c_s.
    coefficient: f64,
    /// rho0 g / c_s^2 (a vector, so that g . r_ab is one dot product).
    hydrostatic: Vec3,
    inv_rho0: f64,
    /// 2 - gamma: the hydrostatic gradient goes as (rho/rho0)^(2-gamma).
    exponent: i32,
    eta2: f64,
}

impl DensityDiffusion {
    pub fn new(delta: f64, h: f64, eos: &Tait, gravity: Vec3, eta2: f64) -> Self {
        let c = eos.sound_speed;
        Self {
            coefficient: 2.0 * delta * h * c,
            hydrostatic: gravity * (eos.rho0 / (c * c)),
            inv_rho0: 1.0 / eos.rho0,
            exponent: 2 - eos.gamma,
            eta2,
        }
    }

    /// rho_b^H - rho_a^H, the hydrostatic density difference of the pair
    /// under the equation of state (module docs).
    #[inline(always)]
    pub fn hydrostatic_difference<R: Real>(&self, rho_a: R, rho_b: R, rab: &Vector3<R>) -> R {
        let mean = R::splat(0.5) * (rho_a + rho_b) * R::splat(self.inv_rho0);
        -splat3::<R>(&self.hydrostatic).dot(rab) * self.power_of_mean(mean)
    }

    /// mean^(2 - gamma). For gamma = 7 (water, every shipped case) the
    /// exponent is a constant, so that the multiplications are unrolled
    /// instead of a loop with a branch per bit in every pair; the same
    /// multiplications in the same order, so the same bits.
    #[inline(always)]
    fn power_of_mean<R: Real>(&self, mean: R) -> R {
        match self.exponent {
            -5 => powi_inline(mean, -5),
            n => powi_inline(mean, n),
        }
    }

    /// The contribution of fluid neighbour b to d rho_a / dt (one pair, or a
    /// batch of pairs lane by lane). `grad_factor` is F with
    /// grad_a W_ab = r_ab F.
    #[inline(always)]
    pub fn pair<R: Real>(
        &self,
        rho_a: R,
        rho_b: R,
        mass_b: R,
        rab: &Vector3<R>,
        r2: R,
        grad_factor: R,
    ) -> R {
        let dynamic_difference = (rho_b - rho_a) - self.hydrostatic_difference(rho_a, rho_b, rab);
        -R::splat(self.coefficient) * dynamic_difference * r2 * grad_factor
            / (r2 + R::splat(self.eta2))
            * mass_b
            / rho_b
    }

    /// Both contributions of a fluid pair, `(pair(a, b), pair(b, a))`, bit
    /// for bit (the pair's terms are antisymmetric: the dynamic difference
    /// and the hydrostatic one change sign with a and b exactly, and
    /// negation rounds exactly), with the division by r^2 + eta^2 and the
    /// hydrostatic power paid once.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn pair_both<R: Real>(
        &self,
        rho_a: R,
        rho_b: R,
        mass_a: R,
        mass_b: R,
        rab: &Vector3<R>,
        r2: R,
        grad_factor: R,
    ) -> (R, R) {
        let dynamic_difference = (rho_b - rho_a) - self.hydrostatic_difference(rho_a, rho_b, rab);
        let common = -R::splat(self.coefficient) * dynamic_difference * r2 * grad_factor
            / (r2 + R::splat(self.eta2));
        (common * mass_b / rho_b, -common * mass_a / rho_a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `pair_both` is `pair` seen from each particle, bit for bit.
    #[test]
    fn both_sides_of_a_pair_are_each_side_alone() {
        let eos = Tait::new(1000.0, 30.0, 7);
        let d = DensityDiffusion::new(0.1, 0.05, &eos, Vec3::new(0.0, 0.0, -9.81), 2.5e-5);
        let mut x = 0.3f64;
        let mut next = || {
            x = (x * 7919.0 + 0.1).fract();
            x
        };
        for _ in 0..1000 {
            let (rho_a, rho_b) = (995.0 + 10.0 * next(), 995.0 + 10.0 * next());
            let (m_a, m_b) = (0.1 + next(), 0.1 + next());
            let rab = Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5) * 0.1;
            let (r2, grad) = (rab.norm_squared(), -1e3 * next());
            let (ab, ba) = d.pair_both(rho_a, rho_b, m_a, m_b, &rab, r2, grad);
            assert_eq!(
                ab.to_bits(),
                d.pair(rho_a, rho_b, m_b, &rab, r2, grad).to_bits()
            );
            assert_eq!(
                ba.to_bits(),
                d.pair(rho_b, rho_a, m_a, &-rab, r2, grad).to_bits()
            );
        }
    }

    /// Two particles at rest on the equation of state's hydrostatic profile,
    /// at the bottom of a 1 m column (the steepest part): no diffusion.
    #[test]
    fn the_hydrostatic_profile_is_a_fixed_point_at_any_depth() {
        let (rho0, g, depth, dz) = (1000.0, 9.81f64, 1.0, 0.065);
        let c = 10.0 * (2.0 * g * depth).sqrt();
        let eos = Tait::new(rho0, c, 7);
        let d = DensityDiffusion::new(
            0.1,
            0.065,
            &eos,
            Vec3::new(0.0, 0.0, -g),
            0.01 * 0.065 * 0.065,
        );
        // At rest dP/dz = -rho g with rho(P) from Tait: in closed form,
        // rho = rho0 [1 + (gamma-1)/gamma rho0 g (H - z) / P0]^(1/(gamma-1)).
        let profile =
            |z: f64| rho0 * (1.0 + 6.0 / 7.0 * rho0 * g * (depth - z) / eos.p0).powf(1.0 / 6.0);
        for z in [0.05, 0.5, 0.9] {
            let (rho_a, rho_b) = (profile(z), profile(z + dz));
            let rab = Vec3::new(0.0, 0.0, -dz);
            let exact = rho_b - rho_a;
            let residual = exact - d.hydrostatic_difference(rho_a, rho_b, &rab);
            // Relative to the difference itself: the midpoint rule's error only.
            assert!(
                residual.abs() < 1e-6 * exact.abs(),
                "z {z}: {residual:e} of {exact:e}"
            );
        }
        // The linearised difference (rho/rho0 taken as 1) is off by 2.5 % at the bottom.
        let (rho_a, rho_b) = (profile(0.0), profile(dz));
        let linear = rho0 * g * dz / (c * c);
        assert!(((rho_a - rho_b) / linear - 0.975).abs() < 2e-3);
    }
}
