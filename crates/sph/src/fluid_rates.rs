//! The fluid's rates in one pass over its neighbours: for every fluid
//! particle a, d rho_a / dt by continuity (eq. 3, with density diffusion when
//! the scheme has it) and d v_a / dt by momentum (eq. 4), both at the
//! predicted state.
//!
//! The two equations visit the same pairs with the same kernel gradient, so
//! one traversal evaluates both: the neighbour search, r_ab, |r_ab| and
//! grad_a W_ab are paid once per pair instead of twice. The per-pair terms
//! live in their own modules ([`continuity::pair_rate`],
//! [`MomentumSums::add`](crate::momentum::MomentumSums::add),
//! [`DensityDiffusion::pair`]); this module only walks the pairs. Each
//! particle's sums run over its neighbours in the same order as separate
//! passes would, so fusing changes no result.

use crate::continuity;
use crate::density_diffusion::DensityDiffusion;
use crate::interaction::PairSets;
use crate::kernel::SmoothingKernel;
use crate::momentum::{ForcePower, MomentumTerms, Neighbour};
use crate::neighbour_grid::for_each_neighbour;
use crate::particles::Vec3;
use rayon::prelude::*;

/// Where the pass writes: one entry per fluid particle in each.
pub struct FluidRatesOut<'a> {
    /// d rho / dt (eq. 3, with diffusion).
    pub drho: &'a mut [f64],
    /// d v / dt (eq. 4, with gravity).
    pub acc: &'a mut [Vec3],
    /// Power of the pressure and viscous forces (the energy budget's rates).
    pub power: &'a mut [ForcePower],
}

/// Evaluates continuity and momentum for every fluid particle; returns the
/// number of pairs within the support that the momentum equation evaluated
/// (the "interactions" of the run report: fluid-fluid pairs without the
/// particle itself, and fluid-boundary pairs).
pub fn fluid_rates<K: SmoothingKernel>(
    sets: &PairSets<'_, K>,
    diffusion: Option<&DensityDiffusion>,
    terms: &MomentumTerms,
    out: FluidRatesOut<'_>,
) -> u64 {
    // Dispatched once per pass, so that the pair loop has no branch on it.
    match diffusion {
        Some(d) => fluid_rates_with(sets, Some(d), terms, out),
        None => fluid_rates_with(sets, None, terms, out),
    }
}

#[inline(always)]
fn fluid_rates_with<K: SmoothingKernel>(
    sets: &PairSets<'_, K>,
    diffusion: Option<&DensityDiffusion>,
    terms: &MomentumTerms,
    out: FluidRatesOut<'_>,
) -> u64 {
    let (f, b, grid, k) = (&sets.fluid, &sets.boundary, sets.grid, &sets.kernel);
    let s2 = sets.support2();
    out.drho
        .par_iter_mut()
        .zip(out.acc.par_iter_mut())
        .zip(out.power.par_iter_mut())
        .enumerate()
        .map(|(a, ((rate, acc), work))| {
            let cell = grid.fluid_cell_of[a] as usize;
            let (pa, va, rho_a, pa_r2) = (&f.pos[a], &f.vel[a], f.rho[a], f.p_over_rho2[a]);
            let mut drho = 0.0;
            let mut momentum = terms.sums(rho_a, pa_r2);
            let mut pairs = 0u64;
            for_each_neighbour(&grid.fluid_fluid[cell], pa, f.pos, s2, |j, rab, r2| {
                if j == a {
                    // r_ab = 0 and v_ab = 0: no share in either equation.
                    return;
                }
                let grad = k.grad_factor(r2.sqrt());
                let vab = va - f.vel[j];
                drho += continuity::pair_rate(f.mass[j], &vab, &rab, grad);
                if let Some(d) = diffusion {
                    drho += d.pair(rho_a, f.rho[j], f.mass[j], &rab, r2, grad);
                }
                let fluid_b = Neighbour {
                    mass: f.mass[j],
                    rho: f.rho[j],
                    p_over_rho2: f.p_over_rho2[j],
                };
                momentum.add(fluid_b, &rab, r2, grad, &vab, terms.viscous_coefficient);
                pairs += 1;
            });
            for_each_neighbour(&grid.fluid_boundary[cell], pa, b.pos, s2, |j, rab, r2| {
                // Boundary particles are at rest: v_ab = v_a.
                let grad = k.grad_factor(r2.sqrt());
                drho += continuity::pair_rate(b.mass[j], va, &rab, grad);
                let wall = Neighbour {
                    mass: b.mass[j],
                    rho: b.rho[j],
                    p_over_rho2: b.p_over_rho2[j],
                };
                momentum.add(wall, &rab, r2, grad, va, terms.wall_viscous_coefficient);
                pairs += 1;
            });
            *rate = drho;
            (*acc, *work) = terms.finish(&momentum, f.mass[a], va);
            pairs
        })
        .sum()
}
