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

use crate::interaction::PairSets;
use crate::kernel::SmoothingKernel;
use crate::neighbour_grid::for_each_neighbour;
use crate::particles::Vec3;
use rayon::prelude::*;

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
/// [W], at the state the accelerations were evaluated at. Their sums over the
/// particles are the energy budget's rates (see `Simulation::energy_budget`):
/// the viscous one is the dissipation (never positive), the pressure one turns
/// kinetic into elastic energy and back.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ForcePower {
    pub pressure: f64,
    pub viscous: f64,
}

/// Accelerations of every fluid particle, and in `power` the power of its
/// pressure and viscous forces; returns the number of pairs within the
/// support that were evaluated (the "interactions" of the run report).
///
/// The pressure and viscous parts are summed apart so that each one's power
/// is one dot product per particle, not one per pair.
pub fn fluid_accelerations<K: SmoothingKernel>(
    sets: &PairSets<'_, K>,
    terms: &MomentumTerms,
    out: &mut [Vec3],
    power: &mut [ForcePower],
) -> u64 {
    let (f, b, grid, k) = (&sets.fluid, &sets.boundary, sets.grid, &sets.kernel);
    let s2 = sets.support2();
    out.par_iter_mut()
        .zip(power.par_iter_mut())
        .enumerate()
        .map(|(a, (acc, work))| {
            let cell = grid.fluid_cell_of[a] as usize;
            let (pa, va, rho_a, pa_r2) = (&f.pos[a], &f.vel[a], f.rho[a], f.p_over_rho2[a]);
            let mut pressure = Vec3::zeros();
            let mut viscous_sum = Vec3::zeros();
            let mut pairs = 0u64;
            let mut pair =
                |rab: Vec3, r2: f64, vab: Vec3, m_b: f64, rho_b: f64, pb_r2: f64, mu: f64| {
                    let grad = k.grad_factor(r2.sqrt());
                    let viscous = mu * vab.dot(&rab) / (rho_a * rho_b * (r2 + terms.eta2));
                    let mg = m_b * grad;
                    pressure -= rab * (mg * (pa_r2 + pb_r2));
                    viscous_sum += rab * (mg * viscous);
                    pairs += 1;
                };
            for_each_neighbour(&grid.fluid_fluid[cell], pa, f.pos, s2, |j, rab, r2| {
                if j != a {
                    pair(
                        rab,
                        r2,
                        va - f.vel[j],
                        f.mass[j],
                        f.rho[j],
                        f.p_over_rho2[j],
                        terms.viscous_coefficient,
                    );
                }
            });
            for_each_neighbour(&grid.fluid_boundary[cell], pa, b.pos, s2, |j, rab, r2| {
                let mu = terms.wall_viscous_coefficient;
                pair(rab, r2, *va, b.mass[j], b.rho[j], b.p_over_rho2[j], mu);
            });
            *acc = terms.gravity + pressure + viscous_sum;
            *work = ForcePower {
                pressure: f.mass[a] * va.dot(&pressure),
                viscous: f.mass[a] * va.dot(&viscous_sum),
            };
            pairs
        })
        .sum()
}
