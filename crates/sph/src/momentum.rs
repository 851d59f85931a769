//! Momentum equation, seed eq. (4):
//!
//!   dv_a/dt = g - sum_b m_b [ (P_b/rho_b^2 + P_a/rho_a^2)
//!                 - xi/(rho_a rho_b) 4 mu_a mu_b/(mu_a + mu_b) (v_ab . r_ab)/(r_ab^2 + eta^2) ] grad_a W_ab
//!
//! The viscous part is Cleary's (1996, CSIRO SPH Technical Note 8; also Cleary
//! 1998, Appl. Math. Modelling 22:981): xi = 4.963 in 3D, eta^2 = 0.01 h^2.
//! With a single fluid the harmonic mean 4 mu_a mu_b / (mu_a + mu_b) is 2 mu;
//! walls use the fluid's viscosity (a no-slip wall in the limit of resolution)
//! times a factor (`SchemeParams::wall_viscosity_factor`, 0 for free slip):
//! at a spacing far coarser than the wall's boundary layer, a no-slip wall
//! drags a whole smoothing length of fluid.

use crate::particles::Vec3;
use crate::simd::Real;

/// Cleary's factor for the viscous term in three dimensions.
pub const CLEARY_XI_3D: f64 = 4.963;

/// Constants of the momentum equation for one run.
#[derive(Clone, Copy, Debug)]
pub struct MomentumTerms {
    pub gravity: Vec3,
    /// xi * 4 mu_a mu_b / (mu_a + mu_b) for the (single) fluid, with mu the
    /// dynamic viscosity [Pa s].
    pub viscous_coefficient: f64,
    /// The same for fluid-wall pairs (times the wall viscosity factor).
    pub wall_viscous_coefficient: f64,
    /// eta^2 = 0.01 h^2.
    pub eta2: f64,
}

impl MomentumTerms {
    pub fn new(gravity: Vec3, viscosity: f64, xi: f64, eta2: f64, wall_factor: f64) -> Self {
        let harmonic = if viscosity > 0.0 {
            4.0 * viscosity * viscosity / (2.0 * viscosity)
        } else {
            0.0
        };
        Self {
            gravity,
            viscous_coefficient: xi * harmonic,
            wall_viscous_coefficient: xi * harmonic * wall_factor,
            eta2,
        }
    }
}

/// The power of one particle's pressure and viscous forces, m_a v_a . a_a
/// \[W\], at the state the accelerations were evaluated at. Their sums over the
/// particles are the energy budget's rates (see `Simulation::energy_budget`):
/// the viscous one is the dissipation (never positive), the pressure one turns
/// kinetic into elastic energy and back.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ForcePower {
    pub pressure: f64,
    pub viscous: f64,
}

/// What eq. (4) needs of the other particle b of a pair (of each lane's
/// pair, for a batch: [`Real`]).
#[derive(Clone, Copy, Debug)]
pub struct Neighbour<R = f64> {
    pub mass: R,
    pub rho: R,
    /// P_b / rho_b^2.
    pub p_over_rho2: R,
}

/// One fluid particle's sums of eq. (4) over its neighbours. The pressure
/// and viscous parts are kept apart so that each one's power is one dot
/// product per particle, not one per pair.
#[derive(Clone, Copy, Debug, Default)]
pub struct MomentumSums {
    pub pressure: Vec3,
    pub viscous: Vec3,
}

/// What eq. (4) needs of the particle a whose acceleration is summed.
#[derive(Clone, Copy, Debug)]
pub struct Particle<R = f64> {
    pub rho: R,
    /// P_a / rho_a^2.
    pub p_over_rho2: R,
}

impl Particle {
    /// The same particle in every lane.
    #[inline(always)]
    pub fn splat<R: Real>(&self) -> Particle<R> {
        Particle {
            rho: R::splat(self.rho),
            p_over_rho2: R::splat(self.p_over_rho2),
        }
    }
}

impl MomentumTerms {
    /// Neighbour b's share of particle a's eq. (4), as two multiples of
    /// r_ab: the pressure part is `-pressure * r_ab` and the viscous part
    /// `viscous * r_ab`. `r2` = |r_ab|^2, `grad` the kernel's F(|r_ab|)
    /// (grad_a W_ab = r_ab F), `vab_dot_rab` = v_ab . r_ab and `mu` the
    /// pair's viscous coefficient (fluid or wall). Returned as factors, not
    /// vectors, so that a batch of pairs is evaluated lane by lane
    /// ([`crate::neighbour_batch`]).
    #[inline(always)]
    pub fn pair_factors<R: Real>(
        &self,
        a: Particle<R>,
        b: Neighbour<R>,
        r2: R,
        grad: R,
        vab_dot_rab: R,
        mu: R,
    ) -> (R, R) {
        let viscous = mu * vab_dot_rab / (a.rho * b.rho * (r2 + R::splat(self.eta2)));
        let mg = b.mass * grad;
        (mg * (a.p_over_rho2 + b.p_over_rho2), mg * viscous)
    }

    /// The acceleration (with gravity) of a particle of mass `m_a` moving at
    /// `v_a` from its sums, and the power of its pressure and viscous forces.
    #[inline(always)]
    pub fn finish(&self, sums: &MomentumSums, m_a: f64, v_a: &Vec3) -> (Vec3, ForcePower) {
        let acc = self.gravity + sums.pressure + sums.viscous;
        let power = ForcePower {
            pressure: m_a * v_a.dot(&sums.pressure),
            viscous: m_a * v_a.dot(&sums.viscous),
        };
        (acc, power)
    }
}
